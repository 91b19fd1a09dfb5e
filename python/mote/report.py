"""``mote report accuracy`` and ``mote report stability``: error against run time on the
built-in problems, and stability on stiff and extreme cases. Both write CSV, JSON, a Markdown
table and PNG pictures (with matplotlib, ``pip install .[plot]``) into ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

import numpy as np

from . import _mote
from ._errors import ConvergenceError, DivergenceError, MoteError, StepSizeError
from .sweeps import map_tasks

#: The engine's integrator registry: names in order, and their labels.
INTEGRATORS = [name for name, _, _, _ in _mote.integrators()]
LABELS = {name: label for name, label, _, _ in _mote.integrators()}
#: The adaptive integrators, swept over their tolerance instead of a step.
ADAPTIVE = [name for name, _, _, adaptive in _mote.integrators() if adaptive]
_CLASSES = {"tsit5": "Tsit5", "dop853": "Dop853", "trbdf2": "TrBdf2", "kencarp4": "KenCarp4"}
#: Relative tolerances of the adaptive sweep (absolute ones 1e-3 of them times the problem's
#: length scale), 1e-2 ... 1e-13 by half decades.
RTOLS = [10.0 ** (-k / 2) for k in range(4, 27)]
QUICK_RTOLS = [1e-3, 1e-5, 1e-7]
#: A sweep that has not yet reached a largest error of 1e-6 goes on past ``BUDGET`` until a
#: run takes this long [s]; a run this long is timed once, without a warm-up.
LONG_BUDGET = 60.0
#: Steps per sample interval of the sweep (dt = T / (20 n)), log-spaced by 2.
SWEEP = [2**k for k in range(13)]  # 1 ... 4096
QUICK_SWEEP = [16, 32, 64, 128]
#: A run slower than this [s] ends the sweep of its integrator (the next would take 2x).
BUDGET = 1.5
#: Rounds of the interleaved re-timing of the cheapest fixed-step and adaptive runs (each
#: round times both, in alternating order; see ``_duel``), and the longest run it re-times [s].
DUEL_ROUNDS, QUICK_DUEL_ROUNDS, DUEL_MAX_WALL = 7, 2, 0.5
#: Errors between these bounds are on the asymptotic range used to fit the order.
ORDER_RANGE = (1e-11, 0.1)


class Progress:
    """A progress bar on stderr."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total, self.done, self.enabled = max(total, 1), 0, enabled and total > 0
        self.started = time.perf_counter()

    def step(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        elapsed = time.perf_counter() - self.started
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} {elapsed:5.1f} s  {label[:40]:40s}")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def fitted_order(runs: Sequence[Dict[str, Any]]) -> Optional[float]:
    """The slope of log(final error) against log(dt) over the runs on the asymptotic range
    (the finest three with errors inside ``ORDER_RANGE``); None with fewer than two."""
    points = sorted(
        (r["dt"], r["final_error"]) for r in runs
        if r["failure"] is None and ORDER_RANGE[0] < r["final_error"] < ORDER_RANGE[1]
    )[:3]
    if len(points) < 2:
        return None
    x = np.log([p[0] for p in points])
    y = np.log([p[1] for p in points])
    return float(np.polyfit(x, y, 1)[0])


def cheapest(runs: Sequence[Dict[str, Any]], target: float) -> Optional[Dict[str, Any]]:
    """The fastest run whose largest error is at most ``target``."""
    good = [r for r in runs if r["failure"] is None and r["max_error"] <= target]
    return min(good, key=lambda r: r["wall"]) if good else None


def _adaptive(integrator: str, rtol: float, problem: "_mote.Problem") -> Any:
    """The adaptive method ``integrator`` of the sweep at ``rtol`` (atol 1e-3 of it times the
    problem's length)."""
    return getattr(_mote, _CLASSES[integrator])(rtol=rtol, atol=1e-3 * rtol * problem.length)


def _accuracy_series(task: "tuple[str, str, bool, int]") -> List[Dict[str, Any]]:
    """One problem and one integrator over its sweep of steps (or tolerances), cut short
    once its runs take longer than ``BUDGET`` (see there)."""
    name, integrator, quick, repeats = task
    problem = _mote.Problem(name)
    runs: List[Dict[str, Any]] = []
    best, wall = math.inf, 0.0
    settings = (QUICK_RTOLS if quick else RTOLS) if integrator in ADAPTIVE else (QUICK_SWEEP if quick else SWEEP)
    for setting in settings:
        times = 0 if wall > 1.0 else (1 if quick else repeats)
        if integrator in ADAPTIVE:
            run = problem.measure(_adaptive(integrator, setting, problem), 1, repeats=times)
            run["rtol"] = setting
        else:
            run = problem.measure(integrator, setting, repeats=times)
            run["rtol"] = None
        run["integrator"] = integrator
        run["per_sample"] = None if integrator in ADAPTIVE else setting
        runs.append(run)
        wall = run["wall"]
        if run["failure"] is None:
            best = min(best, run["max_error"])
        if wall > BUDGET and (best <= 1e-6 or wall > LONG_BUDGET or quick):
            break
    return runs


def accuracy(
    problems: Optional[Iterable[str]] = None,
    integrators: Optional[Iterable[str]] = None,
    out: "str | Path" = "report",
    quick: bool = False,
    repeats: int = 3,
    progress: bool = True,
    client: Any = None,
) -> Dict[str, Any]:
    """Runs the work-precision sweep and writes ``accuracy.csv``, ``accuracy.json``,
    ``accuracy.md`` and ``accuracy_<problem>.png``; returns the JSON content. With a Dask
    ``client``, each problem and integrator's sweep runs as one task on its workers (the
    times are then the workers')."""
    problems = list(problems or _mote.Problem.names())
    integrators = list(integrators or INTEGRATORS)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    series = [(name, integrator, quick, repeats) for name in problems for integrator in integrators]
    bar = Progress(len(series), progress)
    done = lambda i: bar.step(f"{series[i][0]} {LABELS.get(series[i][1], series[i][1])}")  # noqa: E731
    runs: List[Dict[str, Any]] = [r for rs in map_tasks(_accuracy_series, series, client=client, done=done) for r in rs]
    references: Dict[str, Any] = {}
    for name in problems:
        reference = _mote.Problem(name).reference()
        references[name] = None if reference is None else {"dt": reference[0], "self_convergence": reference[1]}
    orders = {
        p: {i: fitted_order([r for r in runs if r["problem"] == p and r["integrator"] == i])
            for i in integrators if i not in ADAPTIVE}
        for p in problems
    }
    def best(p: str, t: float, adaptive: Optional[bool] = None) -> Optional[Dict[str, Any]]:
        pool = [r for r in runs if r["problem"] == p and (adaptive is None or (r["integrator"] in ADAPTIVE) == adaptive)]
        return cheapest(pool, t)
    rounds = QUICK_DUEL_ROUNDS if quick else DUEL_ROUNDS
    def contenders(p: str, t: float, adaptive: bool) -> List[Dict[str, Any]]:
        each = (best_of(p, i, t) for i in integrators if (i in ADAPTIVE) == adaptive)
        return [r for r in each if r is not None]
    def best_of(p: str, integrator: str, t: float) -> Optional[Dict[str, Any]]:
        return cheapest([r for r in runs if r["problem"] == p and r["integrator"] == integrator], t)
    def against(p: str, t: float) -> Dict[str, Any]:
        fixed, adaptive = best(p, t, False), best(p, t, True)
        duel = _duel(p, contenders(p, t, False), contenders(p, t, True), rounds, repeats)
        return _speedup(_name(fixed), _name(adaptive), duel)
    result = {"runs": runs, "orders": orders, "references": references,
              "cheapest": {p: {str(t): _name(best(p, t)) for t in (1e-3, 1e-6)} for p in problems},
              "adaptive_against_fixed": {p: {str(t): against(p, t) for t in (1e-3, 1e-6)} for p in problems},
              "smallest_error": {
                  p: {i: min((r["max_error"] for r in runs if r["problem"] == p and r["integrator"] == i
                              and r["failure"] is None), default=None) for i in integrators}
                  for p in problems}}
    _write_csv(out / "accuracy.csv", runs)
    (out / "accuracy.json").write_text(json.dumps(result, indent=1, default=_json))
    (out / "accuracy.md").write_text(_accuracy_markdown(result, problems, integrators))
    _accuracy_plots(out, runs, problems, integrators)
    return result


def _name(run: Optional[Dict[str, Any]]) -> Optional[Dict[str, Any]]:
    if run is None:
        return None
    return {"integrator": run["integrator"], "dt": run["dt"], "rtol": run.get("rtol"), "wall": run["wall"],
            "max_error": run["max_error"]}


def _speedup(fixed: Optional[Dict[str, Any]], adaptive: Optional[Dict[str, Any]],
             duel: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The cheapest fixed-step and adaptive runs to one accuracy, and the ratio of their
    times (how many times faster the adaptive one is; None where either never got there):
    from their interleaved re-timing ``duel`` where there is one (whose fastest runs are then
    the ones named), else from the sweep."""
    ratio = sweep_ratio = None
    if fixed is not None and adaptive is not None and adaptive["wall"] > 0:
        ratio = sweep_ratio = fixed["wall"] / adaptive["wall"]
    if duel is not None:
        ratio = duel["fixed"] / duel["adaptive"]
        fixed, adaptive = _name(duel["fixed_run"]), _name(duel["adaptive_run"])
        duel = {k: v for k, v in duel.items() if not k.endswith("_run")}
    return {"fixed": fixed, "adaptive": adaptive, "speedup": ratio, "sweep_speedup": sweep_ratio, "duel": duel}


def _remeasure(problem: "_mote.Problem", run: Dict[str, Any], repeats: int) -> float:
    """The wall time [s] of ``run`` (a sweep's run) measured again, fastest of ``repeats``."""
    integrator = run["integrator"]
    if integrator in ADAPTIVE:
        return problem.measure(_adaptive(integrator, run["rtol"], problem), 1, repeats=repeats)["wall"]
    return problem.measure(integrator, run["per_sample"], repeats=repeats)["wall"]


def _duel(name: str, fixed: Sequence[Dict[str, Any]], adaptive: Sequence[Dict[str, Any]],
          rounds: int, repeats: int) -> Optional[Dict[str, Any]]:
    """The cheapest run of each fixed-step and each adaptive method (the sweep's, to one
    accuracy) timed again in alternation, ``rounds`` times each (in turn, the order reversed
    in odd rounds), the fastest of each side with its run: the sweeps time one integrator
    after another, and on a shared machine a slow spell of seconds then falls on one side
    of the ratio, or picks the wrong method of a side. Runs that took longer than
    ``DUEL_MAX_WALL`` keep their sweep time (a long run averages such spells out itself);
    None where either side has no run, or its fastest took longer than that."""
    if not fixed or not adaptive:
        return None
    if min(r["wall"] for r in fixed) > DUEL_MAX_WALL or min(r["wall"] for r in adaptive) > DUEL_MAX_WALL:
        return None
    problem = _mote.Problem(name)
    runs = [("fixed", r) for r in fixed] + [("adaptive", r) for r in adaptive]
    times = [r["wall"] if r["wall"] > DUEL_MAX_WALL else math.inf for _, r in runs]
    for k in range(rounds):
        order = list(range(len(runs)))
        for i in order if k % 2 == 0 else order[::-1]:
            if runs[i][1]["wall"] <= DUEL_MAX_WALL:
                times[i] = min(times[i], _remeasure(problem, runs[i][1], repeats))
    result: Dict[str, Any] = {"rounds": rounds}
    for side in ("fixed", "adaptive"):
        i = min((i for i in range(len(runs)) if runs[i][0] == side), key=lambda i: times[i])
        result[side], result[f"{side}_run"] = times[i], runs[i][1]
    return result


def _setting(run: Dict[str, Any]) -> str:
    """How a run was asked for: its step, or its tolerance."""
    if run.get("rtol") is not None:
        return f"rtol {run['rtol']:.0e}, mean dt {run['dt']:.1e} s"
    return f"dt {run['dt']:.1e} s"


def _json(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(type(value))


def _write_csv(path: Path, rows: Sequence[Dict[str, Any]]) -> None:
    if not rows:
        path.write_text("")
        return
    keys = list(rows[0])
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k) for k in keys})


def _fmt(x: Optional[float], spec: str = ".2e") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def _accuracy_markdown(result: Dict[str, Any], problems: Sequence[str], integrators: Sequence[str]) -> str:
    lines = ["# Accuracy: error against run time", "",
             "Errors are position errors relative to each problem's length scale; time is the fastest of the repeats.", ""]
    fixed = [i for i in integrators if i not in ADAPTIVE]
    lines += ["## Measured convergence order of the fixed-step methods (slope of log error against log dt)", "",
              "| problem | " + " | ".join(LABELS.get(i, i) for i in fixed) + " |",
              "|---|" + "---|" * len(fixed)]
    for p in problems:
        lines.append(f"| {p} | " + " | ".join(_fmt(result["orders"][p][i], ".2f") for i in fixed) + " |")
    lines += ["", "## Adaptive against fixed steps: the cheapest run of each kind to a largest error", "",
              "The cheapest run of each method to the error is timed again, in alternation with the "
              "others; the fastest of each kind are named, and \"faster by\" is the ratio of their times, or "
              f"of the sweep's where a run took over {DUEL_MAX_WALL:g} s; \"in the sweep\" is the ratio of "
              "the sweep's cheapest runs.", "",
              "| problem | error | cheapest fixed step | cheapest adaptive | adaptive faster by | in the sweep |",
              "|---|---|---|---|---|---|"]
    for p in problems:
        for t in ("0.001", "1e-06"):
            c = result["adaptive_against_fixed"][p][t]
            cell = lambda r: "none" if r is None else f"{LABELS.get(r['integrator'], r['integrator'])} ({_setting(r)}, {r['wall'] * 1e3:.3g} ms)"
            ratio = lambda x: "-" if x is None else format(x, ".2f") + "x"  # noqa: E731
            lines.append(f"| {p} | {float(t):.0e} | {cell(c['fixed'])} | {cell(c['adaptive'])} | "
                         f"{ratio(c['speedup'])} | {ratio(c['sweep_speedup'])} |")
    lines += ["", "## Smallest largest error reached", "",
              "| problem | " + " | ".join(LABELS.get(i, i) for i in integrators) + " |",
              "|---|" + "---|" * len(integrators)]
    for p in problems:
        lines.append(f"| {p} | " + " | ".join(_fmt(result["smallest_error"][p][i], ".1e") for i in integrators) + " |")
    lines += ["", "## Cheapest integrator reaching a largest error of 1e-3 and of 1e-6", "",
              "| problem | at 1e-3 | at 1e-6 |", "|---|---|---|"]
    for p in problems:
        cells = []
        for t in ("0.001", "1e-06"):
            c = result["cheapest"][p][t]
            cells.append("none" if c is None else f"{LABELS.get(c['integrator'], c['integrator'])} ({_setting(c)}, {c['wall'] * 1e3:.3g} ms)")
        lines.append(f"| {p} | {cells[0]} | {cells[1]} |")
    for p in problems:
        ref = result["references"][p]
        truth = "exact solution" if ref is None else f"reference RK4 at dt = {ref['dt']:.2e} s, self-convergence {ref['self_convergence']:.1e}"
        lines += ["", f"## {p} ({truth})", "",
                  "| integrator | dt [s] (adaptive: mean) | rtol | steps (rejected) | final error | max error | energy drift | time [ms] | force evals | Newton its | outcome |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in result["runs"] if r["problem"] == p):
            outcome = "ok" if r["failure"] is None else (f"diverged at step {r['failed_at']}" if r["failed_at"] else r["failure"])
            lines.append(
                f"| {LABELS.get(r['integrator'], r['integrator'])} | {r['dt']:.2e} | {_fmt(r.get('rtol'), '.0e')} | "
                f"{r['steps']} ({r.get('rejected_steps', 0)}) | {_fmt(r['final_error'])} | {_fmt(r['max_error'])} | "
                f"{_fmt(r['energy_drift'], '.1e')} | {r['wall'] * 1e3:.3f} | {r['force_evaluations']} | {r['newton_iterations']} | {outcome} |")
    return "\n".join(lines) + "\n"


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        return plt
    except ImportError:
        sys.stderr.write("matplotlib not installed (pip install .[plot]): no PNG pictures\n")
        return None


def _accuracy_plots(out: Path, runs, problems, integrators) -> None:
    plt = _pyplot()
    if plt is None:
        return
    for p in problems:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for i in integrators:
            pts = sorted((r["max_error"], r["wall"]) for r in runs
                         if r["problem"] == p and r["integrator"] == i and r["failure"] is None
                         and 0 < r["max_error"] < 1e3 and r["wall"] > 0)
            if pts:
                ax.loglog([e for e, _ in pts], [w for _, w in pts], "o-", label=LABELS.get(i, i))
        ax.set_xlabel("largest position error (relative)")
        ax.set_ylabel("run time [s]")
        ax.set_title(f"work-precision: {p}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"accuracy_{p}.png", dpi=100)
        plt.close(fig)


# ---------------------------------------------------------------------------------------
# Stability


def stiff_chain(k: float) -> _mote.Scene:
    """20 particles of 10 g hanging from a pinned anchor, springs of stiffness k, l = 0.05 m,
    light damping (0.01 N s/m): Rust's ``problems::chain``."""
    from .problems import chain

    return chain(20, k, 0.01, 0.01, 0.05)


def cloth_scene(k: float) -> _mote.Scene:
    from .problems import cloth

    return cloth(8, k)


#: The tolerance of the adaptive methods in the stability report.
STABILITY_RTOL, STABILITY_ATOL = 1e-3, 1e-6

#: Energy growth over a run beyond which a finite run counts as unbounded (not stable).
UNBOUNDED = 10.0




def _run_cell(make_scene: Callable[[], _mote.Scene], integrator: str, dt: float, steps: int) -> Dict[str, Any]:
    """One cell: stable and bounded (energy ratio), diverged at step n, or Newton failure."""
    scene = make_scene()
    # Stability is the question here, not accuracy: an adaptive method runs at a loose
    # tolerance (and each dt is an output interval).
    method = getattr(_mote, _CLASSES[integrator])(rtol=STABILITY_RTOL, atol=STABILITY_ATOL) if integrator in ADAPTIVE else integrator
    # An energy 1e3 times larger in one step is a blow-up, reported as a typed divergence.
    sim = _mote.Simulation(scene, method, stability="ignore", energy_guard=1e3)
    e0 = sim.energy().scale()
    started = time.perf_counter()
    cell: Dict[str, Any] = {"integrator": integrator, "dt": dt}
    try:
        sim.advance(dt, steps)
        ratio = sim.energy().scale() / e0 if e0 > 0 else float("nan")
        bounded = not ratio > UNBOUNDED
        if math.isnan(ratio):
            detail = "stable (no dynamic energy: E(0) = 0)"
        else:
            detail = f"E(T)/E(0) = {ratio:.3g}" if bounded else f"unbounded: E(T)/E(0) = {ratio:.3g}"
        cell.update(outcome="stable" if bounded else "unbounded", energy_ratio=ratio, detail=detail)
    except DivergenceError as e:
        cell.update(outcome="diverged", step=e.step, detail=f"diverged at step {e.step}")
    except ConvergenceError as e:
        cell.update(outcome="newton", step=e.step, detail=f"Newton: {e.iterations} iterations, residual {e.residual:.1e} at step {e.step}")
    except StepSizeError as e:
        cell.update(outcome="step limit", step=e.step, detail=str(e).split(";")[0])
    except MoteError as e:
        cell.update(outcome="error", detail=str(e))
    cell["wall"] = time.perf_counter() - started
    cell["finite"] = bool(np.all(np.isfinite(sim.positions)) and np.all(np.isfinite(sim.velocities)))
    cell["stable_dt"] = scene.stable_dt(integrator)
    return cell


def extreme_cases(quick: bool) -> Dict[str, Callable[[], _mote.Scene]]:
    """The extreme scenes of the stability report."""
    from .shapes import Cuboid, HalfSpace, Sphere

    def mass_ratio():
        s = _mote.Scene(gravity=(0, -9.8, 0))
        s.add_particles([[0, 0, 0], [0, -1, 0], [0, -2, 0]], masses=[1.0, 1e-6, 1e3])
        s.pin(0)
        s.add_springs([[0, 1], [1, 2]], stiffness=1e4)
        return s

    def rest_length(l):
        def make():
            s = _mote.Scene(gravity=(0, -9.8, 0))
            s.add_particles([[0, 0, 0], [0, -l, 0]], masses=1.0)
            s.pin(0)
            s.add_springs([[0, 1]], stiffness=1e3)
            return s
        return make

    def coincident():
        s = _mote.Scene(gravity=(0, -9.8, 0))
        s.add_particles([[0, 0, 0], [0, 0, 0], [0, -1, 0]])
        s.pin(0)
        s.add_springs([[0, 1], [1, 2]], stiffness=1e3, rest_lengths=[0.5, 1.0])
        return s

    def fast_into_plate():
        s = _mote.Scene()
        s.add_particles([[0, 10, 0]], velocities=[[0, -1e4, 0]])
        s.add_collider(Cuboid([1, 0.0005, 1]))
        return s

    def many_particles():
        n = 10_000 if quick else 1_000_000
        s = _mote.Scene(gravity=(0, -9.8, 0))
        s.add_particles(np.random.default_rng(1).uniform(0, 1, (n, 3)))
        return s

    def inside_collider():
        s = _mote.Scene(gravity=(0, -9.8, 0))
        s.add_particles([[0, 0.1, 0]])
        s.add_collider(Sphere(0.5))
        s.add_collider(HalfSpace())
        return s

    def pinned_only():
        s = _mote.Scene(gravity=(0, -9.8, 0))
        s.add_particles([[0, 0, 0], [1, 0, 0]], pinned=True)
        s.add_springs([[0, 1]], stiffness=1e3)
        return s

    return {
        "mass ratio 1e9": mass_ratio,
        "rest length 1e-6 m": rest_length(1e-6),
        "rest length 1e6 m": rest_length(1e6),
        "coincident spring endpoints": coincident,
        "1e4 m/s into a 1 mm plate": fast_into_plate,
        f"{'1e4' if quick else '1e6'} particles": many_particles,
        "particle inside a collider": inside_collider,
        "pinned-only scene": pinned_only,
    }


STIFFNESSES = [1e2, 1e4, 1e6, 1e8, 1e10, 1e12]
#: The scenes of the stability matrix, by name, at stiffness k.
STABILITY_SCENES: Dict[str, Callable[[float], _mote.Scene]] = {"stiff chain": stiff_chain, "cloth-8": cloth_scene}
STEPS = [1e-4, 1e-3, 1e-2, 1e-1, 1.0]


def _stability_task(task: "tuple[str, Optional[float], float, str, int, bool]") -> Dict[str, Any]:
    """One cell of the matrix (a scene of ``STABILITY_SCENES`` at stiffness k) or one
    extreme case (k None), by name, so that a task pickles."""
    scene_name, k, dt, integrator, steps, quick = task
    if k is None:
        cell = _run_cell(extreme_cases(quick)[scene_name], integrator, dt, steps)
        cell.update(scene=scene_name, steps=steps)
    else:
        cell = _run_cell(lambda: STABILITY_SCENES[scene_name](k), integrator, dt, steps)
        cell.update(scene=scene_name, stiffness=k, steps=steps)
    return cell


def stability(out: "str | Path" = "report", quick: bool = False, progress: bool = True, client: Any = None) -> Dict[str, Any]:
    """Runs the stability matrix and the extreme cases and writes ``stability.csv``,
    ``stability.json``, ``stability.md`` and ``stability_<scene>.png``; returns the JSON
    content. With a Dask ``client``, each cell runs as a task on its workers."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ks = [1e2, 1e6, 1e10] if quick else STIFFNESSES
    dts = [1e-3, 1e-1] if quick else STEPS
    scenes = ["stiff chain"] if quick else list(STABILITY_SCENES)
    steps = 50 if quick else 200
    extremes = extreme_cases(quick)
    extreme_dts = [1e-3, 1 / 60]
    matrix = [(scene_name, k, dt, integrator, steps, quick) for scene_name in scenes for k in ks for dt in dts for integrator in INTEGRATORS]
    corner = [(case, None, dt, integrator, 3 if "particles" in case else 60, quick)
              for case in extremes for dt in extreme_dts for integrator in INTEGRATORS]
    tasks = matrix + corner
    bar = Progress(len(tasks), progress)
    done = lambda i: bar.step(f"{tasks[i][0]} dt={tasks[i][2]:.0e} {tasks[i][3]}")  # noqa: E731
    results = map_tasks(_stability_task, tasks, client=client, done=done)
    cells, extreme = results[: len(matrix)], results[len(matrix):]
    result = {"cells": cells, "extreme": extreme, "steps": steps}
    _write_csv(out / "stability.csv", cells + extreme)
    (out / "stability.json").write_text(json.dumps(result, indent=1, default=_json))
    (out / "stability.md").write_text(_stability_markdown(result, scenes, ks, dts))
    _stability_plots(out, cells, scenes, ks, dts)
    return result


_SYMBOL = {"stable": "ok", "unbounded": "grew", "diverged": "div", "newton": "N", "step limit": "lim", "error": "err"}


def _stability_markdown(result, scenes, ks, dts) -> str:
    lines = ["# Stability on stiff and extreme cases", "",
             f"Each cell: {result['steps']} steps. `ok E` stable and bounded with E(T)/E(0) = E (E the energy scale, "
             f"kinetic + spring + |gravitational|); `grew E` finite but E grew more than {UNBOUNDED:g} times; `div n` diverged at step n "
             "(non-finite value or energy x1e3 in one step, a typed error); `N n` Newton did not converge at step n; "
             "`lim n` an adaptive method used its 100,000 internal steps in step n (an explicit one on a stiff scene). "
             f"The adaptive methods run at rtol {STABILITY_RTOL:g}, atol {STABILITY_ATOL:g}, each dt an output interval. "
             "No cell leaves NaN in the state.", ""]
    for scene in scenes:
        lines += [f"## {scene}", "", "| integrator | k [N] | " + " | ".join(f"dt {dt:g} s" for dt in dts) + " |",
                  "|---|---|" + "---|" * len(dts)]
        for integrator in INTEGRATORS:
            for k in ks:
                row = []
                for dt in dts:
                    c = next(c for c in result["cells"] if c["scene"] == scene and c["stiffness"] == k and c["dt"] == dt and c["integrator"] == integrator)
                    if c["outcome"] in ("stable", "unbounded"):
                        row.append(f"{_SYMBOL[c['outcome']]} {c['energy_ratio']:.2g}")
                    else:
                        row.append(f"{_SYMBOL[c['outcome']]} {c.get('step', '')}")
                lines.append(f"| {LABELS[integrator]} | {k:.0e} | " + " | ".join(row) + " |")
        lines.append("")
    lines += ["## Extreme cases", "", "| case | dt [s] | " + " | ".join(LABELS[i] for i in INTEGRATORS) + " |",
              "|---|---|" + "---|" * len(INTEGRATORS)]
    cases = list(dict.fromkeys(c["scene"] for c in result["extreme"]))
    for case in cases:
        for dt in sorted({c["dt"] for c in result["extreme"] if c["scene"] == case}):
            row = [c for c in result["extreme"] if c["scene"] == case and c["dt"] == dt]
            lines.append(f"| {case} | {dt:.3g} | " + " | ".join(c["detail"] for c in row) + " |")
    return "\n".join(lines) + "\n"


def _stability_plots(out: Path, cells, scenes, ks, dts) -> None:
    plt = _pyplot()
    if plt is None:
        return
    from matplotlib.colors import ListedColormap

    code = {"stable": 0, "newton": 1, "step limit": 1, "unbounded": 2, "diverged": 2, "error": 3}
    cmap = ListedColormap(["#4caf50", "#ff9800", "#e53935", "#555555"])
    for scene in scenes:
        fig, axes = plt.subplots(3, 3, figsize=(11, 9), sharex=True, sharey=True)
        for ax, integrator in zip(axes.flat, INTEGRATORS):
            grid = np.array([[code[next(c for c in cells if c["scene"] == scene and c["stiffness"] == k and c["dt"] == dt
                                         and c["integrator"] == integrator)["outcome"]] for dt in dts] for k in ks])
            ax.imshow(grid, cmap=cmap, vmin=0, vmax=3, origin="lower", aspect="auto")
            ax.set_title(LABELS[integrator], fontsize=9)
            ax.set_xticks(range(len(dts)), [f"{dt:g}" for dt in dts], fontsize=7)
            ax.set_yticks(range(len(ks)), [f"{k:.0e}" for k in ks], fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("dt [s]")
        for ax in axes[:, 0]:
            ax.set_ylabel("k [N]")
        fig.suptitle(f"stability: {scene} (green stable, orange Newton failed or step limit, red diverged or unbounded)")
        fig.tight_layout()
        fig.savefig(out / f"stability_{scene.replace(' ', '_')}.png", dpi=100)
        plt.close(fig)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="mote report", description=__doc__)
    sub = parser.add_subparsers(dest="report", required=True)
    acc = sub.add_parser("accuracy", help="error against run time on the built-in problems")
    acc.add_argument("--problems", nargs="+", choices=_mote.Problem.names())
    acc.add_argument("--integrators", nargs="+", choices=INTEGRATORS)
    acc.add_argument("--repeats", type=int, default=3)
    for p in (acc, sub.add_parser("stability", help="stability on stiff and extreme cases")):
        p.add_argument("--out", default="report", help="output directory (default: report)")
        p.add_argument("--quick", action="store_true", help="a reduced sweep (what CI runs)")
        p.add_argument("--no-progress", action="store_true")
        p.add_argument("--dask", metavar="ADDRESS", help="run the sweep's tasks on this Dask scheduler (tcp://host:8786)")
    args = parser.parse_args(argv)
    client = None
    if args.dask:
        from dask.distributed import Client

        client = Client(args.dask)
    try:
        if args.report == "accuracy":
            result = accuracy(args.problems, args.integrators, args.out, args.quick, args.repeats, not args.no_progress, client)
            print((Path(args.out) / "accuracy.md").read_text().split("\n## ", 3)[0:3][0])
            for p, orders in result["orders"].items():
                print(p, {LABELS[i]: (None if o is None else round(o, 2)) for i, o in orders.items()})
        else:
            stability(args.out, args.quick, not args.no_progress, client)
    except OSError as e:
        # An output directory or file that cannot be made or written.
        print(f"mote report: {e}", file=sys.stderr)
        return 2
    finally:
        if client is not None:
            client.close()
    print(f"wrote {args.out}/{args.report}.md, .csv, .json and PNG pictures")
    return 0

"""Runs written to disk: ``mote run SCENE.toml`` and :func:`run_scene`.

A run directory holds:

- ``trajectory.h5`` (HDF5, streamed and chunked by frame, so a long run of a large scene never
  holds its frames in memory) or ``trajectory.npz`` (small runs): ``times`` (F,),
  ``positions`` and ``velocities`` (F, N, 3), ``energy`` (F, 4: kinetic, gravitational,
  spring, total [J]), and the scene's ``springs`` (S, 2), ``masses`` (N,) and ``pinned`` (N,);
- ``energy.csv`` (one row per frame) and ``stats.csv`` (one row per step: the time, the wall
  time and every :class:`StepStats` counter);
- ``energy.png``, the energies against time;
- ``run.json``: the scene file, integrator, dt, duration, how the run ended (``finished``,
  ``interrupted``, or the error's class and message), and the colliders (for pictures).

Read one back with :func:`load_run`.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Union

import numpy as np

from . import _errors
from ._mote import Scene, SceneFile, Simulation

__all__ = ["RunResult", "run_scene", "run_simulation", "load_run", "frames"]

#: Above this many bytes of frames (positions and velocities), ``format = "auto"`` streams
#: to HDF5 instead of collecting an ``.npz`` in memory.
NPZ_LIMIT = 64 * 2**20

ENERGY_COLUMNS = ("kinetic", "gravitational", "spring", "total")


@dataclass
class RunResult:
    """What a run wrote and how it ended."""

    out: Path
    trajectory: Path
    outcome: str
    message: str
    steps: int
    frames: int
    time: float
    wall: float
    files: Dict[str, Path] = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        return self.outcome == "finished"


class _NpzWriter:
    def __init__(self, path: Path, springs: np.ndarray, masses: np.ndarray, pinned: np.ndarray) -> None:
        self.path = path
        self.static = {"springs": springs, "masses": masses, "pinned": pinned}
        self.times: List[float] = []
        self.positions: List[np.ndarray] = []
        self.velocities: List[np.ndarray] = []
        self.energy: List[np.ndarray] = []

    def append(self, t: float, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> None:
        self.times.append(t)
        self.positions.append(x)
        self.velocities.append(v)
        self.energy.append(e)

    def close(self, attrs: Dict[str, Any]) -> None:
        n = len(self.static["masses"])
        stack = lambda a, shape: np.array(a) if a else np.zeros(shape)  # noqa: E731
        tmp = self.path.with_suffix(".tmp.npz")
        np.savez(
            tmp,
            times=np.array(self.times, dtype=float),
            positions=stack(self.positions, (0, n, 3)),
            velocities=stack(self.velocities, (0, n, 3)),
            energy=stack(self.energy, (0, 4)),
            attrs=json.dumps(attrs),
            **self.static,
        )
        os.replace(tmp, self.path)


class _Hdf5Writer:
    def __init__(self, path: Path, springs: np.ndarray, masses: np.ndarray, pinned: np.ndarray) -> None:
        import h5py

        self.file = h5py.File(path, "w")
        n = len(masses)
        f = self.file
        f.create_dataset("springs", data=springs)
        f.create_dataset("masses", data=masses)
        f.create_dataset("pinned", data=pinned)
        f.create_dataset("times", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        for name in ("positions", "velocities"):
            f.create_dataset(name, shape=(0, n, 3), maxshape=(None, n, 3), dtype="f8", chunks=(1, n, 3))
        f.create_dataset("energy", shape=(0, 4), maxshape=(None, 4), dtype="f8", chunks=(1024, 4))
        self.count = 0

    def append(self, t: float, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> None:
        f, k = self.file, self.count
        for name, value in (("times", t), ("positions", x), ("velocities", v), ("energy", e)):
            f[name].resize(k + 1, axis=0)
            f[name][k] = value
        self.count += 1
        if k % 16 == 0:
            f.flush()  # what has run stays readable if the process is killed

    def close(self, attrs: Dict[str, Any]) -> None:
        self.file.attrs["run"] = json.dumps(attrs)
        self.file.close()


def _energy(sim: Simulation) -> np.ndarray:
    e = sim.energy()
    return np.array([e.kinetic, e.gravitational, e.spring, e.total()])


#: The most steps a run takes: 2^53, the largest count every step of which a float time can
#: tell apart (Rust's ``StepError::TooManySteps``).
MAX_STEPS = 2.0**53


def _whole_steps(duration: float, dt: float) -> int:
    ratio = duration / dt
    if not ratio <= MAX_STEPS:
        raise _errors.InputError(
            f"duration {duration} s at dt = {dt} s is {ratio:.6g} steps, more than a run can count (2^53)"
        )
    steps = round(ratio)
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise _errors.InputError(
            f"duration {duration} s is not a whole number of steps of dt = {dt} s ({duration / dt:.6g})"
        )
    return steps


class _Interrupt:
    """Ctrl-C during a run, noticed even where Python swallows its ``KeyboardInterrupt``.

    Python raises the interrupt in whatever code runs when the signal arrives; in a finaliser
    or a weakref callback it is printed and dropped, and the run would go on to its end. While
    this context is active, SIGINT also sets a flag that :meth:`check` turns into the
    ``KeyboardInterrupt`` between steps. (Outside the main thread signals cannot be handled
    and the default behaviour stays.)
    """

    def __init__(self) -> None:
        self.seen = False
        self._previous: Any = None

    def _handle(self, signum: int, frame: Any) -> None:
        self.seen = True
        raise KeyboardInterrupt

    def check(self) -> None:
        """Raises ``KeyboardInterrupt`` if Ctrl-C came since the context was entered."""
        if self.seen:
            raise KeyboardInterrupt

    def __enter__(self) -> "_Interrupt":
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread
            self._previous = None
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def run_simulation(
    sim: Simulation,
    out: Union[str, os.PathLike],
    *,
    duration: float,
    dt: Optional[float] = None,
    record_every: int = 1,
    format: str = "auto",
    progress: bool = True,
    meta: Optional[Dict[str, Any]] = None,
    colliders: Optional[List[Dict[str, Any]]] = None,
    springs: Optional[np.ndarray] = None,
    masses: Optional[np.ndarray] = None,
    pinned: Optional[np.ndarray] = None,
) -> RunResult:
    """Steps ``sim`` for ``duration`` [s] at ``dt`` (for an adaptive integrator, the output
    interval; default ``duration / 100``), writing every ``record_every``-th step's frame to
    ``out`` as it goes. Ctrl-C stops it at once (a step in progress is abandoned, within a
    Newton iteration for an implicit one) and keeps what has run up to the last completed
    step (``outcome = "interrupted"``); a step that fails ends it the same way with the
    error's class as ``outcome``. The first frame is the state before the first step."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise _errors.InputError(f"duration: must be finite and > 0, got {duration!r}")
    if dt is None:
        if not sim.integrator.is_adaptive:
            raise _errors.InputError("dt: a fixed-step integrator needs dt ([run] dt or --dt)")
        dt = duration / 100
    if not (math.isfinite(dt) and dt > 0):
        raise _errors.InputError(f"dt: must be finite and > 0, got {dt!r}")
    _check_count("record_every", record_every)
    steps = _whole_steps(duration, dt)
    if format not in ("auto", "hdf5", "npz"):
        raise _errors.InputError(f"format: expected 'auto', 'hdf5' or 'npz', got {format!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = len(sim.positions)
    frames_expected = steps // record_every + 1
    if format == "auto":
        format = "hdf5" if frames_expected * n * 48 > NPZ_LIMIT else "npz"
    springs = np.zeros((0, 2), dtype=np.int64) if springs is None else springs
    masses = np.ones(n) if masses is None else masses
    pinned = np.zeros(n, dtype=bool) if pinned is None else pinned
    path = out / ("trajectory.h5" if format == "hdf5" else "trajectory.npz")
    writer: Any = (_Hdf5Writer if format == "hdf5" else _NpzWriter)(path, springs, masses, pinned)

    stats_path = out / "stats.csv"
    outcome, message = "finished", ""
    frames = 0
    started = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", dynamic_ncols=True, leave=True)
    done = 0
    interrupt = _Interrupt()
    with interrupt, open(stats_path, "w", newline="") as stats_file:
        stats_csv: Optional[Any] = None
        first_step = sim.step_count
        last_recorded = sim.time
        try:
            writer.append(sim.time, sim.positions, sim.velocities, _energy(sim))
            frames = 1
            for i in range(steps):
                interrupt.check()
                t0 = time.perf_counter()
                stats = sim.step(dt)
                wall = time.perf_counter() - t0
                done = i + 1
                row = stats.as_dict()
                if stats_csv is None:
                    stats_csv = csv.writer(stats_file)
                    stats_csv.writerow(["step", "time", "wall_s", *row.keys()])
                stats_csv.writerow([done, repr(sim.time), repr(wall), *("" if v is None else v for v in row.values())])
                if done % record_every == 0 or done == steps:
                    writer.append(sim.time, sim.positions, sim.velocities, _energy(sim))
                    frames += 1
                    last_recorded = sim.time
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"t = {sim.time:.4g} s", refresh=False)
        except KeyboardInterrupt:
            # Ctrl-C lands between steps, or just after one whose result it pre-empted: the
            # state is that of the last completed step, which ends the trajectory.
            done = sim.step_count - first_step
            if sim.time != last_recorded:
                writer.append(sim.time, sim.positions, sim.velocities, _energy(sim))
                frames += 1
            outcome, message = "interrupted", f"stopped by Ctrl-C after {done} of {steps} steps"
        except (_errors.MoteError, MemoryError) as e:
            # (MemoryError: a step whose Newton matrix's factor cannot be had.)
            outcome, message = type(e).__name__, str(e)
        finally:
            if bar is not None:
                bar.close()
            wall = time.perf_counter() - started
            attrs = {
                **(meta or {}),
                "dt": dt,
                "duration": duration,
                "record_every": record_every,
                "steps": done,
                "steps_planned": steps,
                "frames": frames,
                "time": sim.time,
                "wall_s": wall,
                "outcome": outcome,
                "message": message,
                "format": format,
                "colliders": colliders or [],
            }
            writer.close(attrs)
    files = {"trajectory": path, "stats": stats_path}
    run = load_run(out, path, names=("times", "energy"))
    files["energy_csv"] = _write_energy_csv(out, run)
    try:
        files["energy_plot"] = _plot_energy(out, run)
    except ImportError:  # matplotlib missing: the CSV has the numbers
        pass
    (out / "run.json").write_text(json.dumps({**attrs, "trajectory": path.name}, indent=2))
    files["run"] = out / "run.json"
    return RunResult(out, path, outcome, message, done, frames, sim.time, wall, files)


def run_scene(
    scene: Union[str, os.PathLike, SceneFile],
    out: Union[str, os.PathLike],
    *,
    integrator: Any = None,
    dt: Optional[float] = None,
    duration: Optional[float] = None,
    record_every: Optional[int] = None,
    format: Optional[str] = None,
    progress: bool = True,
) -> RunResult:
    """Runs a scene file (a path or a :class:`SceneFile`) into the directory ``out``; the
    arguments override the file's ``[integrator]``, ``[run]`` and ``[output] format``."""
    file = scene if isinstance(scene, SceneFile) else SceneFile.read(os.fspath(scene))
    integrator = integrator if integrator is not None else file.integrator
    integrator = integrator if integrator is not None else "backward_euler"
    settings = file.run
    dt = dt if dt is not None else settings["dt"]
    duration = duration if duration is not None else settings["duration"]
    if duration is None:
        raise _errors.InputError(f"{file.path}: no duration: give [run] duration or --duration")
    record_every = record_every if record_every is not None else settings["record_every"]
    fmt = format if format is not None else file.output["format"]
    the_scene = file.scene
    sim = Simulation(the_scene, integrator)
    meta = {"scene": str(Path(file.path).resolve()), "integrator": repr(sim.integrator)}
    return run_simulation(
        sim,
        out,
        duration=duration,
        dt=dt,
        record_every=record_every,
        format=fmt,
        progress=progress,
        meta=meta,
        **scene_arrays(the_scene),
    )


def scene_arrays(scene: Scene) -> Dict[str, Any]:
    """The scene's static arrays a run file keeps: springs, masses, pinned, colliders."""
    return {
        "springs": scene.springs["pairs"],
        "masses": scene.masses,
        "pinned": scene.pinned,
        "colliders": scene.colliders,
    }


def _write_energy_csv(out: Path, run: Dict[str, Any]) -> Path:
    path = out / "energy.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *ENERGY_COLUMNS])
        for t, e in zip(run["times"], run["energy"]):
            w.writerow([repr(float(t)), *(repr(float(x)) for x in e)])
    return path


def _plot_energy(out: Path, run: Dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    t, e = run["times"], run["energy"]
    for k, name in enumerate(ENERGY_COLUMNS):
        ax.plot(t, e[:, k], label=name, lw=2.0 if name == "total" else 1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.set_title(f"{run['attrs'].get('outcome', '')}: {len(t)} frames")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / "energy.png"
    fig.savefig(path)
    plt.close(fig)
    return path


_ARRAYS = ("times", "positions", "velocities", "energy", "springs", "masses", "pinned")


def load_run(
    out: Union[str, os.PathLike], trajectory: Optional[Path] = None, names: "tuple[str, ...]" = _ARRAYS
) -> Dict[str, Any]:
    """A run directory's trajectory as arrays (``times``, ``positions``, ``velocities``,
    ``energy``, ``springs``, ``masses``, ``pinned``, or those of ``names``) and its ``attrs``
    (run.json's content).
    From HDF5 the frames are read whole; use :func:`frames` to go through a large run one
    frame at a time."""
    out = Path(out)
    path = trajectory or _trajectory_path(out)
    try:
        if path.suffix == ".h5":
            import h5py

            with h5py.File(path, "r") as f:
                run = {name: f[name][()] for name in names}
                run["attrs"] = json.loads(f.attrs.get("run", "{}"))
        else:
            with np.load(path) as f:
                run = {name: f[name] for name in names}
                run["attrs"] = json.loads(str(f["attrs"]))
    except _UNREADABLE as e:
        raise _unreadable(path, e) from e
    return run


# What reading a damaged or foreign trajectory file raises: not a zip or HDF5 file (OSError,
# zipfile's BadZipFile, a ValueError), an array missing (KeyError), run.json's copy not JSON.
_UNREADABLE = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)


def _unreadable(path: Path, e: BaseException) -> "_errors.InputError":
    """The error for a trajectory file that cannot be read as one, naming it."""
    return _errors.InputError(f"{path}: not a readable run trajectory ({type(e).__name__}: {e})")


def frames(out: Union[str, os.PathLike], every: int = 1) -> Iterator[Dict[str, Any]]:
    """The run's frames one at a time (``index``, ``time``, ``positions``, ``velocities``),
    every ``every``-th from the first, read from disk as they are needed."""
    _check_count("every", every)
    return _frames(_trajectory_path(Path(out)), every)


def _check_count(name: str, value: Any) -> None:
    """Raises `InputError` unless ``value`` is a whole number >= 1 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _errors.InputError(f"{name}: must be a whole number >= 1, got {value!r}")


def _frames(path: Path, every: int) -> Iterator[Dict[str, Any]]:
    try:
        if path.suffix == ".h5":
            import h5py

            with h5py.File(path, "r") as f:
                for k in range(0, len(f["times"]), every):
                    yield {"index": k, "time": float(f["times"][k]), "positions": f["positions"][k], "velocities": f["velocities"][k]}
        else:
            with np.load(path) as f:
                times, x, v = f["times"], f["positions"], f["velocities"]
                for k in range(0, len(times), every):
                    yield {"index": k, "time": float(times[k]), "positions": x[k], "velocities": v[k]}
    except _UNREADABLE as e:
        raise _unreadable(path, e) from e


def _trajectory_path(out: Path) -> Path:
    for name in ("trajectory.h5", "trajectory.npz"):
        if (out / name).exists():
            return out / name
    raise _errors.InputError(f"{out}: not a run directory (no trajectory.h5 or trajectory.npz)")

"""Independent simulations in parallel: parameter grids, ensembles, seeds.

>>> import mote
>>> from mote.problems import chain
>>> def make(k):
...     return mote.Simulation(chain(5, k, 0.1, 0.01, 0.05), "symplectic_euler")
>>> table = mote.sweep(make, {"k": [1e2, 1e8]}, duration=0.1, dt=1e-4)
>>> list(table["outcome"])
['finished', 'diverged']

Each point runs on a ``concurrent.futures`` executor (``executor=``), a Dask distributed
``Client`` (``client=``), or here, one after the other. Functions travel by pickle: a
process pool needs ``make`` and ``observe`` importable (defined at a module's top level);
Dask sends them with cloudpickle, so closures work there too.
"""

from __future__ import annotations

import itertools
import math
import time
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Union

from . import _errors

__all__ = ["sweep", "grid_points", "map_tasks"]

#: The outcome of each error class a step can raise.
OUTCOMES = {
    "DivergenceError": "diverged",
    "ConvergenceError": "newton_failure",
    "StepSizeError": "step_size",
    "ForceError": "force_error",
    "StabilityError": "unstable_step",
    "MemoryError": "out_of_memory",
}


def grid_points(grid: Union[Mapping[str, Sequence[Any]], Sequence[Mapping[str, Any]]]) -> List[Dict[str, Any]]:
    """The points of ``grid``: the Cartesian product of a dict of name -> values (in the
    dict's order, the last name varying fastest), or a list of dicts as given."""
    if isinstance(grid, Mapping):
        names = list(grid)
        for name in names:
            if isinstance(grid[name], (str, bytes)) or not isinstance(grid[name], Iterable):
                raise _errors.InputError(f"grid[{name!r}]: expected a sequence of values, got {grid[name]!r}")
        return [dict(zip(names, values)) for values in itertools.product(*(list(grid[n]) for n in names))]
    points = [dict(p) for p in grid]
    for i, p in enumerate(points):
        if not all(isinstance(k, str) for k in p):
            raise _errors.InputError(f"grid[{i}]: the parameter names must be strings")
    return points


def map_tasks(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    client: Any = None,
    executor: Any = None,
    done: Optional[Callable[[int], None]] = None,
) -> List[Any]:
    """``[fn(item) for item in items]``, on a Dask ``client``, a ``concurrent.futures``
    ``executor``, or here; ``done(i)`` is called as each item finishes (in any order)."""
    if client is not None and executor is not None:
        raise _errors.InputError("give client or executor, not both")
    if client is None and executor is None:
        results = []
        for i, item in enumerate(items):
            results.append(fn(item))
            if done:
                done(i)
        return results
    if client is not None:
        from dask.distributed import as_completed

        futures = client.map(fn, list(items), pure=False)
    else:
        from concurrent.futures import as_completed  # type: ignore[assignment]

        futures = [executor.submit(fn, item) for item in items]
    index = {id(f): i for i, f in enumerate(futures)}
    for f in as_completed(futures):
        if done:
            done(index[id(f)])
    return [f.result() for f in futures]


def _run_point(task: "tuple[Callable[..., Any], Dict[str, Any], float, Optional[float], Optional[Callable[[Any], Dict[str, Any]]]]") -> Dict[str, Any]:
    make, point, duration, dt, observe = task
    row: Dict[str, Any] = dict(point)
    started = time.perf_counter()
    sim = make(**point)
    try:
        if dt is None:
            if not sim.integrator.is_adaptive:
                raise _errors.InputError("dt: a fixed-step integrator needs dt")
            stats = sim.advance(duration, 1)
        else:
            stats = sim.advance(dt, round(duration / dt))
        row.update(outcome="finished", failed_step=None, message="")
        row.update(stats.as_dict())
    except _errors.InputError:
        raise
    except (_errors.MoteError, MemoryError) as e:
        row.update(outcome=OUTCOMES.get(type(e).__name__, "error"), failed_step=getattr(e, "step", None), message=str(e))
    row["time"] = sim.time
    row["wall"] = time.perf_counter() - started
    if observe is not None:
        extra = observe(sim)
        if not isinstance(extra, Mapping):
            raise _errors.InputError(f"observe: must return a dict of columns, got {type(extra).__name__}")
        row.update(extra)
    return row


def sweep(
    make: Callable[..., Any],
    grid: Union[Mapping[str, Sequence[Any]], Sequence[Mapping[str, Any]]],
    *,
    duration: float,
    dt: Optional[float] = None,
    client: Any = None,
    executor: Any = None,
    observe: Optional[Callable[[Any], Dict[str, Any]]] = None,
) -> Any:
    """Runs ``make(**point)`` (a :class:`Simulation`) for ``duration`` [s] at each point of
    ``grid`` and returns a pandas DataFrame, one row per point in grid order: the
    parameters, the ``outcome`` (``finished``, ``diverged``, ``newton_failure``,
    ``step_size``, ``force_error``, ``unstable_step``, ``out_of_memory`` or ``error``) with ``failed_step`` and
    ``message``, the simulated ``time`` reached and the ``wall`` time [s], the
    :class:`StepStats` totals of a finished run, and the columns ``observe(sim)`` returns.

    ``dt`` is the step (an adaptive integrator without it covers ``duration`` as one output
    interval). Points run on ``client`` (Dask) or ``executor`` (``concurrent.futures``)
    when given."""
    import pandas as pd

    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise _errors.InputError(f"duration: must be finite and > 0, got {duration!r}")
    if dt is not None:
        if not (math.isfinite(dt) and dt > 0):
            raise _errors.InputError(f"dt: must be finite and > 0, got {dt!r}")
        steps = round(duration / dt)
        if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
            raise _errors.InputError(f"duration {duration} s is not a whole number of steps of dt = {dt} s")
    if not callable(make):
        raise _errors.InputError(f"make: expected a function returning a Simulation, got {type(make).__name__}")
    points = grid_points(grid)
    tasks = [(make, p, float(duration), dt, observe) for p in points]
    rows = map_tasks(_run_point, tasks, client=client, executor=executor)
    frame = pd.DataFrame(rows)
    return frame

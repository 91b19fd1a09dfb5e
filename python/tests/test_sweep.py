"""Sweeps of independent simulations: the same table serially, on a process pool and on a
Dask cluster of worker processes; and the stability report spread on Dask, cell for cell the
same as run here."""

from concurrent.futures import ProcessPoolExecutor

import json

import numpy as np
import pytest

import mote
from mote import report
from mote.__main__ import main
from mote.problems import chain

pd = pytest.importorskip("pandas")


def make(k, method="symplectic_euler"):
    """A 5-link chain of stiffness k: stable at dt = 1e-4 s for k up to about 1e4 N."""
    return mote.Simulation(chain(5, k, 0.01, 0.01, 0.05), method, stability="ignore")


def lowest(sim):
    return {"lowest_y": float(sim.positions[:, 1].min())}


GRID = {"k": [1e2, 1e3, 1e8], "method": ["symplectic_euler", "backward_euler"]}


def numbers(table):
    """The columns that must agree wherever the sweep runs (not the wall times)."""
    drop = [c for c in table.columns if c.endswith("_time") or c == "wall"]
    return table.drop(columns=drop)


@pytest.fixture(scope="module")
def serial():
    return mote.sweep(make, GRID, duration=0.05, dt=1e-4, observe=lowest)


def test_the_table_has_a_row_per_point_with_its_outcome(serial):
    assert len(serial) == 6
    assert list(serial["k"]) == [1e2, 1e2, 1e3, 1e3, 1e8, 1e8]
    outcome = dict(zip(zip(serial["k"], serial["method"]), serial["outcome"]))
    assert outcome[(1e8, "symplectic_euler")] == "diverged"
    assert all(outcome[(k, m)] == "finished" for k, m in outcome if (k, m) != (1e8, "symplectic_euler"))
    failed = serial[serial["outcome"] == "diverged"].iloc[0]
    assert failed["failed_step"] >= 1 and "diverged" in failed["message"].lower() or "non-finite" in failed["message"]
    done = serial[serial["outcome"] == "finished"]
    assert (done["steps"] == 500).all() and np.allclose(done["time"], 0.05, rtol=1e-12)
    # Backward Euler solves; symplectic Euler does not.
    iterations = done["newton_iterations"] + done["simplified_iterations"]
    assert (iterations[done["method"] == "backward_euler"] > 0).all()
    assert (iterations[done["method"] == "symplectic_euler"] == 0).all()
    # The observed column: the chain hangs below its anchor.
    assert (done["lowest_y"] < -0.2).all()


def test_a_process_pool_gives_the_same_table(serial):
    with ProcessPoolExecutor(2) as pool:
        table = mote.sweep(make, GRID, duration=0.05, dt=1e-4, observe=lowest, executor=pool)
    pd.testing.assert_frame_equal(numbers(table), numbers(serial))


def test_a_dask_cluster_gives_the_same_table_and_report(serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            # A closure travels by cloudpickle.
            stiff = 1e3
            table = mote.sweep(lambda k, method: make(k * stiff / 1e3, method), GRID, duration=0.05, dt=1e-4,
                               observe=lowest, client=client)
            pd.testing.assert_frame_equal(numbers(table), numbers(serial))
            # The report's cells, through the command line's --dask.
            assert main(["report", "stability", "--quick", "--no-progress", "--out", str(tmp_path / "dask"),
                         "--dask", cluster.scheduler_address]) == 0
    spread = json.loads((tmp_path / "dask" / "stability.json").read_text())
    here = report.stability(out=tmp_path / "here", quick=True, progress=False)
    here = json.loads((tmp_path / "here" / "stability.json").read_text())
    key = lambda c: (c["scene"], c.get("stiffness"), c["dt"], c["integrator"], c["outcome"], c.get("step"))  # noqa: E731
    assert [key(c) for c in spread["cells"] + spread["extreme"]] == [key(c) for c in here["cells"] + here["extreme"]]


def test_grids_and_bad_arguments():
    table = mote.sweep(make, [{"k": 1e2}, {"k": 1e3, "method": "rk4"}], duration=0.01, dt=1e-4)
    assert list(table["outcome"]) == ["finished", "finished"]
    assert table["method"].isna().tolist() == [True, False]
    assert mote.sweeps.grid_points({"a": [1, 2], "b": [3]}) == [{"a": 1, "b": 3}, {"a": 2, "b": 3}]
    with pytest.raises(mote.InputError, match="whole number of steps"):
        mote.sweep(make, {"k": [1.0]}, duration=0.01, dt=3e-3)
    with pytest.raises(mote.InputError, match="sequence"):
        mote.sweep(make, {"k": 1.0}, duration=0.01, dt=1e-4)
    with pytest.raises(mote.InputError, match="not both"):
        mote.sweep(make, {"k": [1.0]}, duration=0.01, dt=1e-4, client=object(), executor=object())
    # An adaptive method covers the duration without dt.
    table = mote.sweep(lambda k: mote.Simulation(chain(3, k, 0.01, 0.01, 0.05), mote.Tsit5(rtol=1e-6)), {"k": [50.0]}, duration=0.1)
    assert table["outcome"][0] == "finished" and table["accepted_steps"][0] > 1
    assert np.isfinite(table["local_error"][0])

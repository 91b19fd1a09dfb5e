"""Reliability (issue 15): long calls stop on Ctrl-C, runs are checked before they start, and
shapes parry cannot query are refused, never a panic, a hang or an abort."""

import os
import pickle
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import mote
import mote.problems as problems


def test_a_long_advance_stops_on_ctrl_c_at_a_completed_step():
    sim = mote.Simulation(problems.cloth(32, 1e3), "symplectic_euler")
    timer = threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        sim.advance(1e-5, 10**12)
    timer.join()
    assert 0 < sim.step_count < 10**12
    assert np.all(np.isfinite(sim.positions)) and np.all(np.isfinite(sim.velocities))
    assert sim.time == pytest.approx(sim.step_count * 1e-5, rel=1e-9)


def test_a_long_run_stops_on_ctrl_c_and_keeps_its_frames():
    sim = mote.Simulation(problems.cloth(32, 1e3), "symplectic_euler")
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt) as info:
        sim.run(duration=100.0, dt=1e-5, record_every=100)
    timer.join()
    frames = info.value.trajectory
    # Frames every 100 steps up to the last completed step, which is the simulation's state.
    assert 1 < len(frames) and 0 < sim.step_count < 10**7
    assert frames.stats.steps == sim.step_count and len(frames) == sim.step_count // 100 + 1
    np.testing.assert_allclose(frames.times, np.arange(len(frames)) * 100 * 1e-5, rtol=1e-9)


def test_a_run_that_fails_midway_keeps_its_frames():
    # Forward Euler far past its stable step on a stiff chain blows up after some steps.
    scene = problems.chain(10, 1e6, 0.0, 0.01, 0.05)
    sim = mote.Simulation(scene, "forward_euler", stability="ignore", energy_guard=1e3)
    with pytest.raises(mote.DivergenceError) as info:
        sim.run(duration=10.0, dt=1e-3, record_every=1)
    frames = info.value.trajectory
    assert info.value.step > 1 and len(frames) == info.value.step
    assert frames.stats.steps == sim.step_count == info.value.step - 1
    np.testing.assert_array_equal(frames.positions[-1], sim.positions)


def test_runs_are_checked_before_they_start():
    sim = mote.Simulation(problems.cloth(32, 1e3), "velocity_verlet")
    with pytest.raises(mote.InputError, match="more than a run can count"):
        sim.run(1e300, 1e-300)
    with pytest.raises(mote.InputError, match="not a whole number of steps") as info:
        sim.run(1.0, 0.3)
    assert (info.value.duration, info.value.dt) == (1.0, 0.3)
    with pytest.raises(MemoryError) as info:
        sim.run(86400.0, 1e-4)
    assert info.value.bytes > 4e13
    assert sim.step_count == 0
    assert sim.advance(1e-4, 0).converged


def test_a_compound_of_meshes_or_compounds_is_a_shape_error():
    ball = (mote.Sphere(0.5), (0, 0, 0), (0, 0, 0))
    inner = mote.Compound([ball])
    with pytest.raises(mote.ShapeError, match=r"parts\[1\] is a compound"):
        mote.Compound([ball, (inner, (1, 0, 0), (0, 0, 0))])


def test_a_cloth_too_small_is_a_scene_error():
    for n in [0, 1]:
        with pytest.raises(mote.SceneError, match="cloth size n") as info:
            problems.cloth(n)
        assert info.value.value == n


@pytest.mark.parametrize("args, message", [(["--seconds", "0"], "--seconds: must be > 0"), (["--n", "0"], "--n: the cloth needs")])
def test_the_demo_refuses_bad_arguments_without_a_traceback(args, message):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "mote", "demo", *args], capture_output=True, text=True)
    assert result.returncode == 2 and message in result.stderr
    assert "Traceback" not in result.stderr


def test_pinned_takes_booleans_or_indices_and_refuses_the_rest():
    scene = mote.Scene()
    scene.add_particles(np.zeros((3, 3)), pinned=[0, 1])
    assert scene.pinned.tolist() == [True, True, False]
    scene.add_particles(np.zeros((2, 3)), pinned=[False, True])
    assert scene.pinned.tolist()[3:] == [False, True]
    scene.add_particles(np.zeros((2, 3)), pinned=True)
    for bad in ["False", [0.5], [2]]:
        with pytest.raises(mote.InputError, match="pinned"):
            scene.add_particles(np.zeros((2, 3)), pinned=bad)
    assert scene.particle_count == 7


def test_an_index_past_2_63_is_named_as_it_was_given():
    scene = mote.Scene()
    scene.add_particles(np.zeros((2, 3)))
    with pytest.raises(mote.SceneError, match=f"particle index {2**63} out of range"):
        scene.pin(2**63)


def test_a_negative_spring_endpoint_is_named_by_row_and_column():
    scene = mote.Scene()
    scene.add_particles(np.zeros((3, 3)))
    with pytest.raises(mote.InputError, match=r"pairs\[1\]\[1\]: index must be >= 0, got -1"):
        scene.add_springs([[0, 1], [1, -1]], stiffness=1.0)
    assert scene.spring_count == 0


def test_a_measurement_too_long_to_count_is_refused():
    from mote import _mote

    problem = _mote.Problem("harmonic")
    with pytest.raises(mote.InputError, match="per_sample"):
        problem.measure("rk4", 2**64 - 1)
    with pytest.raises(mote.InputError, match="repeats"):
        problem.measure("rk4", 1, repeats=10**6)
    assert problem.measure("rk4", 2, repeats=1)["steps"] > 0


def test_shapes_too_large_to_query_are_refused():
    # parry's contact search panicked in every step against these (PanicException escapes
    # `except MoteError`); they are refused when built, naming the parameter.
    with pytest.raises(mote.ShapeError, match=r"heights\[0\]\[0\]") as info:
        mote.HeightField([[1e300, -1e300], [0.0, 0.0]])
    assert info.value.value == 1e300 and info.value.parameter == "heights[0][0]"
    with pytest.raises(mote.ShapeError, match="largest extent"):
        mote.Capsule((1e300, 0, 0), (-1e300, 0, 0), 0.3)
    mote.Sphere(1e100)  # the largest extent is accepted


def test_shapes_copy_their_arguments_and_pickle_their_geometry(tmp_path):
    import pickle

    cube = [[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)]
    points = [list(p) for p in cube]
    hull = mote.ConvexHull(points)
    normal = [0.0, 1.0, 0.0]
    plane = mote.HalfSpace(normal, 0.0)
    points[0][0] = 100.0  # the caller's list changes after the shapes were made
    normal.append(5.0)
    assert pickle.loads(pickle.dumps(hull))._params["points"][0][0] == 0.0
    assert pickle.loads(pickle.dumps(plane))._params["normal"].shape == (3,)
    with pytest.raises(ValueError):
        hull._params["points"][0, 0] = 1.0  # read-only

    obj = tmp_path / "tetra.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    mesh = mote.TriMesh.from_obj(obj)

    def drop(shape):
        scene = mote.Scene(gravity=(0.0, -9.8, 0.0))
        scene.add_particles([[0.2, 1.5, 0.2]])
        if shape is not None:
            scene.add_collider(shape)
        sim = mote.Simulation(scene, "symplectic_euler")
        sim.advance(1e-3, 700)
        return sim.positions

    before = drop(mesh)
    restored = pickle.dumps(mesh)
    obj.unlink()  # the resumed run does not need the file
    np.testing.assert_array_equal(drop(pickle.loads(restored)), before)
    assert before[0, 0] > 0.2  # it hit the slanted face and moved along it
    assert not np.allclose(before, drop(None))


def test_threads_share_a_simulation():
    sim = mote.Simulation(problems.cloth(16, 1e3), "symplectic_euler")
    errors = []

    def stepper():
        try:
            sim.advance(1e-5, 20000)
        except Exception as e:  # pragma: no cover - the failure being tested for
            errors.append(e)

    thread = threading.Thread(target=stepper)
    thread.start()
    seen = []
    while thread.is_alive():
        # Each read waits for the step in progress and sees a completed one.
        seen.append(sim.step_count)
        assert np.all(np.isfinite(sim.positions))
    thread.join()
    assert not errors and sim.step_count == 20000
    assert seen == sorted(seen)


def test_a_force_callback_calling_its_own_simulation_is_refused():
    scene = problems.cloth(4, 1e3)
    box = {}

    def force(x, v, t):
        box["sim"].positions  # would wait for the step that calls this callback
        return np.zeros_like(x)

    scene.add_force(force)
    box["sim"] = sim = mote.Simulation(scene, "symplectic_euler")
    with pytest.raises(mote.InputError, match="its own step"):
        sim.step(1e-4)
    assert sim.step_count == 0


def _interrupt_after(seconds):
    timer = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    return timer


def test_a_long_measurement_stops_on_ctrl_c():
    from mote import _mote

    problem = _mote.Problem("harmonic")
    timer = _interrupt_after(0.3)
    with pytest.raises(KeyboardInterrupt):
        problem.measure("rk4", 2**40, repeats=1)  # 2e13 steps: hours
    timer.join()
    assert problem.measure("rk4", 2, repeats=1)["steps"] > 0


def test_computing_a_reference_stops_on_ctrl_c_and_can_start_again():
    from mote import _mote

    problem = _mote.Problem("cloth")  # its RK4 reference takes over a second
    timer = _interrupt_after(0.2)
    with pytest.raises(KeyboardInterrupt):
        problem.reference()
    timer.join()
    dt, agreement = problem.reference()
    assert dt > 0 and agreement < 1e-6


def test_a_panic_reaches_python_as_an_internal_error():
    from mote import _mote

    with pytest.raises(mote.InternalError, match="a panic raised on purpose in Simulation.step") as info:
        _mote._panic_in("Simulation.step")
    assert info.value.call == "_panic_in"


@pytest.mark.parametrize("integrator, calls", [("backward_euler", 127), ("implicit_midpoint", 57)])
def test_a_callback_exception_propagates_from_every_evaluation_of_a_step(integrator, calls):
    # A stiff cloth-3 step of 0.2 s takes 12 (6) Newton iterations with 23 (1) line-search
    # backtracks and calls the force `calls` times: the initial guess, finite-difference
    # Jacobian columns and line-search trials. Whichever call raises, the step raises that
    # very exception and leaves the state as it was.
    class Boom(Exception):
        pass

    for failing in range(1, calls + 2):
        count = [0]

        def force(x, v, t):
            count[0] += 1
            if count[0] == failing:
                raise Boom(failing)
            return -0.01 * v

        scene = problems.cloth(3, 1e4)
        scene.add_force(force)
        sim = mote.Simulation(scene, integrator, stability="ignore")
        before = sim.positions
        if failing > calls:  # no call fails: the step converges after exactly `calls` calls
            assert sim.step(0.2).converged and count[0] == calls
            continue
        with pytest.raises(Boom) as info:
            sim.step(0.2)
        assert info.value.args == (failing,)
        assert sim.step_count == 0
        np.testing.assert_array_equal(sim.positions, before)


def test_one_and_two_threads_give_the_same_bits_and_pickle():
    def run(threads):
        scene = problems.cloth(150, 1e3)  # 22,500 particles: enough to step on two threads
        scene.add_collider(mote.HalfSpace((0.0, 1.0, 0.0), 1.0 - 2e-8))
        sim = mote.Simulation(scene, "symplectic_euler", threads=threads)
        sim.advance(5e-6, 10)
        return sim

    one, two = run(1), run(2)
    assert (one.threads, two.threads) == (1, 2)
    np.testing.assert_array_equal(one.positions, two.positions)
    np.testing.assert_array_equal(one.velocities, two.velocities)
    again = pickle.loads(pickle.dumps(two))
    assert again.threads == 2
    again.advance(5e-6, 10)
    two.advance(5e-6, 10)
    np.testing.assert_array_equal(again.positions, two.positions)
    with pytest.raises(mote.InputError, match="threads"):
        mote.Simulation(problems.cloth(3, 1e3), threads=0)
    # Above the limit (1024): a pool of 100,000 threads took minutes to start.
    with pytest.raises(mote.InputError, match="threads"):
        mote.Simulation(problems.cloth(3, 1e3), threads=100_000)


def test_one_long_implicit_step_stops_on_ctrl_c_and_leaves_the_state():
    # Backward Euler's first step on cloth-100 at k = 1e7 is a Newton solve of about 180
    # iterations (benches/README.md: tens of seconds here). Ctrl-C 0.5 s into it stops the
    # solve within an iteration (the check runs every 50 ms; an iteration takes 0.1 to 0.2 s
    # here), not when the step ends: the step is not taken.
    import time

    sim = mote.Simulation(problems.cloth(100, 1e7), "backward_euler")
    timer = _interrupt_after(0.5)
    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        sim.step(1 / 60)
    stopped = time.monotonic() - started
    timer.join()
    assert sim.step_count == 0 and sim.time == 0.0
    np.testing.assert_array_equal(sim.positions, problems.cloth(100, 1e7).positions)
    # Far below the solve's own duration: the 0.5 s wait, an iteration, the GIL.
    assert stopped < 5.0, f"stopped after {stopped:.1f} s"
    # The simulation goes on from there.
    sim.step(1e-4)
    assert sim.step_count == 1


def test_scenes_too_large_to_hold_are_refused_not_aborted():
    # cloth(2**40) overflowed n^2 and pushed springs until the kernel killed the process.
    with pytest.raises(mote.SceneError) as info:
        problems.cloth(2**40)
    assert info.value.max == 2**32 - 1
    # 1600^3 particles fit a scene's 32-bit numbers; their 3.7e10 springs (about 2 TB) do not
    # fit memory.
    with pytest.raises(MemoryError) as info:
        problems.hanging_block(1600, 1e3)
    assert (info.value.what, info.value.count) == ("springs", 9 * 1600**3)


def test_problems_come_with_the_package():
    # `import mote` is enough for `mote.problems`, as the README writes it.
    code = "import mote; print(mote.problems.cloth(3).particle_count)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "9", out.stderr


def test_making_a_large_implicit_simulation_stops_on_ctrl_c():
    # faer's ordering and symbolic factorisation of cloth-500's Newton matrix take about 5 s
    # here and cannot check for signals: the simulation is made on a thread that Ctrl-C
    # abandons (before, the interrupt waited for the whole of it).
    scene = problems.cloth(500)
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        mote.Simulation(scene, "backward_euler")
    timer.join()
    # Within a few signal checks (50 ms each) of the interrupt, on a loaded machine.
    assert time.perf_counter() - started < 2.0
    assert mote.Simulation(problems.cloth(3), "backward_euler").step(1 / 60).converged

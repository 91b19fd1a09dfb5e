"""numpy interop, state in and out, pickling, reprs, trajectories, the GIL."""

import copy
import pickle
import threading
import time

import numpy as np
import pytest

import mote
import mote.problems as problems
from conftest import oscillator


def test_array_likes_are_accepted_where_convertible():
    scene = mote.Scene(gravity=[0, -9.8, 0])
    a = scene.add_particles([[0, 0, 0], (1, 0, 0)])                      # lists and tuples, ints
    b = scene.add_particles(np.arange(6, dtype=np.float32).reshape(2, 3), masses=np.array([1, 2], np.int32))
    assert a.dtype == np.int64 and list(a) == [0, 1] and list(b) == [2, 3]
    scene.add_springs(np.array([[0, 1], [2, 3]], dtype=np.uint8), stiffness=[10, 20])
    scene.pin(np.int64(0))
    np.testing.assert_array_equal(scene.masses, [1, 1, 1, 2])
    np.testing.assert_array_equal(scene.pinned, [True, False, False, False])
    assert scene.add_particles(np.empty((0, 3))).size == 0


@pytest.mark.parametrize("positions", [[0, 0, 0], [[0, 0]], np.zeros((2, 3, 1)), "abc", [[0, "x", 1]]])
def test_wrong_shapes_and_types_are_refused(positions):
    scene = mote.Scene()
    with pytest.raises(mote.InputError):
        scene.add_particles(positions)
    assert scene.particle_count == 0


def test_float_indices_are_refused():
    scene = mote.Scene()
    scene.add_particles(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]])
    with pytest.raises(mote.InputError, match="integer"):
        scene.add_springs([[0.0, 1.0]], stiffness=1.0)
    with pytest.raises(mote.InputError, match=r"\(N, 2\)"):
        scene.add_springs([0, 1], stiffness=1.0)
    assert scene.spring_count == 0


def test_positions_are_copies_and_follow_the_steps():
    sim = mote.Simulation(oscillator(), "symplectic_euler")
    before = sim.positions
    before[1, 0] = 99.0  # a copy: the simulation is not touched
    assert sim.positions[1, 0] == pytest.approx(1.1)
    sim.advance(0.01, 10)
    assert sim.positions[1, 0] < 1.1 and sim.time == pytest.approx(0.1)
    assert sim.step_count == 10


def test_state_round_trip_and_bit_for_bit_resume():
    sim = mote.Simulation(oscillator(), mote.BackwardEuler())
    sim.advance(0.05, 7)
    saved = sim.state()
    assert (saved.time, saved.step) == (pytest.approx(0.35), 7)
    sim.advance(0.05, 5)
    after = sim.positions
    sim.set_state(saved)
    sim.advance(0.05, 5)
    np.testing.assert_array_equal(sim.positions, after)
    with pytest.raises(mote.StateError):
        sim.set_state(mote.State(0.0, np.zeros((3, 3)), np.zeros((3, 3))))
    with pytest.raises(mote.StateError):
        sim.set_state(mote.State(0.0, [[0, 0, 0], [np.nan, 0, 0]], np.zeros((2, 3))))


def gravity_wind(x, v, t):
    return np.tile([0.1, 0.0, 0.0], (len(x), 1))


@pytest.mark.parametrize("integrator, dt", [("velocity_verlet", 1e-3), (mote.BackwardEuler(mote.NewtonOptions(position_tolerance=0.0, tolerance=1e-12)), 1 / 60)])
def test_pickle_and_copy_resume_bit_for_bit(integrator, dt):
    scene = problems.cloth(6, 1e3)
    scene.add_collider(mote.Sphere(0.2), position=(0.5, 0.6, 0.5), material=mote.Material.inelastic().with_friction(0.3))
    scene.add_force(gravity_wind)
    sim = mote.Simulation(scene, integrator)
    sim.advance(dt, 20)
    for clone in [pickle.loads(pickle.dumps(sim)), copy.copy(sim), copy.deepcopy(sim)]:
        assert repr(clone) == repr(sim)
        a, b = sim.state(), clone.state()
        np.testing.assert_array_equal(a.positions, b.positions)
    clone = pickle.loads(pickle.dumps(sim))
    sim.advance(dt, 10)
    clone.advance(dt, 10)
    np.testing.assert_array_equal(sim.positions, clone.positions)
    np.testing.assert_array_equal(sim.velocities, clone.velocities)


def test_scene_pickles_with_its_shapes():
    scene = mote.Scene(gravity=(0, -9.8, 0), drag=0.1, particle_radius=0.01)
    scene.add_particles(np.zeros((2, 3)) + [[0, 1, 0], [0, 2, 0]])
    shapes = [
        mote.HalfSpace(), mote.Cuboid([1, 0.1, 1]), mote.Capsule([0, 0, 0], [1, 0, 0], 0.1),
        mote.Cylinder(0.5, 0.2), mote.ConvexHull(np.eye(3).tolist() + [[0, 0, 0]]),
        mote.TriMesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]]),
        mote.HeightField(np.zeros((3, 4)), (2, 1, 2)),
        mote.Compound([(mote.Sphere(0.1), (0, 0, 0), (0, 0, 0)), (mote.Cuboid([0.1] * 3), (1, 0, 0), (0, 0.3, 0))]),
    ]
    for shape in shapes:
        scene.add_collider(shape, material=mote.Material.elastic(), velocity=(0, 0, 0.1))
        assert pickle.loads(pickle.dumps(shape)).kind == shape.kind
    clone = pickle.loads(pickle.dumps(scene))
    assert repr(clone) == repr(scene)
    assert clone.collider_count == len(shapes)


def test_reprs_say_what_is_inside():
    scene = oscillator()
    assert repr(scene).startswith("mote.Scene(2 particles, 1 springs, 0 colliders")
    sim = mote.Simulation(scene, mote.ImplicitMidpoint())
    stats = sim.advance(0.01, 3)
    assert "implicit midpoint" in repr(sim) and "step 3" in repr(sim)
    assert repr(stats).startswith("mote.StepStats(steps=3")
    d = stats.as_dict()
    assert d["steps"] == 3 and d["newton_iterations"] == stats.newton_iterations
    assert set(d) >= {"force_evaluations", "jacobian_assemblies", "factorizations", "time_of_impact_queries"}
    assert repr(mote.BackwardEuler(mote.NewtonOptions(max_iterations=5))).startswith(
        "mote.BackwardEuler(mote.NewtonOptions(position_tolerance=1e-6, tolerance=0e0"
    )


def test_trajectory_records_frames():
    sim = mote.Simulation(oscillator(), "rk4")
    traj = sim.run(duration=1.0, dt=0.01, record_every=10)
    assert len(traj) == 11
    assert traj.positions.shape == (11, 2, 3) and traj.velocities.shape == (11, 2, 3)
    np.testing.assert_allclose(traj.times, np.linspace(0, 1, 11), atol=1e-12)
    np.testing.assert_allclose(traj.energies, traj.energies[0], rtol=1e-9)
    assert traj.stats.steps == 100


def test_integrator_names_and_options():
    names = [name for name, _, _, _ in mote.integrators()]
    assert names == [
        "forward_euler", "symplectic_euler", "velocity_verlet", "rk4", "tsit5", "dop853",
        "backward_euler", "implicit_midpoint", "trbdf2", "kencarp4",
    ]
    for name in names:
        assert mote.Simulation(oscillator(), name).step(0.01).steps == 1
    options = mote.NewtonOptions(
        position_tolerance=1e-7,
        tolerance=1e-10,
        estimate_error=True,
        hessian=mote.Hessian.Projected,
        linear_solver=mote.LinearSolver.conjugate_gradient(tolerance=1e-10, max_iterations=50),
    )
    cg = mote.BackwardEuler(options)
    assert cg.options == options and cg.options.hessian == mote.Hessian.Projected
    assert pickle.loads(pickle.dumps(cg)).options == cg.options
    assert pickle.loads(pickle.dumps(mote.Hessian.Projected)) == mote.Hessian.Projected
    assert mote.BackwardEuler(mote.NewtonOptions.linearized()).options.max_iterations == 1
    assert mote.BackwardEuler().options == mote.NewtonOptions()
    with pytest.raises(mote.InputError):
        mote.Simulation(oscillator(), "leapfrog")
    with pytest.raises(mote.InputError):
        mote.LinearSolver.conjugate_gradient(tolerance=0.0)
    with pytest.raises(TypeError):
        mote.NewtonOptions(linear_solver="lu")


def test_mixed_precision_cholesky_is_named_pickles_and_solves_as_double():
    """The mixed-precision solver round-trips by name and pickle, and its linearised steps on a
    cloth stay within 1e-6 of the distance fallen of the double-precision ones: the solves
    it refines stop at 1e-6 of their size (tests/mixed_precision.rs); this damped cloth's
    Newton-CG, which starts from a checked single-precision solve, measured 9e-10."""
    mixed = mote.LinearSolver.mixed_precision_cholesky()
    assert repr(mixed) == "mote.LinearSolver.mixed_precision_cholesky()"
    assert pickle.loads(pickle.dumps(mixed)) == mixed != mote.LinearSolver.cholesky()
    # NewtonOptions.linearized() with the solver chosen.
    def linearized(solver):
        return mote.NewtonOptions(
            max_iterations=1, position_tolerance=0.0, line_search=False,
            accept_unconverged=True, linear_solver=solver,
        )

    assert linearized(mote.LinearSolver.cholesky()) == mote.NewtonOptions.linearized()
    options = linearized(mixed)
    assert pickle.loads(pickle.dumps(mote.BackwardEuler(options))).options == options
    runs = []
    for solver in (mote.LinearSolver.cholesky(), mixed):
        sim = mote.Simulation(problems.cloth(24, 1e4), mote.BackwardEuler(linearized(solver)))
        sim.advance(1.0 / 60.0, 5)
        runs.append(np.array(sim.state().positions))
    start = np.array(problems.cloth(24, 1e4).positions)
    fallen = np.abs(runs[0] - start).max()
    assert fallen > 1e-3
    assert np.abs(runs[1] - runs[0]).max() <= 1e-6 * fallen


def test_steps_release_the_gil():
    """A Python thread keeps running while a long step runs in Rust."""
    sim = mote.Simulation(problems.cloth(24, 1e3), mote.BackwardEuler())
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    thread = threading.Thread(target=count)
    thread.start()
    started = time.perf_counter()
    sim.advance(1 / 60, 20)
    finished = time.perf_counter()
    done.set()
    thread.join()
    during = [t for t in ticks if started < t < finished]
    assert len(during) >= 5, f"{len(during)} ticks during a {finished - started:.3f} s step"


def test_material_energy_and_ready_made_scenes():
    m = mote.Material.restitution(0.5).with_friction(0.2)
    assert (m.restitution_coefficient, m.friction) == (0.5, 0.2)
    assert pickle.loads(pickle.dumps(m)) == m
    assert mote.Material.sticky().restitution_coefficient is None
    # cloth-4 from Rust's problems::cloth: 2N(N-1) + 2(N-1)^2 + 2N(N-2) springs.
    scene = problems.cloth(4, 1e3)
    assert (scene.particle_count, scene.spring_count) == (16, 24 + 18 + 16)
    clone = pickle.loads(pickle.dumps(scene))
    np.testing.assert_array_equal(clone.positions, scene.positions)
    assert problems.cloth_on_sphere(4).collider_count == 2
    e = mote.Simulation(scene, "symplectic_euler").energy()
    assert e.total() == e.kinetic + e.gravitational + e.spring
    assert e.scale() == e.kinetic + e.spring + abs(e.gravitational)
    with pytest.raises(mote.InputError):
        scene._problem("cloth", [4.0, 1e3])  # only into an empty scene

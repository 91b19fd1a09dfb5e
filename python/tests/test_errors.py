"""Every exception class is reached, messages name the culprit, refused calls leave the scene
unchanged, and a force callback's own exception propagates unchanged."""

import numpy as np
import pytest

import mote
from conftest import oscillator


def two_particles():
    scene = mote.Scene()
    scene.add_particles([[0, 0, 0], [1, 0, 0]])
    return scene


def test_the_tree():
    for cls in [mote.InputError, mote.SceneError, mote.StateError, mote.TimeStepError]:
        assert issubclass(cls, mote.MoteError) and issubclass(cls, ValueError)
    for cls in [mote.DivergenceError, mote.ConvergenceError, mote.ForceError, mote.InternalError]:
        assert issubclass(cls, mote.MoteError) and issubclass(cls, RuntimeError)
    assert issubclass(mote.ShapeError, mote.SceneError)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda s: s.add_particles([[0, 0, 0], [0, 1, 0]], masses=[1.0, -2.0]), r"particles\[3\]: mass"),
        (lambda s: s.add_particles([[0, 0, np.nan]]), r"particles\[2\]: position is not finite"),
        (lambda s: s.add_particles([[0, 0, 0]], radii=-1.0), r"particles\[2\]: radius"),
        (lambda s: s.add_springs([[0, 1], [0, 7]], stiffness=1.0), r"springs\[1\]: endpoint 7 out of range"),
        (lambda s: s.add_springs([[0, 0]], stiffness=1.0), r"springs\[0\]: joins particle 0 to itself"),
        (lambda s: s.add_springs([[0, 1]], stiffness=1.0, rest_lengths=0.0), r"springs\[0\]: rest length must be finite and > 0, got 0"),
        (lambda s: s.add_springs([[0, 1]], stiffness=-1.0), r"springs\[0\]: stiffness"),
        (lambda s: s.add_springs([[0, 1]], stiffness=1.0, damping=np.inf), r"springs\[0\]: damping"),
        (lambda s: s.pin([0, 5]), r"particle index 5 out of range"),
        (lambda s: s.set_drag(-1.0), r"drag"),
        (lambda s: s.set_gravity([0, np.nan, 0]), r"gravity"),
        (lambda s: s.add_collider(mote.HalfSpace(), material=mote.Material.restitution(1.5)), r"colliders\[0\]: restitution must be in \[0, 1\], got 1.5"),
        (lambda s: s.add_collider(mote.HalfSpace(), material=mote.Material.inelastic().with_friction(-0.1)), r"colliders\[0\]: friction"),
    ],
)
def test_scene_errors_name_the_culprit_and_change_nothing(call, message):
    scene = two_particles()
    before = (scene.particle_count, scene.spring_count, scene.collider_count, repr(scene))
    with pytest.raises(mote.SceneError, match=message):
        call(scene)
    assert (scene.particle_count, scene.spring_count, scene.collider_count, repr(scene)) == before
    np.testing.assert_array_equal(scene.pinned, [False, False])


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: mote.Sphere(-1.0), "sphere: radius must be > 0, got -1"),
        (lambda: mote.Cuboid([1, np.nan, 1]), "cuboid: half_extents.y is not finite"),
        (lambda: mote.TriMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]), "refers to vertex 3"),
        (lambda: mote.TriMesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]), "zero area"),
        (lambda: mote.ConvexHull([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), "not all in one plane"),
        (lambda: mote.HeightField([[0.0, 1.0]]), "at least 2x2"),
        (lambda: mote.TriMesh.from_obj("/nonexistent.obj"), "OBJ file"),
        (lambda: mote.Compound([]), "no parts"),
    ],
)
def test_shape_errors(make, message):
    with pytest.raises(mote.ShapeError, match=message):
        make()


def test_input_state_and_time_step_errors():
    scene = two_particles()
    with pytest.raises(mote.InputError, match=r"velocities: expected shape \(1, 3\)"):
        scene.add_particles([[0, 0, 0]], velocities=[[0, 0, 0], [1, 1, 1]])
    with pytest.raises(mote.InputError, match="masses"):
        scene.add_particles([[0, 0, 0]], masses=[1.0, 2.0])
    with pytest.raises(mote.InputError, match="shape"):
        scene.add_collider("not a shape")
    assert scene.particle_count == 2 and scene.collider_count == 0
    sim = mote.Simulation(scene, "rk4")
    for dt in [0.0, -1.0, np.nan, np.inf]:
        with pytest.raises(mote.TimeStepError, match="dt"):
            sim.step(dt)
    with pytest.raises(mote.StateError, match="particles"):
        sim.set_state(mote.State(0.0, np.zeros((1, 3)), np.zeros((1, 3))))


def test_exceptions_carry_the_fields_of_their_rust_variant():
    scene = two_particles()
    with pytest.raises(mote.SceneError) as info:
        scene.add_springs([[0, 1]], stiffness=-2.0)
    assert (info.value.spring, info.value.stiffness) == (0, -2.0)
    with pytest.raises(mote.SceneError) as info:
        scene.add_springs([[0, 5]], stiffness=1.0)
    assert (info.value.spring, info.value.particle, info.value.particle_count) == (0, 5, 2)
    with pytest.raises(mote.ShapeError) as info:
        mote.Sphere(-1.0)
    assert (info.value.shape, info.value.parameter, info.value.value) == ("sphere", "radius", -1.0)
    sim = mote.Simulation(scene, "rk4")
    with pytest.raises(mote.TimeStepError) as info:
        sim.step(-1.0)
    assert info.value.dt == -1.0
    with pytest.raises(mote.StateError) as info:
        sim.set_state(mote.State(0.0, np.zeros((1, 3)), np.zeros((1, 3))))
    assert (info.value.scene_particles, info.value.state_particles) == (2, 1)
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(mote.StateError) as info:
        sim.set_state(mote.State(0.0, np.zeros((2, 3)), bad))
    assert (info.value.particle, info.value.quantity) == (1, "velocity")
    with pytest.raises(mote.StateError) as info:
        sim.set_state(mote.State(np.inf, np.zeros((2, 3)), np.zeros((2, 3))))
    assert info.value.time == np.inf


def test_divergence_names_the_step_and_the_particle():
    scene = oscillator(k=1e30)
    sim = mote.Simulation(scene, "forward_euler")
    before = sim.positions
    with pytest.raises(mote.DivergenceError) as info:
        sim.advance(1.0, 100)
    err = info.value
    assert err.particle == 1 and err.quantity in ("position", "velocity", "force") and err.step >= 1
    assert f"step {err.step}" in str(err)
    assert sim.step_count == err.step - 1  # the state before the failing step
    assert np.all(np.isfinite(sim.positions)) and sim.positions.shape == before.shape


def test_convergence_error_reports_iterations_and_residual():
    # An elastic pendulum swinging out of plane: the spring turns during the step, so one
    # Newton iteration cannot solve it.
    scene = mote.Scene(gravity=(0, -9.8, 0))
    scene.add_particles([[0, 0, 0], [1.2, 0.3, 0.1]], velocities=[[0, 0, 0], [0, 0, 2.0]])
    scene.pin(0)
    scene.add_springs([[0, 1]], stiffness=100.0, rest_lengths=1.0)
    sim = mote.Simulation(scene, mote.BackwardEuler(mote.NewtonOptions(max_iterations=1)))
    with pytest.raises(mote.ConvergenceError) as info:
        sim.step(0.1)
    assert info.value.iterations == 1 and info.value.residual > 0 and info.value.step == 1
    assert sim.step_count == 0


def test_a_newton_matrix_beyond_double_precision_is_a_convergence_error():
    # Particles of 1e-30 kg on springs of 1 N: h^2 k / (l m) is about 1e27 at this step,
    # beyond what a double-precision factorisation resolves, although the matrix is positive
    # definite. The error says so and names the cure, rather than a force the scene lacks.
    scene = mote.problems.chain(6, 1.0, 0.0, 1e-30, 0.05)
    velocities = np.zeros((7, 3))
    velocities[6, 0] = 1.0
    sim = mote.Simulation(scene, mote.BackwardEuler())
    sim.set_state(mote.State(0.0, sim.state().positions, velocities))
    with pytest.raises(mote.ConvergenceError, match="smaller dt") as info:
        sim.step(1.0 / 60.0)
    assert info.value.step == 1 and sim.step_count == 0


class Boom(Exception):
    pass


def test_a_force_callback_exception_propagates_unchanged():
    raised = Boom("from the callback")

    def force(x, v, t):
        if t > 0.05:
            raise raised
        return np.zeros_like(x)

    scene = oscillator()
    scene.add_force(force)
    for integrator in ["symplectic_euler", "backward_euler"]:
        sim = mote.Simulation(scene, integrator)
        with pytest.raises(Boom) as info:
            sim.advance(0.01, 100)
        assert info.value is raised
        assert sim.time <= 0.06 + 1e-12  # the state before the failing step


def test_a_force_callback_returning_garbage_is_a_force_error():
    scene = oscillator()
    scene.add_force(lambda x, v, t: np.zeros((5, 3)))
    with pytest.raises(mote.ForceError, match=r"forces\[0\]") as info:
        mote.Simulation(scene, "rk4").step(0.01)
    assert info.value.step == 1 and info.value.force == 0
    with pytest.raises(mote.InputError):
        scene.add_force("not callable")


def test_a_force_callback_returning_nan_is_named():
    scene = oscillator()
    scene.add_force(lambda x, v, t: np.full_like(x, np.nan))
    for integrator in ["symplectic_euler", "rk4", "backward_euler"]:
        sim = mote.Simulation(scene, integrator)
        with pytest.raises(mote.ForceError, match=r"forces\[0\] failed: it returned a non-finite force on particle") as info:
            sim.step(0.01)
        assert info.value.force == 0 and sim.time == 0.0


def test_a_python_force_with_and_without_jacobian_matches_the_builtin_drag():
    """Linear drag -c v from Python (finite differences, then an analytic Jacobian) under
    backward Euler gives the built-in drag's trajectory."""
    c = 0.7
    ref_scene = oscillator()
    ref_scene.set_drag(c)
    ref = mote.Simulation(ref_scene, mote.BackwardEuler(mote.NewtonOptions(position_tolerance=0.0, tolerance=1e-12)))
    ref.advance(0.05, 40)

    def drag(x, v, t):
        return -c * v

    def jacobian(x, v, t):
        n = len(x)
        return np.zeros((n, 3, 3)), np.tile(-c * np.eye(3), (n, 1, 1))

    for jac in [None, jacobian]:
        scene = oscillator()
        scene.add_force(drag, jacobian=jac)
        sim = mote.Simulation(scene, mote.BackwardEuler(mote.NewtonOptions(position_tolerance=0.0, tolerance=1e-12)))
        sim.advance(0.05, 40)
        # Finite differences: sqrt(eps) relative error in the Jacobian, which only changes how
        # fast Newton converges, not where: the step is solved to 1e-12.
        np.testing.assert_allclose(sim.positions, ref.positions, atol=1e-9)


def test_stability_estimate_warning_refusal_and_energy_guard():
    import warnings

    import mote.problems as problems

    scene = problems.cloth(10, 1e3)
    stable = scene.stable_dt("symplectic_euler")
    assert 0 < stable < 1e-3
    assert scene.stable_dt(mote.BackwardEuler()) == float("inf")
    assert scene.stable_dt("forward_euler") == 0.0
    sim = mote.Simulation(scene, "symplectic_euler")
    assert sim.stable_dt == stable
    with pytest.warns(mote.StabilityWarning, match="implicit integrator"):
        sim.step(2 * stable)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.step(2 * stable)  # warned once only
        mote.Simulation(scene, "symplectic_euler").step(0.5 * stable)
    strict = mote.Simulation(scene, "symplectic_euler", stability="refuse")
    with pytest.raises(mote.StabilityError) as info:
        strict.step(2 * stable)
    assert info.value.stable_dt == stable and strict.step_count == 0
    guarded = mote.Simulation(scene, "symplectic_euler", stability="ignore", energy_guard=10.0)
    with pytest.raises(mote.DivergenceError, match="energy grew") as info:
        guarded.advance(3 * stable, 10_000)
    assert info.value.ratio > 10 and guarded.step_count == info.value.step - 1
    with pytest.raises(mote.InputError):
        mote.Simulation(scene, "rk4", stability="maybe")

"""Physics through Python: convergence orders on the harmonic oscillator, the bouncing ball's
apex heights, momentum conservation, and the projectile."""

import math
import pickle

import numpy as np
import pytest

import mote
import mote.problems
from conftest import oscillator

# Expected order and the tolerance on the measured order: the error ratio at dt and dt/2 is
# taken in the asymptotic range (w dt = 0.01 ... 0.005), where it is within 5% of 2^p.
ORDERS = {
    "forward_euler": 1,
    "symplectic_euler": 1,
    "backward_euler": 1,
    "velocity_verlet": 2,
    "implicit_midpoint": 2,
    "rk4": 4,
}


def tight(name):
    """The integrator `name`, with Newton solved far below the error being measured."""
    implicit = {"backward_euler": mote.BackwardEuler, "implicit_midpoint": mote.ImplicitMidpoint}
    return implicit[name](mote.NewtonOptions(position_tolerance=0.0, tolerance=1e-13)) if name in implicit else name


def error_at(integrator, dt, t_end=1.0):
    sim = mote.Simulation(oscillator(), tight(integrator))
    sim.advance(dt, round(t_end / dt))
    exact = 0.1 * math.cos(t_end)
    return abs(sim.positions[1, 0] - 1.0 - exact)


@pytest.mark.parametrize("integrator", sorted(ORDERS))
def test_convergence_order_on_the_harmonic_oscillator(integrator):
    dt = 0.02 if ORDERS[integrator] < 4 else 0.1
    ratio = error_at(integrator, dt) / error_at(integrator, dt / 2)
    order = math.log2(ratio)
    assert abs(order - ORDERS[integrator]) < 0.07, f"{integrator}: order {order:.3f}"


def bounce_apexes(e, dt=1e-3, t_end=2.0):
    """Apex heights after each bounce, from the state right after it (ballistic, exact)."""
    scene = mote.Scene(gravity=(0.0, -9.8, 0.0))
    scene.add_particle([0.0, 1.0, 0.0])
    scene.add_collider(mote.HalfSpace(), material=mote.Material.restitution(e))
    sim = mote.Simulation(scene, mote.VelocityVerlet())
    traj = sim.run(t_end, dt)
    vy, y = traj.velocities[:, 0, 1], traj.positions[:, 0, 1]
    after = np.nonzero((vy[:-1] < 0) & (vy[1:] > 0))[0] + 1
    return y[after] + vy[after] ** 2 / (2 * 9.8)


@pytest.mark.parametrize("e", [0.5, 0.8, 1.0])
def test_bounce_apex_heights_match_the_closed_form(e):
    apexes = bounce_apexes(e)
    # Bounces whose flight lasts at least 50 steps: e^k sqrt(2 h / g) * 2 >= 0.05 s.
    count = sum(1 for k in range(1, 20) if 2 * e**k * math.sqrt(2 / 9.8) >= 0.05 and k <= len(apexes))
    exact = np.array([e ** (2 * k) for k in range(1, count + 1)])
    # Time of impact inside the step: O(dt^2) = 1e-6 (a naive clamp is O(dt), ~1e-3).
    np.testing.assert_allclose(apexes[:count], exact, atol=1e-5)


def test_momentum_is_conserved_in_a_free_spring_network(rng):
    n = 12
    scene = mote.Scene()
    scene.add_particles(rng.uniform(-1, 1, (n, 3)), velocities=rng.normal(0, 1, (n, 3)),
                        masses=rng.uniform(0.5, 2.0, n))
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if (i + j) % 3 == 0])
    scene.add_springs(pairs, stiffness=50.0, damping=0.2)
    for integrator in ["symplectic_euler", "velocity_verlet", "rk4", "backward_euler", "implicit_midpoint"]:
        sim = mote.Simulation(scene, integrator)
        p0 = sim.momentum()
        sim.advance(0.01, 200)
        # Third law: round-off only (a few ulps of the momentum scale per step).
        np.testing.assert_allclose(sim.momentum(), p0, atol=1e-11, err_msg=integrator)


def test_projectile_under_velocity_verlet_is_exact():
    scene = mote.Scene(gravity=(0.0, -9.8, 0.0))
    scene.add_particle([0, 0, 0], velocity=[3.0, 4.0, 0.0])
    sim = mote.Simulation(scene, "velocity_verlet")
    sim.advance(0.01, 50)
    t = sim.time
    np.testing.assert_allclose(sim.positions[0], [3 * t, 4 * t - 4.9 * t * t, 0.0], atol=1e-12)


def test_backward_euler_energy_decreases_and_midpoint_conserves_it():
    for integrator, check in [
        (mote.BackwardEuler(), lambda e0, e1: e1 < e0),
        (mote.ImplicitMidpoint(mote.NewtonOptions(position_tolerance=0.0, tolerance=1e-13)), lambda e0, e1: abs(e1 - e0) < 1e-10 * e0),
    ]:
        sim = mote.Simulation(oscillator(), integrator)
        e0 = sim.energy().total()
        sim.advance(0.1, 100)
        assert check(e0, sim.energy().total()), repr(integrator)


def test_the_position_error_a_step_leaves_is_measured_and_within_the_default_bound():
    # cloth-12 on the cloth benchmark's definition: rest lengths 1/11 m at the smallest. The
    # default rule stops once the position error is at most 1e-6 of it, measured.
    smallest_rest_length = 1 / 11
    options = mote.NewtonOptions(estimate_error=True)
    sim = mote.Simulation(mote.problems.cloth(12, 1e7), mote.BackwardEuler(options))
    for _ in range(10):
        stats = sim.step(1 / 60)
        assert stats.converged and stats.error_estimate is not None
        assert 0 <= stats.error_estimate <= 1e-6 * smallest_rest_length
        assert stats.error_estimates >= 1 and stats.as_dict()["error_estimate"] == stats.error_estimate
    # Explicit steps solve nothing, so there is nothing to measure.
    assert mote.Simulation(mote.problems.cloth(4), "symplectic_euler").step(1e-5).error_estimate is None
    with pytest.raises(mote.InputError, match="position_tolerance"):
        mote.NewtonOptions(position_tolerance=-1.0)


def test_a_reused_factor_keeps_every_step_within_the_bound():
    # A jelly block (216 particles) hanging from its top face, released at rest: with
    # reuse_factor backward Euler factorises once (the first step's start) and measures each
    # step's error by conjugate gradients on that factor; without, once per step and once
    # more. Each step's error is within 1e-6 of the smallest rest length, 0.2/5 m, and the two
    # runs end within that bound summed over the steps and both runs.
    n, steps = 6, 30
    bound = 1e-6 * 0.2 / (n - 1)
    ends, factorizations = [], []
    for reuse in (False, True):
        options = mote.NewtonOptions(estimate_error=True, reuse_factor=reuse)
        assert options.reuse_factor == reuse and "reuse_factor=" + str(reuse) in repr(options)
        assert pickle.loads(pickle.dumps(options)) == options
        sim = mote.Simulation(mote.problems.hanging_block(n, 10.0), mote.BackwardEuler(options))
        total = 0
        for _ in range(steps):
            stats = sim.step(1 / 60)
            assert stats.converged and 0 <= stats.error_estimate <= bound
            total += stats.factorizations
        factorizations.append(total)
        ends.append(sim.positions)
    assert factorizations == [steps + 1, 1]
    assert np.abs(ends[0] - ends[1]).max() <= 2 * steps * bound
    assert ends[1][:, 1].min() < 1.0 - 1e-3  # the block sagged by millimetres


def _shuffled_cloth(n, seed=7):
    """cloth-N with its particles numbered at random, springs in the same order."""
    cloth = mote.problems.cloth(n)
    label = np.random.default_rng(seed).permutation(cloth.particle_count)
    x = np.empty_like(cloth.positions)
    x[label] = cloth.positions
    m = np.empty_like(cloth.masses)
    m[label] = cloth.masses
    pinned = np.zeros(len(m), dtype=bool)
    pinned[label[cloth.pinned]] = True
    scene = mote.Scene(gravity=cloth.gravity)
    scene.add_particles(x, masses=m, pinned=pinned)
    s = cloth.springs
    scene.add_springs(label[s["pairs"]], s["stiffness"], s["damping"], s["rest_length"])
    return scene


def test_a_renumbered_scene_is_the_same_scene_along_its_springs():
    scene = _shuffled_cloth(12)
    local, order = scene.renumbered()
    assert sorted(order) == list(range(scene.particle_count))
    np.testing.assert_array_equal(local.positions, scene.positions[order])
    np.testing.assert_array_equal(local.masses, scene.masses[order])
    np.testing.assert_array_equal(local.pinned, scene.pinned[order])
    new = np.empty_like(order)
    new[order] = np.arange(len(order))
    np.testing.assert_array_equal(local.springs["pairs"], new[scene.springs["pairs"]])
    np.testing.assert_array_equal(local.springs["stiffness"], scene.springs["stiffness"])
    span = lambda s: np.abs(np.diff(s.springs["pairs"], axis=1)).max()  # noqa: E731
    # Random numbers join across the whole cloth; breadth-first levels of this grid with
    # bending springs are about 2 rows of 12 wide, and a spring joins nearby levels.
    assert span(scene) > scene.particle_count // 2 and span(local) <= 6 * 12
    # The same motion, to rounding: each particle's forces add up in another order
    # (1e-16 m per step over 200 free-falling steps, far below 1e-12 m).
    a, b = mote.Simulation(scene, "symplectic_euler"), mote.Simulation(local, "symplectic_euler")
    a.advance(1e-4, 200)
    b.advance(1e-4, 200)
    back = np.empty_like(b.positions)
    back[order] = b.positions
    assert np.abs(back - a.positions).max() <= 1e-12
    assert a.positions[:, 1].min() < 1.0 - 1e-4  # it fell


def test_a_scene_with_a_python_force_is_not_renumbered():
    scene = mote.problems.cloth(4)
    scene.add_force(lambda t, x, v, f: None)
    with pytest.raises(mote.SceneError, match="renumber the scene before adding them") as e:
        scene.renumbered()
    assert e.value.forces == 1


def test_a_large_scattered_scene_is_stepped_renumbered_behind_the_api():
    """cloth-100 numbered at random (10,000 particles, springs joining numbers far apart):
    the simulation steps it under its own numbers (those of ``renumbered()``, bit for bit),
    answers in the scene's, and a pickled run resumes bit for bit."""
    import pickle

    scene = _shuffled_cloth(100)
    local, order = scene.renumbered()
    tsit5 = lambda: mote.Tsit5(rtol=1e-4, atol=1e-7)  # noqa: E731
    a, b = mote.Simulation(scene, tsit5()), mote.Simulation(local, tsit5())
    np.testing.assert_array_equal(a.positions, scene.positions)
    a.advance(1e-3, 1)
    b.advance(1e-3, 1)
    np.testing.assert_array_equal(a.positions[order], b.positions)
    np.testing.assert_array_equal(a.velocities[order], b.velocities)
    resumed = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(resumed.positions, a.positions)
    a.advance(1e-3, 1)
    resumed.advance(1e-3, 1)
    np.testing.assert_array_equal(resumed.positions, a.positions)
    np.testing.assert_array_equal(resumed.velocities, a.velocities)
    # A state set in the scene's numbers is read back as set.
    state = a.state()
    a.set_state(state)
    np.testing.assert_array_equal(a.positions, state.positions)

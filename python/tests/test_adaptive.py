"""Adaptive integrators from Python: classes and names, sampled runs by dense output,
pickling mid-run, and their errors."""

import pickle

import numpy as np
import pytest

import mote
import mote.problems as problems
from conftest import oscillator

ADAPTIVE = [mote.Tsit5, mote.Dop853, mote.TrBdf2, mote.KenCarp4]


@pytest.mark.parametrize("name, cls", [("tsit5", mote.Tsit5), ("dop853", mote.Dop853), ("trbdf2", mote.TrBdf2), ("kencarp4", mote.KenCarp4)])
def test_by_class_and_by_name(name, cls):
    by_name = mote.Simulation(oscillator(), name)
    assert isinstance(by_name.integrator, cls) and by_name.integrator.is_adaptive
    stats = by_name.step(5.0)
    assert stats.steps == 1 and stats.accepted_steps > 1 and 0 < stats.local_error <= 1
    method = cls(rtol=1e-8, atol=(1e-10, 1e-9), max_steps=500)
    assert method.rtol == 1e-8 and method.atol == (1e-10, 1e-9) and method.max_steps == 500
    assert pickle.loads(pickle.dumps(method)).atol == (1e-10, 1e-9)
    assert repr(method).startswith(f"mote.{cls.__name__}(rtol=1e-8")


@pytest.mark.parametrize("cls", ADAPTIVE)
def test_t_eval_samples_by_dense_output(cls):
    """201 samples of the oscillator in far fewer steps, each within 100 rtol of x = l +
    0.1 cos t (the tolerance is relative to the position, about 1.1 m; 100 covers the
    second-order TR-BDF2's global error, see tests/adaptive.rs)."""
    rtol = {mote.TrBdf2: 1e-5, mote.KenCarp4: 1e-7}.get(cls, 1e-9)
    sim = mote.Simulation(oscillator(), cls(rtol=rtol, atol=rtol * 1e-3))
    times = np.linspace(0.0, 5.0, 201)
    run = sim.run(5.0, t_eval=times)
    np.testing.assert_array_equal(run.times, times)
    x = run.positions[:, 1, 0]
    np.testing.assert_allclose(x, 1.0 + 0.1 * np.cos(times), rtol=0, atol=100 * rtol * 1.1)
    assert run.stats.accepted_steps < 100 and sim.time == 5.0


def test_fixed_step_samples_must_fall_on_steps():
    sim = mote.Simulation(oscillator(), "rk4")
    with pytest.raises(mote.InputError, match=r"t_eval\[1\]") as e:
        sim.run(1.0, 0.1, t_eval=[0.0, 0.25])
    assert e.value.index == 1 and e.value.dt == 0.1 and sim.step_count == 0
    run = sim.run(1.0, 0.1, t_eval=[0.0, 0.3, 1.0])
    np.testing.assert_allclose(run.times, [0.0, 0.3, 1.0], atol=1e-15)
    with pytest.raises(mote.InputError, match="dt"):
        sim.run(1.0)


@pytest.mark.parametrize("cls", ADAPTIVE)
def test_pickled_mid_run_resumes_bit_for_bit(cls):
    scene = problems.cloth(5, 1e3)
    scene.add_collider(mote.Sphere(0.2), position=(0.5, 0.6, 0.5), material=mote.Material.restitution(0.5))
    sim = mote.Simulation(scene, cls(rtol=1e-5, atol=1e-8))
    sim.advance(0.02, 5)
    clone = pickle.loads(pickle.dumps(sim))
    sim.advance(0.02, 5)
    clone.advance(0.02, 5)
    np.testing.assert_array_equal(sim.positions, clone.positions)
    np.testing.assert_array_equal(sim.velocities, clone.velocities)


def test_a_stiff_scene_raises_step_size_error():
    scene = problems.chain(10, 1e9, 0.0, 0.01, 0.1)
    sim = mote.Simulation(scene, mote.Tsit5(max_steps=1000))
    before = sim.positions
    with pytest.raises(mote.StepSizeError) as e:
        sim.step(1.0)
    assert e.value.steps == 1000 and e.value.step == 1
    np.testing.assert_array_equal(sim.positions, before)


@pytest.mark.parametrize("kwargs", [dict(rtol=-1.0), dict(rtol=float("nan")), dict(atol=(1e-9,)), dict(atol="x"), dict(rtol=0.0, atol=0.0), dict(max_steps=0)])
def test_bad_tolerances_are_refused(kwargs):
    with pytest.raises(mote.InputError):
        mote.Tsit5(**kwargs)

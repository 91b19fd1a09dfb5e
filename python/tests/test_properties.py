"""Stateful property tests (issue 15): random sequences of calls on a Simulation, with
pickling, set_state and force callbacks that misbehave. After every call the state is finite,
a refused call changed nothing, and a pickled copy resumes bit for bit. ``MOTE_FUZZ_CASES``
sets the number of sequences (30 here; ``make fuzz`` runs more)."""

import os
import pickle

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

import mote
import mote.problems as problems

INTEGRATORS = [name for name, _, _, _ in mote.integrators()]
CASES = int(os.environ.get("MOTE_FUZZ_CASES", "30"))
#: The adaptive methods limited to 2000 internal steps per step: a stiff cloth at a long step
#: would take up to 100,000 before its typed refusal, and the properties hold at any limit.
ADAPTIVE = {"tsit5": mote.Tsit5, "dop853": mote.Dop853, "trbdf2": mote.TrBdf2, "kencarp4": mote.KenCarp4}


def make_integrator(name: str):
    return ADAPTIVE[name](max_steps=2000) if name in ADAPTIVE else name


class Boom(Exception):
    pass


def callback(mode: str):
    """A force callback: harmless, or misbehaving in one of the ways a user's can."""

    def force(x, v, t):
        if mode == "nan":
            return np.full_like(x, np.nan)
        if mode == "raise":
            raise Boom("from the callback")
        if mode == "shape":
            return np.zeros((len(x) + 1, 3))
        return -0.01 * v

    return force


class SimulationMachine(RuleBasedStateMachine):
    @initialize(
        n=st.integers(2, 6),
        k=st.floats(1.0, 1e8),
        integrator=st.sampled_from(INTEGRATORS),
        force=st.sampled_from([None, "ok", "nan", "raise", "shape"]),
        ground=st.booleans(),
    )
    def build(self, n, k, integrator, force, ground):
        scene = problems.cloth(n, k)
        if ground:
            scene.add_collider(mote.HalfSpace((0.0, 1.0, 0.0), 0.5))
        if force is not None:
            scene.add_force(callback(force))
        self.picklable = force is None  # a closure does not pickle
        self.sim = mote.Simulation(scene, make_integrator(integrator), stability="ignore")

    def snapshot(self):
        return self.sim.step_count, self.sim.positions, self.sim.velocities

    def unchanged(self, before):
        count, x, v = before
        assert self.sim.step_count == count
        np.testing.assert_array_equal(self.sim.positions, x)
        np.testing.assert_array_equal(self.sim.velocities, v)

    @rule(dt=st.floats(1e-9, 10.0), steps=st.integers(1, 3))
    def advance(self, dt, steps):
        before = self.snapshot()
        try:
            self.sim.advance(dt, steps)
        except (mote.MoteError, Boom):
            # A failed step leaves the state of the last completed one: at least the start.
            assert self.sim.step_count >= before[0]
            if self.sim.step_count == before[0]:
                self.unchanged(before)

    @rule(dt=st.one_of(st.just(0.0), st.just(-1.0), st.just(float("nan")), st.just(float("inf"))))
    def bad_step(self, dt):
        before = self.snapshot()
        try:
            self.sim.step(dt)
            raise AssertionError(f"dt = {dt} accepted")
        except mote.MoteError:
            self.unchanged(before)

    @rule(which=st.sampled_from(["positions", "velocities", "time"]), value=st.sampled_from([np.nan, np.inf]))
    def bad_state(self, which, value):
        before = self.snapshot()
        state = self.sim.state()
        x, v, t = state.positions, state.velocities, state.time
        if which == "positions":
            x = x.copy()
            x[0, 1] = value
        elif which == "velocities":
            v = v.copy()
            v[-1, 0] = value
        else:
            t = value
        try:
            self.sim.set_state(mote.State(t, x, v))
            raise AssertionError(f"a {which} of {value} accepted")
        except mote.MoteError:
            self.unchanged(before)

    @precondition(lambda self: self.picklable)
    @rule(dt=st.floats(1e-6, 1e-2))
    def pickle_resumes_bit_for_bit(self, dt):
        copy = pickle.loads(pickle.dumps(self.sim))
        np.testing.assert_array_equal(copy.positions, self.sim.positions)
        outcomes = []
        for sim in (self.sim, copy):
            try:
                sim.step(dt)
                outcomes.append(("ok", sim.positions.tobytes(), sim.velocities.tobytes()))
            except mote.MoteError as e:
                outcomes.append((type(e).__name__, str(e)))
        assert outcomes[0] == outcomes[1]

    @invariant()
    def finite(self):
        if hasattr(self, "sim"):
            assert np.all(np.isfinite(self.sim.positions)) and np.all(np.isfinite(self.sim.velocities))


SimulationMachine.TestCase.settings = settings(
    max_examples=CASES,
    stateful_step_count=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
test_simulation_machine = SimulationMachine.TestCase

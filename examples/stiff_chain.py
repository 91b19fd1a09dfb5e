"""A stiff chain (20 particles, k = 1e5 N, m = 0.01 kg) hanging from a pinned anchor: every
integrator at dt = 1/60 s and at 1e-4 s, with what each cost. The explicit ones diverge at the
large step (mote says at which step); the implicit ones stay bounded.

    python examples/stiff_chain.py
"""

import time

import mote
from mote.report import stiff_chain

K = 1e5


def chain() -> mote.Scene:
    # The stability report's stiff chain: 20 particles of 10 g, l = 0.05 m, light damping.
    return stiff_chain(K)


def main() -> None:
    integrators = ["forward_euler", "symplectic_euler", "velocity_verlet", "rk4", "backward_euler", "implicit_midpoint"]
    for dt in (1 / 60, 1e-4):
        print(f"dt = {dt:.3g} s, 1 s simulated:")
        for name in integrators:
            sim = mote.Simulation(chain(), name)
            started = time.perf_counter()
            try:
                stats = sim.advance(dt, round(1.0 / dt))
            except mote.DivergenceError as e:
                print(f"  {name:18s} diverged at step {e.step} ({e.quantity} of particle {e.particle})")
                assert name not in ("backward_euler", "implicit_midpoint")
                continue
            wall = time.perf_counter() - started
            tip = sim.positions[-1, 1]
            print(f"  {name:18s} tip at y = {tip:.6g} m, {stats.force_evaluations} force evaluations, "
                  f"{stats.newton_iterations} Newton iterations, {wall * 1e3:.1f} ms")


if __name__ == "__main__":
    main()

"""Python overhead: one call of one step on a 1-particle scene, and cloth-100 with symplectic
Euler, `advance(dt, 1000)` per step, to compare with the criterion bench
`cloth/explicit/symplectic_euler/100` (same scene, same dt, 200 steps per iteration).

    python benches/python_overhead.py
"""

import math
import time

import mote
from mote.problems import cloth


def best(f, repeats):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        f()
        times.append(time.perf_counter() - started)
    return min(times)


def main() -> None:
    scene = mote.Scene(gravity=(0.0, -9.8, 0.0))
    scene.add_particle([0.0, 0.0, 0.0])
    sim = mote.Simulation(scene, "symplectic_euler")
    calls = 10000
    per_call = best(lambda: [sim.step(1e-3) for _ in range(calls)], 5) / calls
    print(f"one call of one step, 1 particle: {per_call * 1e9:.0f} ns")

    n, k = 100, 1e3
    dt = min(1e-5, 1.0 / math.sqrt(17.7 * k * (n - 1) * n * n))  # as benches/cloth.rs
    big = mote.Simulation(cloth(n, k), "symplectic_euler")
    steps = 1000
    elapsed = best(lambda: big.advance(dt, steps), 3)
    per_particle_step = elapsed / (steps * n * n)
    print(f"cloth-{n}, symplectic Euler, advance(dt, {steps}): {elapsed / steps * 1e3:.3f} ms/step, "
          f"{per_particle_step * 1e9:.1f} ns per particle-step")


if __name__ == "__main__":
    main()

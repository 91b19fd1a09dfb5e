"""A ball dropped from 1 m on the ground (restitution 0.8), sampled at 401 times: Tsit5 at
rtol 1e-10 finds each bounce as an event on its dense output, against velocity Verlet at a
fixed step of 0.1 ms. Both are compared with the closed form: free flight is a parabola, which
both integrate exactly, so every error is the bounces'; the adaptive run takes a handful of
steps (one per flight, cut at each bounce) where the fixed one takes 20,000.

    python examples/adaptive_bounce.py
"""

import time

import numpy as np

import mote

G, H, E, T = 9.8, 1.0, 0.8, 2.0


def exact(t: np.ndarray) -> np.ndarray:
    """Height at times t: free fall to t1 = sqrt(2 H / g), then flights of 2 e^k g t1 / g."""
    t1 = np.sqrt(2 * H / G)
    y = np.empty_like(t)
    for n, s in enumerate(t):
        if s <= t1:
            y[n] = H - 0.5 * G * s * s
            continue
        start, speed = t1, E * G * t1
        while s > start + 2 * speed / G:
            start, speed = start + 2 * speed / G, speed * E
        y[n] = speed * (s - start) - 0.5 * G * (s - start) ** 2
    return y


def run(integrator, **kwargs):
    scene = mote.Scene(gravity=(0.0, -G, 0.0))
    scene.add_particle([0.0, H, 0.0])
    scene.add_collider(mote.HalfSpace(), material=mote.Material.restitution(E))
    started = time.perf_counter()
    traj = mote.Simulation(scene, integrator).run(T, **kwargs)
    return traj, time.perf_counter() - started


def main() -> None:
    times = np.linspace(0.0, T, 401)
    adaptive, wall_a = run(mote.Tsit5(rtol=1e-10, atol=1e-12), t_eval=times)
    fixed, wall_f = run(mote.VelocityVerlet(), dt=1e-4, t_eval=times)
    for name, traj, wall in [("Tsit5, rtol 1e-10", adaptive, wall_a), ("velocity Verlet, dt 0.1 ms", fixed, wall_f)]:
        error = np.abs(traj.positions[:, 0, 1] - exact(times)).max()
        stats = traj.stats
        steps = stats.accepted_steps or stats.steps
        print(f"{name}: largest error {error:.1e} m, {steps} steps ({stats.rejected_steps} rejected), "
              f"{stats.contacts} bounces, {wall * 1e3:.2f} ms")
    error = np.abs(adaptive.positions[:, 0, 1] - exact(times)).max()
    assert error < 1e-8, f"adaptive error {error}"


if __name__ == "__main__":
    main()

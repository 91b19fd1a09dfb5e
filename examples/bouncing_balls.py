"""Balls dropped on the ground with restitution 0.5, 0.8 and 1: the apex heights after each
bounce against the closed form e^(2k) h, with velocity Verlet at dt = 1 ms.

    python examples/bouncing_balls.py
"""

import numpy as np

import mote

G, H, DT = 9.8, 1.0, 1e-3


def apexes(e: float) -> np.ndarray:
    scene = mote.Scene(gravity=(0.0, -G, 0.0))
    scene.add_particle([0.0, H, 0.0])
    scene.add_collider(mote.HalfSpace(), material=mote.Material.restitution(e))
    traj = mote.Simulation(scene, mote.VelocityVerlet()).run(duration=3.0, dt=DT)
    vy, y = traj.velocities[:, 0, 1], traj.positions[:, 0, 1]
    after = np.nonzero((vy[:-1] < 0) & (vy[1:] > 0))[0] + 1
    return y[after] + vy[after] ** 2 / (2 * G)


def main() -> None:
    worst = 0.0
    for e in (0.5, 0.8, 1.0):
        measured = apexes(e)[:4]
        exact = e ** (2 * np.arange(1, len(measured) + 1)) * H
        error = np.abs(measured - exact).max()
        worst = max(worst, error)
        print(f"e = {e}: apexes {np.round(measured, 6)} (closed form {np.round(exact, 6)}), error {error:.1e} m")
    assert worst < 1e-5, f"apex error {worst}"


if __name__ == "__main__":
    main()

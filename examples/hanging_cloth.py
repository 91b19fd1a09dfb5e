"""cloth-N hanging from two corners, backward Euler at 60 Hz, recorded every 10 steps; with
``--plot FILE`` (needs ``pip install .[plot]``) a picture of the final shape.

    python examples/hanging_cloth.py [--n 20] [--seconds 2] [--plot cloth.png]
"""

import argparse

import numpy as np

import mote
from mote.problems import cloth


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    scene = cloth(args.n, 1e3)
    sim = mote.Simulation(scene, mote.BackwardEuler())
    traj = sim.run(duration=args.seconds, dt=1 / 60, record_every=10)
    lowest = traj.positions[:, :, 1].min(axis=1)
    print(f"cloth-{args.n}: {len(traj)} frames; lowest point per frame {np.round(lowest, 3)}")
    print(f"energy {traj.energies[0]:.4f} J -> {traj.energies[-1]:.4f} J; "
          f"{traj.stats.newton_iterations / traj.stats.steps:.2f} Newton iterations/step")
    assert np.all(np.diff(traj.energies) <= 1e-9), "backward Euler gained energy"
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        x = traj.positions[-1]
        ax = plt.figure().add_subplot(projection="3d")
        ax.scatter(x[:, 0], x[:, 2], x[:, 1], s=4)
        ax.set_xlabel("x [m]"), ax.set_ylabel("z [m]"), ax.set_zlabel("y [m]")
        plt.savefig(args.plot, dpi=100)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()

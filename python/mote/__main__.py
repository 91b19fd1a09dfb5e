"""``python -m mote demo``: the demo scene, cloth-20 hanging from two corners, stepped with
backward Euler at 60 Hz for 2 s, with what it cost. ``python -m mote report accuracy`` and
``python -m mote report stability``: the reports (see ``mote.report``)."""

from __future__ import annotations

import argparse
import sys
import time

from . import BackwardEuler, Simulation
from .problems import cloth


def demo(n: int, stiffness: float, seconds: float) -> int:
    scene = cloth(n, stiffness)
    print(f"cloth-{n}: {scene.particle_count} particles, {scene.spring_count} springs, "
          f"k = {stiffness:g} N, backward Euler at dt = 1/60 s")
    sim = Simulation(scene, BackwardEuler())
    steps = round(seconds * 60)
    started = time.perf_counter()
    stats = sim.advance(1 / 60, steps)
    wall = time.perf_counter() - started
    lowest = sim.positions[:, 1].min()
    energy = sim.energy().total()
    print(f"t = {sim.time:.2f} s: lowest point y = {lowest:.4f} m, energy {energy:.5f} J")
    print(f"{stats.newton_iterations / steps:.2f} Newton iterations/step, "
          f"{stats.factorizations} factorisations, {wall * 1e3 / steps:.2f} ms/step")
    return 0


def main(argv: "list[str] | None" = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["report"]:
        from .report import main as report

        return report(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m mote", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("demo", help="run the demo scene (hanging cloth)")
    run.add_argument("--n", type=int, default=20, help="cloth size N (N x N particles)")
    run.add_argument("--stiffness", type=float, default=1e3, help="spring stiffness k [N]")
    run.add_argument("--seconds", type=float, default=2.0, help="simulated time [s]")
    commands.add_parser("report", help="mote report accuracy|stability [--out DIR] [--quick] ...")
    args = parser.parse_args(argv)
    if args.command == "demo":
        if args.n < 2:
            parser.error(f"--n: the cloth needs at least 2 x 2 particles, got {args.n}")
        if not args.seconds > 0:
            parser.error(f"--seconds: must be > 0, got {args.seconds}")
        return demo(args.n, args.stiffness, args.seconds)
    return 2


if __name__ == "__main__":
    sys.exit(main())

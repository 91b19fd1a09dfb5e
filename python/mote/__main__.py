"""The ``mote`` command (also ``python -m mote``).

- ``mote demo``: the demo scene, cloth-20 hanging from two corners, backward Euler at 60 Hz
  for 2 s, run end to end: what it cost, and the paths of the files it wrote (trajectory,
  energies, a picture and an animation).
- ``mote run SCENE.toml [--out DIR] [--integrator NAME] [--dt S] [--duration S] ...``: runs a
  scene file with a progress bar, streaming the trajectory to disk (see ``mote.runs``);
  ``--render``, ``--vtk`` and ``--ply`` also draw and export it. Ctrl-C stops it cleanly
  and keeps what has run.
- ``mote render RUN [--gif] [--mp4] [--html] [--frames 0 10 -1]``: pictures of a run
  (``mote.render``), and an interactive HTML viewer (``mote.viewer``).
- ``mote export RUN --vtk|--ply``: files for ParaView or Blender (``mote.export``).
- ``mote report accuracy|stability``: the reports (``mote.report``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

from . import BackwardEuler, Simulation
from ._errors import MoteError
from .problems import cloth


def _written(files: Dict[str, Path]) -> None:
    for name, path in files.items():
        print(f"  {name:12s} {path}")


def demo(n: int, stiffness: float, seconds: float, out: str, pictures: bool = True) -> int:
    from .render import render
    from .runs import run_simulation, scene_arrays

    scene = cloth(n, stiffness)
    print(f"cloth-{n}: {scene.particle_count} particles, {scene.spring_count} springs, "
          f"k = {stiffness:g} N, backward Euler at dt = 1/60 s")
    sim = Simulation(scene, BackwardEuler())
    started = time.perf_counter()
    result = run_simulation(sim, out, duration=round(seconds * 60) / 60, dt=1 / 60, progress=False,
                            meta={"scene": f"mote.problems.cloth({n}, {stiffness:g})", "integrator": repr(sim.integrator)},
                            **scene_arrays(scene))
    wall = time.perf_counter() - started
    steps = max(result.steps, 1)
    lowest = sim.positions[:, 1].min()
    energy = sim.energy().total()
    print(f"t = {sim.time:.2f} s: lowest point y = {lowest:.4f} m, energy {energy:.5f} J")
    import csv

    with open(result.files["stats"]) as f:
        rows = list(csv.DictReader(f))
    newton = sum(int(r["newton_iterations"]) for r in rows)
    simplified = sum(int(r["simplified_iterations"]) for r in rows)
    factorizations = sum(int(r["factorizations"]) for r in rows)
    print(f"{newton / steps:.2f} Newton iterations/step (and {simplified / steps:.2f} simplified), "
          f"{factorizations} factorisations, "
          f"{wall * 1e3 / steps:.2f} ms/step (with the files)")
    files = dict(result.files)
    if pictures:
        files.update({f"picture ({k})" if k == "png" else f"animation ({k})": v for k, v in render(out, gif=True).items()})
    print(f"wrote {out}/:")
    _written(files)
    return 0 if result.finished else 1


def run(args: argparse.Namespace) -> int:
    from .runs import run_scene

    scene = Path(args.scene)
    out = Path(args.out) if args.out else Path("runs") / scene.stem
    try:
        from ._mote import SceneFile

        file = SceneFile.read(str(scene))
        result = run_scene(file, out, integrator=args.integrator, dt=args.dt, duration=args.duration,
                           record_every=args.record_every, format=args.format, progress=not args.no_progress)
    except (MoteError, OSError) as e:
        # (OSError: an output directory or file that cannot be made or written.)
        print(f"mote run: {e}", file=sys.stderr)
        return 2
    print(f"{result.outcome}: t = {result.time:.6g} s after {result.steps} steps, {result.frames} frames, "
          f"{result.wall:.3g} s" + (f" ({result.message})" if result.message else ""))
    files = dict(result.files)
    output = file.output
    if args.render or output["render"]:
        from .render import render

        files.update({f"picture ({k})" if k == "png" else f"animation ({k})": v
                      for k, v in render(out, gif=not args.mp4, mp4=args.mp4).items()})
    if args.vtk or output["vtk"]:
        from .export import write_vtk

        files["vtk"] = write_vtk(out)
    if args.ply or output["ply"]:
        from .export import write_ply

        files["ply"] = write_ply(out)
    print(f"wrote {out}/:")
    _written(files)
    return {"finished": 0, "interrupted": 130}.get(result.outcome, 1)


def main(argv: "Optional[List[str]]" = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["report"]:
        from .report import main as report

        return report(argv[1:])
    parser = argparse.ArgumentParser(prog="mote", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    d = commands.add_parser("demo", help="run the demo scene (hanging cloth) and draw it")
    d.add_argument("--n", type=int, default=20, help="cloth size N (N x N particles)")
    d.add_argument("--stiffness", type=float, default=1e3, help="spring stiffness k [N]")
    d.add_argument("--seconds", type=float, default=2.0, help="simulated time [s]")
    d.add_argument("--out", default="mote-demo", help="output directory (default: mote-demo)")
    d.add_argument("--no-pictures", action="store_true", help="skip the picture and the animation")
    r = commands.add_parser("run", help="run a scene file (TOML)")
    r.add_argument("scene", help="the scene file (see docs/scenes.md)")
    r.add_argument("--out", help="output directory (default: runs/<scene name>)")
    r.add_argument("--integrator", help="override [integrator]: a name of mote.integrators()")
    r.add_argument("--dt", type=float, help="override [run] dt [s]")
    r.add_argument("--duration", type=float, help="override [run] duration [s]")
    r.add_argument("--record-every", type=int, help="override [run] record_every")
    r.add_argument("--format", choices=["auto", "hdf5", "npz"], help="override [output] format")
    r.add_argument("--render", action="store_true", help="also draw it (PNG and GIF)")
    r.add_argument("--mp4", action="store_true", help="with --render: an MP4 instead of a GIF")
    r.add_argument("--vtk", action="store_true", help="also export a VTK sequence (ParaView)")
    r.add_argument("--ply", action="store_true", help="also export a PLY sequence (Blender)")
    r.add_argument("--no-progress", action="store_true")
    p = commands.add_parser("render", help="draw a run: PNG of frames and an animation")
    p.add_argument("run", help="a run directory (what mote run wrote)")
    p.add_argument("--gif", action="store_true", help="a GIF animation (the default)")
    p.add_argument("--mp4", action="store_true", help="an MP4 animation (imageio-ffmpeg)")
    p.add_argument("--frames", type=int, nargs="+", help="recorded frames of the PNG (default: first, middle, last)")
    p.add_argument("--max-frames", type=int, default=120, help="most frames in the animation")
    p.add_argument("--html", action="store_true", help="also an interactive viewer, viewer.html (plotly)")
    e = commands.add_parser("export", help="export a run for ParaView (VTK) or Blender (PLY)")
    e.add_argument("run", help="a run directory")
    e.add_argument("--vtk", action="store_true")
    e.add_argument("--ply", action="store_true")
    e.add_argument("--every", type=int, default=1, help="every n-th recorded frame")
    commands.add_parser("report", help="mote report accuracy|stability [--out DIR] [--quick] [--dask ADDRESS] ...")
    args = parser.parse_args(argv)
    try:
        if args.command == "demo":
            if args.n < 2:
                parser.error(f"--n: the cloth needs at least 2 x 2 particles, got {args.n}")
            if not args.seconds > 0:
                parser.error(f"--seconds: must be > 0, got {args.seconds}")
            return demo(args.n, args.stiffness, args.seconds, args.out, not args.no_pictures)
        if args.command == "run":
            return run(args)
        if args.command == "render":
            from .render import render

            files = render(args.run, frames=args.frames, gif=args.gif or not args.mp4, mp4=args.mp4, max_frames=args.max_frames)
            if args.html:
                from .viewer import write_html

                files["html"] = write_html(args.run)
            _written(files)
            return 0
        if args.command == "export":
            if not (args.vtk or args.ply):
                parser.error("export: give --vtk, --ply or both")
            from .export import write_ply, write_vtk

            if args.vtk:
                print(f"  vtk          {write_vtk(args.run, args.every)}")
            if args.ply:
                print(f"  ply          {write_ply(args.run, args.every)}")
            return 0
    except (MoteError, OSError) as err:
        print(f"mote {args.command}: {err}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())

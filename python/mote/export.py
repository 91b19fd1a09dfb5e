"""Exports of a run for other tools (``mote export RUN --vtk|--ply``).

- **VTK** for ParaView: ``vtk/frame_00000.vtu``, … (through meshio) and ``vtk/run.pvd``, the
  collection that gives each file its time. The particles are the points, the springs are
  ``line`` cells (and every particle a ``vertex`` cell), with the point data ``velocity``
  [m/s], ``speed``, ``mass`` [kg] and ``pinned``.
- **PLY** for Blender: ``ply/frame_00000.ply``, …, binary little-endian, each with its
  ``vertex`` elements (x, y, z, vx, vy, vz) and ``edge`` elements (the springs). Blender's
  importer reads the vertices and edges; the frame's time is in its header comment.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import List, Union
from xml.sax.saxutils import quoteattr

import numpy as np

from .runs import frames, load_run

__all__ = ["write_vtk", "write_ply"]


def write_vtk(run: Union[str, os.PathLike], every: int = 1) -> Path:
    """Writes the run's frames (every ``every``-th) as a ``.vtu`` sequence with a ``.pvd``;
    returns the ``.pvd``'s path."""
    import meshio

    out = Path(run)
    static = load_run(out, names=("springs", "masses", "pinned"))
    springs = np.asarray(static["springs"], dtype=np.int64).reshape(-1, 2)
    masses, pinned = static["masses"], static["pinned"].astype(np.int8)
    folder = out / "vtk"
    folder.mkdir(exist_ok=True)
    entries: List[str] = []
    for f in frames(out, every):
        x, v = f["positions"], f["velocities"]
        n = len(x)
        cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
        if len(springs):
            cells.append(("line", springs))
        mesh = meshio.Mesh(
            points=x,
            cells=cells,
            point_data={"velocity": v, "speed": np.linalg.norm(v, axis=1), "mass": masses, "pinned": pinned},
        )
        name = f"frame_{f['index']:05d}.vtu"
        meshio.write(folder / name, mesh, file_format="vtu")
        entries.append(f'    <DataSet timestep="{f["time"]!r}" part="0" file={quoteattr(name)}/>')
    pvd = folder / "run.pvd"
    pvd.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
        "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n"
    )
    return pvd


def write_ply(run: Union[str, os.PathLike], every: int = 1) -> Path:
    """Writes the run's frames (every ``every``-th) as binary PLY files; returns the folder."""
    out = Path(run)
    springs = np.asarray(load_run(out, names=("springs",))["springs"], dtype="<i4").reshape(-1, 2)
    folder = out / "ply"
    folder.mkdir(exist_ok=True)
    vertex = np.dtype([(c, "<f8") for c in ("x", "y", "z", "vx", "vy", "vz")])
    for f in frames(out, every):
        x, v = f["positions"], f["velocities"]
        data = np.empty(len(x), dtype=vertex)
        for k, c in enumerate("xyz"):
            data[c] = x[:, k]
            data["v" + c] = v[:, k]
        header = (
            "ply\nformat binary_little_endian 1.0\n"
            f"comment mote frame {f['index']} at t = {f['time']!r} s\n"
            f"element vertex {len(x)}\n"
            + "".join(f"property double {c}\n" for c in ("x", "y", "z", "vx", "vy", "vz"))
            + f"element edge {len(springs)}\nproperty int vertex1\nproperty int vertex2\nend_header\n"
        )
        with open(folder / f"frame_{f['index']:05d}.ply", "wb") as file:
            file.write(header.encode("ascii"))
            file.write(data.tobytes())
            file.write(springs.tobytes())
    return folder

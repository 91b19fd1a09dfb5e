"""An interactive viewer of a run (``mote render RUN --html``): one self-contained HTML file
(plotly, its JavaScript inlined, no server or network needed) with the particles, the
springs and the colliders in 3D, a play button and a slider over the frames. It opens in
any browser; drag to turn it, scroll to zoom.

The file holds every frame it shows, so it is thinned for size: at most ``max_frames`` frames
(every k-th recorded one), ``MAX_POINTS`` particles and ``MAX_SEGMENTS`` springs.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Union

import numpy as np

from . import _errors
from .render import _extent, _pose_at, _rotation  # noqa: F401  (shared pose helpers)
from .runs import frames as run_frames
from .runs import _check_count, load_run

__all__ = ["write_html", "PARTICLE_COLOR"]

MAX_POINTS = 20_000
MAX_SEGMENTS = 5_000
#: The particles' colour (a test looks for it in a screenshot).
PARTICLE_COLOR = "#ff7f0e"


def _segments(x: np.ndarray, springs: np.ndarray) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
    """The springs as one polyline with gaps (NaN between segments), in plot axes (x, z, y)."""
    if len(springs) == 0:
        return np.array([]), np.array([]), np.array([])
    stride = max(1, len(springs) // MAX_SEGMENTS)
    ends = x[springs[::stride]]  # (S, 2, 3)
    gap = np.full((len(ends), 1, 3), np.nan)
    line = np.concatenate([ends, gap], axis=1).reshape(-1, 3)
    return line[:, 0], line[:, 2], line[:, 1]


def _collider_meshes(colliders: List[Dict[str, Any]], lo: np.ndarray, hi: np.ndarray) -> List[Any]:
    """Static pictures of the colliders at t = 0: surfaces as translucent meshes (a
    half-space as its plane across the shown box)."""
    import plotly.graph_objects as go

    traces = []
    for c in colliders:
        R, p = _pose_at(c, 0.0)
        kind = c["shape"]
        if kind == "half_space":
            n = np.asarray(c["normal"], float)
            n = n / np.linalg.norm(n)
            origin = (n * c.get("offset", 0.0)) @ R.T + p
            n = R @ n
            a = np.cross(n, [1, 0, 0] if abs(n[0]) < 0.9 else [0, 1, 0])
            a /= np.linalg.norm(a)
            b = np.cross(n, a)
            centre = (lo + hi) / 2
            centre = centre - np.dot(centre - origin, n) * n
            size = 0.75 * float(np.max(hi - lo))
            quad = np.array([centre + size * (i * a + j * b) for i, j in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            traces.append(go.Mesh3d(x=quad[:, 0], y=quad[:, 2], z=quad[:, 1], i=[0, 0], j=[1, 2], k=[2, 3],
                                    color="gray", opacity=0.3, hoverinfo="skip"))
        elif kind == "sphere":
            u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
            r = c["radius"]
            pts = np.stack([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)], -1) @ R.T + p
            traces.append(go.Surface(x=pts[..., 0], y=pts[..., 2], z=pts[..., 1], opacity=0.35, showscale=False,
                                     colorscale=[[0, "gray"], [1, "gray"]], hoverinfo="skip"))
        elif kind in ("trimesh", "height_field", "cuboid"):
            if kind == "trimesh":
                pts = np.asarray(c["vertices"], float) @ R.T + p
                tri = np.asarray(c["triangles"], int)
            elif kind == "cuboid":
                h = np.asarray(c["half_extents"], float)
                pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h @ R.T + p
                tri = np.array([[0, 1, 3], [0, 3, 2], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                                [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 3, 7], [1, 7, 5]])
            else:
                heights = np.asarray(c["heights"], float)
                sx, sy, sz = c["scale"]
                rows, cols = heights.shape
                X, Z = np.meshgrid(np.linspace(-sx / 2, sx / 2, cols), np.linspace(-sz / 2, sz / 2, rows))
                pts = np.stack([X, heights * sy, Z], -1).reshape(-1, 3) @ R.T + p
                idx = np.arange(rows * cols).reshape(rows, cols)
                a, b, cc, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
                tri = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, cc], 1)])
            traces.append(go.Mesh3d(x=pts[:, 0], y=pts[:, 2], z=pts[:, 1], i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                    color="gray", opacity=0.35, hoverinfo="skip"))
    return traces


def write_html(run: Union[str, os.PathLike], max_frames: int = 100) -> Path:
    """Writes ``viewer.html`` into the run directory ``run`` and returns its path."""
    _check_count("max_frames", max_frames)
    import plotly.graph_objects as go

    out = Path(run)
    data = load_run(out, names=("times", "springs", "pinned"))
    count = len(data["times"])
    if count == 0:
        raise _errors.InputError(f"{out}: the run has no frames")
    springs = np.asarray(data["springs"], dtype=np.int64).reshape(-1, 2)
    colliders = data["attrs"].get("colliders", [])
    every = max(1, -(-count // max_frames))
    shown = list(run_frames(out, every))
    stride = max(1, len(shown[0]["positions"]) // MAX_POINTS)

    def traces(f: Dict[str, Any]) -> List[Any]:
        x = f["positions"]
        lx, ly, lz = _segments(x, springs)
        q = x[::stride]
        return [
            go.Scatter3d(x=lx, y=ly, z=lz, mode="lines", line=dict(color="#1f77b4", width=2), hoverinfo="skip", name="springs"),
            go.Scatter3d(x=q[:, 0], y=q[:, 2], z=q[:, 1], mode="markers", marker=dict(size=3, color=PARTICLE_COLOR), name="particles"),
        ]

    everything = np.concatenate([f["positions"] for f in shown] + [_extent(c, *_pose_at(c, 0.0)) for c in colliders if len(_extent(c, *_pose_at(c, 0.0)))])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo) + 1e-9)
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    static = _collider_meshes(colliders, lo, hi)
    figure = go.Figure(
        data=traces(shown[0]) + static,
        frames=[go.Frame(data=traces(f), traces=[0, 1], name=str(f["index"])) for f in shown],
    )
    figure.update_layout(
        title=f"{out.name}: {count} frames, t = {float(data['times'][-1]):.4g} s",
        scene=dict(
            xaxis=dict(title="x [m]", range=[lo[0], hi[0]]),
            yaxis=dict(title="z [m]", range=[lo[2], hi[2]]),
            zaxis=dict(title="y [m]", range=[lo[1], hi[1]]),
            aspectmode="manual",
            aspectratio=dict(x=span[0] / span.max(), y=span[2] / span.max(), z=span[1] / span.max()),
        ),
        updatemenus=[dict(type="buttons", showactive=False, buttons=[
            dict(label="play", method="animate", args=[None, dict(frame=dict(duration=50, redraw=True), fromcurrent=True)]),
            dict(label="pause", method="animate", args=[[None], dict(mode="immediate", frame=dict(duration=0, redraw=False))]),
        ])],
        sliders=[dict(steps=[dict(label=f"{f['time']:.3g}", method="animate",
                                  args=[[str(f["index"])], dict(mode="immediate", frame=dict(duration=0, redraw=True))])
                             for f in shown], currentvalue=dict(prefix="t = ", suffix=" s"))],
        showlegend=False,
        margin=dict(l=0, r=0, t=40, b=0),
    )
    path = out / "viewer.html"
    figure.write_html(path, include_plotlyjs=True, full_html=True)
    return path

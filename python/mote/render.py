"""Pictures of a run (``mote render RUN``): a PNG of chosen frames and an animation (GIF
through Pillow, MP4 through imageio-ffmpeg's own ffmpeg) of the particles, the springs and
the colliders, drawn with matplotlib.

Large scenes are thinned for drawing, never for the simulation: at most ``MAX_POINTS``
particles and ``MAX_SPRINGS`` springs are drawn (every k-th), and an animation has at most
``max_frames`` frames (every k-th recorded frame).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _errors
from .runs import frames as run_frames
from .runs import _check_count, load_run

__all__ = ["render", "MAX_POINTS", "MAX_SPRINGS"]

MAX_POINTS = 20_000
MAX_SPRINGS = 20_000


def _rotation(axis_angle: Sequence[float]) -> np.ndarray:
    """Rodrigues' rotation matrix of axis times angle [rad]."""
    w = np.asarray(axis_angle, dtype=float)
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _pose_at(c: Dict[str, Any], t: float) -> "tuple[np.ndarray, np.ndarray]":
    """The collider's rotation and origin at time t (constant linear and angular velocity)."""
    R = _rotation(c.get("rotation", (0, 0, 0)))
    p = np.asarray(c.get("position", (0, 0, 0)), dtype=float)
    if "velocity" in c:
        p = p + np.asarray(c["velocity"]) * t
        R = _rotation(np.asarray(c["angular_velocity"]) * t) @ R
    return R, p


def _draw_shape(ax: Any, c: Dict[str, Any], R: np.ndarray, p: np.ndarray, box: np.ndarray) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    color, alpha = "tab:gray", 0.25
    # Scene coordinates (y up) to the axes' (x, z, y), so that the vertical axis is y.
    swap = lambda q: np.asarray(q)[..., [0, 2, 1]]  # noqa: E731
    place = lambda pts: swap(np.asarray(pts, dtype=float) @ R.T + p)  # noqa: E731
    kind = c["shape"]
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    if kind == "sphere":
        r = c["radius"]
        pts = np.stack([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)], -1)
        q = place(pts.reshape(-1, 3)).reshape(pts.shape)
        ax.plot_wireframe(q[..., 0], q[..., 1], q[..., 2], color=color, lw=0.4, alpha=0.6)
    elif kind == "half_space":
        n = np.asarray(c["normal"], float)
        n = n / np.linalg.norm(n)
        origin = np.asarray(n * c.get("offset", 0.0)) @ R.T + p
        n_world = R @ n
        a = np.cross(n_world, [1, 0, 0] if abs(n_world[0]) < 0.9 else [0, 1, 0])
        a /= np.linalg.norm(a)
        b = np.cross(n_world, a)
        centre = box.mean(axis=0)
        centre = centre - np.dot(centre - origin, n_world) * n_world
        s = 0.75 * float(np.max(box[1] - box[0])) + 1e-3
        quad = swap(np.array([centre + s * (i * a + j * b) for i, j in ((-1, -1), (1, -1), (1, 1), (-1, 1))]))
        ax.add_collection3d(Poly3DCollection([quad], color=color, alpha=alpha))
    elif kind == "cuboid":
        h = np.asarray(c["half_extents"], float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        q = place(corners)
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
        ax.add_collection3d(Poly3DCollection([q[f] for f in faces], color=color, alpha=alpha, edgecolor="k", lw=0.3))
    elif kind in ("capsule", "cylinder"):
        if kind == "capsule":
            a, b, r = np.asarray(c["a"], float), np.asarray(c["b"], float), c["radius"]
        else:
            a, b, r = np.array([0, -c["half_height"], 0]), np.array([0, c["half_height"], 0]), c["radius"]
        axis = b - a
        length = np.linalg.norm(axis)
        e = axis / length if length > 0 else np.array([0, 1, 0])
        f = np.cross(e, [1, 0, 0] if abs(e[0]) < 0.9 else [0, 1, 0])
        f /= np.linalg.norm(f)
        g = np.cross(e, f)
        th = np.linspace(0, 2 * np.pi, 25)
        s = np.linspace(0, 1, 6)
        T, S = np.meshgrid(th, s)
        pts = a + S[..., None] * axis + r * (np.cos(T)[..., None] * f + np.sin(T)[..., None] * g)
        q = place(pts.reshape(-1, 3)).reshape(pts.shape)
        ax.plot_wireframe(q[..., 0], q[..., 1], q[..., 2], color=color, lw=0.4, alpha=0.6)
    elif kind == "convex_hull":
        q = place(c["points"])
        ax.scatter(q[:, 0], q[:, 1], q[:, 2], color=color, s=4)
    elif kind == "trimesh":
        q = place(c["vertices"])
        tris = np.asarray(c["triangles"], dtype=int)
        ax.add_collection3d(Poly3DCollection(q[tris], color=color, alpha=alpha, edgecolor="k", lw=0.1))
    elif kind == "height_field":
        h = np.asarray(c["heights"], float)
        sx, sy, sz = c["scale"]
        rows, cols = h.shape
        X, Z = np.meshgrid(np.linspace(-sx / 2, sx / 2, cols), np.linspace(-sz / 2, sz / 2, rows))
        pts = np.stack([X, h * sy, Z], -1)
        q = place(pts.reshape(-1, 3)).reshape(pts.shape)
        ax.plot_surface(q[..., 0], q[..., 1], q[..., 2], color=color, alpha=0.5, lw=0)
    elif kind == "compound":
        for part in c["parts"]:
            Rp = R @ _rotation(part.get("rotation", (0, 0, 0)))
            pp = p + R @ np.asarray(part.get("position", (0, 0, 0)), float)
            _draw_shape(ax, part, Rp, pp, box)


def _extent(c: Dict[str, Any], R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points that bound a collider's shape in the scene (none for a half-space)."""
    kind = c["shape"]
    cube = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    if kind == "sphere":
        local = cube * c["radius"]
    elif kind == "cuboid":
        local = cube * np.asarray(c["half_extents"], float)
    elif kind == "capsule":
        r = c["radius"]
        local = np.concatenate([np.asarray(c["a"], float) + cube * r, np.asarray(c["b"], float) + cube * r])
    elif kind == "cylinder":
        local = cube * np.array([c["radius"], c["half_height"], c["radius"]])
    elif kind in ("convex_hull", "trimesh"):
        local = np.asarray(c["points" if kind == "convex_hull" else "vertices"], float)
    elif kind == "height_field":
        h = np.asarray(c["heights"], float)
        sx, sy, sz = c["scale"]
        local = np.array([[x, y, z] for x in (-sx / 2, sx / 2) for y in (h.min() * sy, h.max() * sy) for z in (-sz / 2, sz / 2)])
    elif kind == "compound":
        parts = [_extent(part, R @ _rotation(part.get("rotation", (0, 0, 0))), p + R @ np.asarray(part.get("position", (0, 0, 0)), float)) for part in c["parts"]]
        return np.concatenate(parts) if parts else np.zeros((0, 3))
    else:
        return np.zeros((0, 3))
    return local @ R.T + p


def _bounds(run_positions: List[np.ndarray], colliders: Sequence[Dict[str, Any]] = ()) -> np.ndarray:
    points = [x for x in run_positions] + [_extent(c, *_pose_at(c, 0.0)) for c in colliders]
    points = [q for q in points if len(q)]
    lo = np.min([x.min(axis=0) for x in points], axis=0)
    hi = np.max([x.max(axis=0) for x in points], axis=0)
    pad = 0.05 * float(np.max(hi - lo) + 1e-9)
    return np.array([lo - pad, hi + pad])


def _draw_frame(ax: Any, x: np.ndarray, t: float, springs: np.ndarray, pinned: np.ndarray, colliders: List[Dict[str, Any]], box: np.ndarray) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ax.cla()
    # The scene's y is up: draw (x, z, y) so that matplotlib's vertical axis is y.
    swap = lambda a: a[..., [0, 2, 1]]  # noqa: E731
    for c in colliders:
        R, p = _pose_at(c, t)
        _draw_shape(ax, c, R, p, box)
    if len(springs):
        stride = max(1, len(springs) // MAX_SPRINGS)
        segments = swap(x[springs[::stride]])
        ax.add_collection3d(Line3DCollection(segments, colors="tab:blue", linewidths=0.4, alpha=0.6))
    stride = max(1, len(x) // MAX_POINTS)
    free = ~pinned
    q = swap(x)
    size = 6 if len(x) < 2000 else 1
    ax.scatter(q[free][::stride, 0], q[free][::stride, 1], q[free][::stride, 2], s=size, color="tab:orange", depthshade=False)
    if pinned.any():
        ax.scatter(q[pinned, 0], q[pinned, 1], q[pinned, 2], s=18, color="k", marker="s", depthshade=False)
    b = swap(box)
    ax.set_xlim(b[0, 0], b[1, 0])
    ax.set_ylim(b[0, 1], b[1, 1])
    ax.set_zlim(b[0, 2], b[1, 2])
    ax.set_box_aspect(np.maximum(b[1] - b[0], 1e-3 * float(np.max(b[1] - b[0]))))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_zlabel("y [m]")
    ax.set_title(f"t = {t:.3f} s")


def render(
    run: Union[str, os.PathLike],
    *,
    frames: Optional[Sequence[int]] = None,
    gif: bool = True,
    mp4: bool = False,
    max_frames: int = 120,
    fps: int = 20,
) -> Dict[str, Path]:
    """Draws the run directory ``run``: ``frames.png`` (the recorded frames ``frames``, by
    default the first, middle and last) and ``animation.gif`` and/or ``animation.mp4``.
    Returns the paths written."""
    _check_count("max_frames", max_frames)
    _check_count("fps", fps)
    if frames is not None and len(frames) == 0:
        raise _errors.InputError("frames: no frame to draw (give None for the first, middle and last)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    out = Path(run)
    data = load_run(out, names=("times", "springs", "pinned"))
    times, springs, pinned = data["times"], data["springs"], data["pinned"].astype(bool)
    colliders = data["attrs"].get("colliders", [])
    count = len(times)
    if count == 0:
        raise _errors.InputError(f"{out}: the run has no frames")
    chosen = list(frames) if frames is not None else sorted({0, count // 2, count - 1})
    for k in chosen:
        if not -count <= k < count:
            raise _errors.InputError(f"frames: {k} is out of range: the run has {count} frames")
    chosen = [k % count for k in chosen]
    every = max(1, -(-count // max_frames))
    wanted = set(chosen) | set(range(0, count, every))
    stored = {f["index"]: (f["time"], f["positions"]) for f in run_frames(out) if f["index"] in wanted}
    box = _bounds([x for _, x in stored.values()], colliders)
    written: Dict[str, Path] = {}

    fig = plt.figure(figsize=(4.2 * len(chosen), 4.2), dpi=100)
    for i, k in enumerate(chosen):
        ax = fig.add_subplot(1, len(chosen), i + 1, projection="3d")
        t, x = stored[k]
        _draw_frame(ax, x, t, springs, pinned, colliders, box)
    fig.tight_layout()
    png = out / "frames.png"
    fig.savefig(png)
    plt.close(fig)
    written["png"] = png

    if gif or mp4:
        sequence = sorted(k for k in stored if k % every == 0)
        fig = plt.figure(figsize=(5, 5), dpi=80)
        ax = fig.add_subplot(projection="3d")

        def draw(k: int) -> Any:
            t, x = stored[k]
            _draw_frame(ax, x, t, springs, pinned, colliders, box)
            return ()

        anim = animation.FuncAnimation(fig, draw, frames=sequence, blit=False)
        if gif:
            path = out / "animation.gif"
            anim.save(path, writer=animation.PillowWriter(fps=fps))
            written["gif"] = path
        if mp4:
            import imageio_ffmpeg

            matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
            path = out / "animation.mp4"
            anim.save(path, writer=animation.FFMpegWriter(fps=fps))
            written["mp4"] = path
        plt.close(fig)
    return written

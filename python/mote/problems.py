"""Ready-made scenes, the same as ``mote::problems`` in Rust (``shared/scenes/cloth.md``)."""

from __future__ import annotations

import numpy as np

from ._mote import Scene

GRAVITY = (0.0, -9.8, 0.0)

__all__ = ["GRAVITY", "cloth", "cloth_springs"]


def cloth_springs(n: int) -> np.ndarray:
    """The spring pairs of cloth-N, (about 6 n^2, 2) int64, in the order Rust builds them:
    per particle (i, j), structural (i+1, j), (i, j+1), shear, then bend."""
    pairs = []
    for i in range(n):
        for j in range(n):
            p = i * n + j
            if i + 1 < n:
                pairs.append((p, p + n))
            if j + 1 < n:
                pairs.append((p, p + 1))
            if i + 1 < n and j + 1 < n:
                pairs.append((p, p + n + 1))
                pairs.append((p + n, p + 1))
            if i + 2 < n:
                pairs.append((p, p + 2 * n))
            if j + 2 < n:
                pairs.append((p, p + 2))
    return np.asarray(pairs, dtype=np.int64)


def cloth(n: int, stiffness: float = 1e3, pinned: bool = True) -> Scene:
    """cloth-N: n x n particles on the x-z plane at y = 1, spacing 1/(n-1), mass 1/n^2 each,
    pinned at (0, 0) and (n-1, 0) unless ``pinned`` is False; structural, shear and bend
    springs of ``stiffness`` [N per unit strain] and damping 0.01 N s/m; gravity -9.8 m/s^2."""
    if n < 2:
        raise ValueError(f"n: cloth needs n >= 2, got {n}")
    h = 1.0 / (n - 1)
    i, j = np.divmod(np.arange(n * n), n)
    positions = np.stack([i * h, np.ones(n * n), j * h], axis=1)
    scene = Scene(gravity=GRAVITY)
    scene.add_particles(positions, masses=1.0 / (n * n))
    if pinned:
        scene.pin([0, (n - 1) * n])
    scene.add_springs(cloth_springs(n), stiffness=stiffness, damping=0.01)
    return scene

"""Ready-made scenes: Rust's ``mote::problems``, built by the engine (``shared/scenes/cloth.md``)."""

from __future__ import annotations

from ._mote import Scene

GRAVITY = (0.0, -9.8, 0.0)

__all__ = ["GRAVITY", "cloth", "damped_cloth", "cloth_on_sphere", "chain", "hanging_block"]


def _problem(name: str, *args: float) -> Scene:
    scene = Scene()
    scene._problem(name, [float(a) for a in args])
    return scene


def cloth(n: int, stiffness: float = 1e3) -> Scene:
    """cloth-N: n x n particles on the x-z plane at y = 1, spacing 1/(n-1), mass 1/n^2 kg
    each, pinned at particles (0, 0) and (n-1, 0); structural, shear and bend springs of
    ``stiffness`` [N per unit strain] and damping 0.01 N s/m; gravity -9.8 m/s^2. Particle
    (i, j) has index i n + j."""
    return _problem("cloth", n, stiffness)


def damped_cloth(n: int, stiffness: float, damping: float) -> Scene:
    """cloth-N with spring damping ``damping`` [N s/m]."""
    return _problem("damped_cloth", n, stiffness, damping)


def cloth_on_sphere(n: int, stiffness: float = 1e3) -> Scene:
    """cloth-N without its pins above a sphere (radius 0.2 m at (0.5, 0.2, 0.5)) standing on
    the ground y = 0; both inelastic with friction 0.5."""
    return _problem("cloth_on_sphere", n, stiffness)


def chain(n: int, stiffness: float, damping: float, mass: float, spacing: float) -> Scene:
    """n particles of ``mass`` [kg] hanging in -y from a pinned anchor at the origin, joined
    by springs of ``stiffness`` [N per unit strain], ``damping`` [N s/m] and rest length
    ``spacing`` [m], initially at rest length."""
    return _problem("chain", n, stiffness, damping, mass, spacing)


def hanging_block(n: int, stiffness: float = 10.0) -> Scene:
    """A soft block hanging from its top face: n x n x n particles on a cubic lattice of side
    0.2 m from (0, 1, 0), 8 kg in all, its top face (y = 1.2) pinned; springs along the
    lattice's edges and the diagonals of every face, of ``stiffness`` [N per unit strain] and
    damping 0.01 N s/m, at rest length; gravity -9.8 m/s^2. Particle (i, j, l) has index
    (i n + j) n + l. Released at rest, it stretches, wobbles and settles: a scene whose Newton
    matrix changes slowly, for ``NewtonOptions(reuse_factor=True)``."""
    return _problem("hanging_block", n, stiffness)

"""Collider shapes. Each is checked when it is made (a bad one raises ``mote.ShapeError``),
pickles by its constructor arguments, and is placed in a scene by ``Scene.add_collider``
(position, rotation, velocity, material)."""

from __future__ import annotations

import os
from typing import Any, Sequence, Tuple

import numpy as np

from . import _mote

__all__ = [
    "Shape",
    "HalfSpace",
    "Sphere",
    "Cuboid",
    "Capsule",
    "Cylinder",
    "ConvexHull",
    "TriMesh",
    "HeightField",
    "Compound",
]


def _rebuild(cls: type, kind: str, params: dict) -> "Shape":
    shape = cls.__new__(cls)
    shape._init(kind, params)
    return shape


class Shape:
    """Base class of the collider shapes."""

    _kind: str = ""

    def _init(self, kind: str, params: dict) -> None:
        # Copies, read-only: changing the caller's arrays later changes neither this shape
        # nor what it pickles as.
        self._params = {name: _frozen(value) for name, value in params.items()}
        self._handle = _mote._make_shape(kind, self._params)
        self._built_as = kind

    @property
    def kind(self) -> str:
        """The kind of shape (``"sphere"``, ``"triangle mesh"``, ...)."""
        return self._handle.kind

    @property
    def has_interior(self) -> bool:
        """Whether the shape has an inside (an open mesh has not)."""
        return self._handle.has_interior

    def __reduce__(self) -> Tuple[Any, ...]:
        return (_rebuild, (type(self), self._built_as, self._params))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={_short(v)}" for k, v in self._params.items())
        return f"mote.{type(self).__name__}({args})"


def _frozen(value: Any) -> Any:
    """A read-only copy of an argument: numbers and shapes as they are, sequences of numbers
    as numpy arrays, the parts of a compound as tuples of those."""
    if isinstance(value, (Shape, str, int, float, bool)) or value is None:
        return value
    if isinstance(value, list) and value and isinstance(value[0], (tuple, list)) and any(isinstance(p, Shape) for p in value[0]):
        return [tuple(_frozen(v) for v in part) for part in value]
    try:
        array = np.array(value, copy=True)
    except (TypeError, ValueError):
        return value  # not array-like: the constructor will say what is wrong
    if array.dtype == object:
        return value
    array.setflags(write=False)
    return array


def _short(value: Any) -> str:
    shape = getattr(value, "shape", None)
    if shape is not None and len(shape) > 1:
        return f"<array {tuple(shape)}>"
    if isinstance(value, (list, tuple)) and len(value) > 4:
        return f"<{len(value)} items>"
    return repr(value)


class HalfSpace(Shape):
    """The half-space ``normal . x <= offset`` (outward ``normal``): the ground is
    ``Plane((0, 1, 0), 0.0)``."""

    def __init__(self, normal: Sequence[float] = (0.0, 1.0, 0.0), offset: float = 0.0) -> None:
        self._init("half_space", {"normal": normal, "offset": offset})


class Sphere(Shape):
    """A sphere of ``radius`` [m] about the collider's origin."""

    def __init__(self, radius: float) -> None:
        self._init("sphere", {"radius": radius})


class Cuboid(Shape):
    """A box with ``half_extents`` [m] along the collider's axes."""

    def __init__(self, half_extents: Sequence[float]) -> None:
        self._init("cuboid", {"half_extents": half_extents})


class Capsule(Shape):
    """The points within ``radius`` of the segment from ``a`` to ``b`` [m]."""

    def __init__(self, a: Sequence[float], b: Sequence[float], radius: float) -> None:
        self._init("capsule", {"a": a, "b": b, "radius": radius})


class Cylinder(Shape):
    """A cylinder along the collider's y axis."""

    def __init__(self, half_height: float, radius: float) -> None:
        self._init("cylinder", {"half_height": half_height, "radius": radius})


class ConvexHull(Shape):
    """The convex hull of ``points`` (N, 3), at least four not all in one plane."""

    def __init__(self, points: Any) -> None:
        self._init("convex_hull", {"points": points})


class TriMesh(Shape):
    """A triangle mesh: ``vertices`` (N, 3) and ``triangles`` (M, 3) vertex indices.

    A closed mesh is a solid (oriented outwards here); an open one is a two-sided surface."""

    def __init__(self, vertices: Any, triangles: Any) -> None:
        self._init("trimesh", {"vertices": vertices, "triangles": triangles})

    @classmethod
    def from_obj(cls, path: "str | os.PathLike[str]") -> "TriMesh":
        """A mesh read from a Wavefront OBJ file (``v`` and ``f`` lines)."""
        vertices, triangles = _mote._read_obj(os.fspath(path))
        # Pickles as its geometry, not its path: a resumed run does not depend on the file.
        return cls(vertices, triangles)


class HeightField(Shape):
    """A height field over the x-z plane: ``heights`` (rows along z, columns along x, at least
    2x2) times ``scale[1]``, spanning ``scale[0]`` by ``scale[2]`` [m] about the origin.
    Below the surface is inside."""

    def __init__(self, heights: Any, scale: Sequence[float] = (1.0, 1.0, 1.0)) -> None:
        self._init("height_field", {"heights": heights, "scale": scale})


class Compound(Shape):
    """Several solid shapes: ``parts`` is a list of ``(shape, position, rotation)``, rotation
    as axis times angle [rad]."""

    def __init__(self, parts: Sequence[Tuple[Shape, Sequence[float], Sequence[float]]]) -> None:
        self._init("compound", {"parts": list(parts)})

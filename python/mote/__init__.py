"""mote: particle-system simulation with a Rust core.

Build a :class:`Scene` (particles, springs, colliders, forces), pick an integrator, and step a
:class:`Simulation`; every step reports the work it did in :class:`StepStats`.

>>> import mote
>>> scene = mote.Scene(gravity=(0.0, -9.8, 0.0))
>>> ids = scene.add_particles([[0.0, 0.0, 0.0], [0.0, -1.0, 0.0]], masses=0.1)
>>> scene.pin(ids[0])
>>> _ = scene.add_springs([[0, 1]], stiffness=1e3, damping=0.1)
>>> sim = mote.Simulation(scene, mote.BackwardEuler())
>>> stats = sim.advance(1 / 60, 60)
>>> round(sim.time, 6)
1.0
"""

from ._errors import (
    ConvergenceError,
    StepSizeError,
    DivergenceError,
    ForceError,
    InputError,
    InternalError,
    MoteError,
    SceneError,
    SceneFileError,
    ShapeError,
    StabilityError,
    StabilityWarning,
    StateError,
    TimeStepError,
)
from ._mote import (
    BackwardEuler,
    Energy,
    ForwardEuler,
    Hessian,
    ImplicitMidpoint,
    LinearSolver,
    Material,
    NewtonOptions,
    Rk4,
    Dop853,
    Tsit5,
    TrBdf2,
    KenCarp4,
    Scene,
    SceneFile,
    Simulation,
    State,
    StepStats,
    SymplecticEuler,
    Trajectory,
    VelocityVerlet,
    __version__,
    integrators,
)
from .sweeps import sweep
from . import problems
from .shapes import Capsule, Compound, ConvexHull, Cuboid, Cylinder, HalfSpace, HeightField, Shape, Sphere, TriMesh

from . import _errors as _errors_module
from . import shapes as _shapes_module

__all__ = [
    "Scene",
    "SceneFile",
    "Simulation",
    "State",
    "StepStats",
    "Trajectory",
    "Energy",
    "Material",
    "NewtonOptions",
    "Hessian",
    "LinearSolver",
    "integrators",
    "ForwardEuler",
    "SymplecticEuler",
    "VelocityVerlet",
    "Rk4",
    "Tsit5",
    "Dop853",
    "BackwardEuler",
    "ImplicitMidpoint",
    "TrBdf2",
    "KenCarp4",
    "sweep",
    "problems",
    "__version__",
    *_shapes_module.__all__,
    *_errors_module.__all__,
]

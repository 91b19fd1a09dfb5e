"""The exception tree of mote: every error the engine reports is a ``MoteError``.

Errors about what the caller passed also derive from ``ValueError``; errors about what
happened during a step derive from ``RuntimeError``. An exception raised by a Python force
callback is propagated unchanged, not wrapped.
"""


class MoteError(Exception):
    """Base class of every mote error. An error that ends ``Simulation.run`` midway (and a
    KeyboardInterrupt that stops it) carries the frames recorded before it in
    ``.trajectory``."""


class InputError(MoteError, ValueError):
    """An argument has the wrong shape or type, or cannot be read as numbers."""


class SceneError(MoteError, ValueError):
    """A scene description was refused (the scene is left unchanged).

    The message names the particle, spring or collider and the value,
    e.g. ``springs[12]: rest length must be finite and > 0, got 0.0``; the attributes are
    the fields of the Rust ``SceneError`` variant (``spring``, ``rest_length``, ...).
    """


class ShapeError(SceneError):
    """A collider shape was refused (non-finite or non-positive size, bad mesh, ...).

    Attributes: the fields of the Rust ``ShapeError`` variant (``shape``, ``parameter``,
    ``value``, ...)."""


class SceneFileError(SceneError):
    """A scene file could not be read, or a scene cannot be written as one.

    The message is ``path:line:column: key: reason``, e.g.
    ``cloth.toml:7:1: cloth[0].stifness: unknown field `stifness`, expected one of ...``.
    Attributes: ``path``, ``line``, ``column``, ``key`` and ``reason`` (a file that cannot
    be opened has only ``path`` and ``reason``; a scene with a Python force cannot be
    written, ``reason`` says so)."""


class StateError(MoteError, ValueError):
    """A state does not fit the simulation. Attributes: ``scene_particles`` and
    ``state_particles`` for a wrong particle count, ``particle`` and ``quantity`` for a
    non-finite position or velocity, ``time`` for a non-finite time."""


class TimeStepError(MoteError, ValueError):
    """The time step is not finite and positive. Attribute: ``dt``."""


class DivergenceError(MoteError, RuntimeError):
    """A step produced a non-finite value, or (with ``energy_guard``) the energy grew by more
    than the guard factor; the state is the one before the step.

    Attributes: ``step``; for a non-finite value ``particle`` and ``quantity``
    (``"position"``, ``"velocity"`` or ``"force"``); for energy growth ``ratio`` and
    ``factor``.
    """


class ConvergenceError(MoteError, RuntimeError):
    """Newton's method did not converge in an implicit step; the state is unchanged.

    Attributes: ``step``, ``iterations``, ``residual`` (m/s); only ``step`` where the
    Newton matrix, positive definite by construction, does not factorise in double precision
    (particles too light against their springs' ``h^2 k / l``: a condition beyond 1e16).
    """


class StepSizeError(MoteError, RuntimeError):
    """An adaptive integrator could not finish a step: its step size fell below what the
    time can resolve (``size``), or it used its ``max_steps`` internal steps (``steps``),
    e.g. an explicit method on a scene too stiff for it. The state is unchanged.
    Attributes: ``step``, ``time``, and ``size`` or ``steps``."""


class StabilityError(MoteError, ValueError):
    """An explicit integrator was given a step above the scene's stable step, and the
    simulation was made with ``stability="refuse"``. Attributes: ``dt``, ``stable_dt``,
    ``integrator``."""


class StabilityWarning(UserWarning):
    """An explicit integrator was given a step above the scene's stable step (the step is
    taken; ``stability="refuse"`` refuses it instead)."""


class InternalError(MoteError, RuntimeError):
    """A bug in mote or a library it calls stopped a call (a Rust panic, caught at the
    boundary): the message names the call, ``call`` too; the state is the one before the
    failing step. Please report it."""


class ForceError(MoteError, RuntimeError):
    """A force defined in Rust failed during a step. Attributes: ``step``, ``force``."""


__all__ = [
    "MoteError",
    "InputError",
    "SceneError",
    "ShapeError",
    "SceneFileError",
    "StateError",
    "TimeStepError",
    "DivergenceError",
    "ConvergenceError",
    "StepSizeError",
    "StabilityError",
    "StabilityWarning",
    "ForceError",
    "InternalError",
]

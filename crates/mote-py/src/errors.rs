//! Rust errors to Python exceptions (`mote._errors`), in one exhaustive match per error type.

use mote_core::{Quantity, SceneError, SceneFileError, ShapeError, StepError};
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError};
use pyo3::prelude::*;

use crate::force::PyCallbackError;

/// An instance of `mote._errors.<class>` with `message` and attributes.
fn raise(py: Python<'_>, class: &str, message: String, attributes: &[(&str, Py<PyAny>)]) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = py.import("mote._errors")?.getattr(class)?;
        let instance = cls.call1((message.clone(),))?;
        for (name, value) in attributes {
            instance.setattr(*name, value)?;
        }
        Ok(PyErr::from_value(instance))
    };
    build().unwrap_or_else(|e| e)
}

/// Runs `f`, catching a panic (a bug in mote or a library it calls) as its message.
pub fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into())
    })
}

/// `InternalError` for a panic caught in the call `call`: it never leaves mote as pyo3's
/// `PanicException` (a `BaseException` that `except MoteError` misses).
pub fn internal(py: Python<'_>, call: &'static str, panic: String) -> PyErr {
    let message = format!("{call}: internal error in mote (please report it): {panic}");
    raise(py, "InternalError", message, &[("call", call.to_value(py))])
}

/// Runs the body `f` of the Python entry point `call`, turning a panic into [`internal`].
pub fn guard<T>(
    py: Python<'_>,
    call: &'static str,
    f: impl FnOnce() -> PyResult<T>,
) -> PyResult<T> {
    catch_panic(f).unwrap_or_else(|panic| Err(internal(py, call, panic)))
}

/// Panics inside [`guard`], as a bug in mote would: the tests check that it reaches Python
/// as `InternalError` naming `call`, not as pyo3's `PanicException`.
#[pyfunction]
pub fn _panic_in(py: Python<'_>, call: String) -> PyResult<()> {
    guard(py, "_panic_in", || {
        panic!("a panic raised on purpose in {call}")
    })
}

/// `InputError` (a bad argument shape, dtype or value before it reaches the engine).
pub fn input(py: Python<'_>, message: String) -> PyErr {
    raise(py, "InputError", message, &[])
}

/// A Rust error field as a Python value.
trait ToValue {
    fn to_value(&self, py: Python<'_>) -> Py<PyAny>;
}

macro_rules! to_value {
    ($($t:ty),*) => {$(
        impl ToValue for $t {
            fn to_value(&self, py: Python<'_>) -> Py<PyAny> {
                self.clone()
                    .into_pyobject(py)
                    .map(|o| o.into_any().unbind())
                    .unwrap_or_else(|_| py.None())
            }
        }
    )*};
}

to_value!(usize, u64, f64, &'static str, String, Option<f64>);

impl ToValue for Quantity {
    /// `"position"`, `"velocity"` or `"force"`.
    fn to_value(&self, py: Python<'_>) -> Py<PyAny> {
        self.to_string().to_value(py)
    }
}

/// `SceneError`, with the fields of its Rust variant as attributes.
pub fn scene(py: Python<'_>, e: SceneError) -> PyErr {
    let message = e.to_string();
    let v = |x: &dyn ToValue| x.to_value(py);
    let fields: Vec<(&str, Py<PyAny>)> = match &e {
        SceneError::InvalidMass { particle, mass } => {
            vec![("particle", v(particle)), ("mass", v(mass))]
        }
        SceneError::NonFiniteParticle { particle, quantity } => {
            vec![("particle", v(particle)), ("quantity", v(quantity))]
        }
        SceneError::ParticleOutOfRange {
            particle,
            particle_count,
        } => vec![
            ("particle", v(particle)),
            ("particle_count", v(particle_count)),
        ],
        SceneError::SpringEndpointOutOfRange {
            spring,
            particle,
            particle_count,
        } => vec![
            ("spring", v(spring)),
            ("particle", v(particle)),
            ("particle_count", v(particle_count)),
        ],
        SceneError::TooManyParticles { count, max } => {
            vec![("count", v(count)), ("max", v(max))]
        }
        SceneError::OutOfMemory { what, count } => {
            let error = PyMemoryError::new_err(message);
            let _ = error.value(py).setattr("what", *what);
            let _ = error.value(py).setattr("count", *count);
            return error;
        }
        SceneError::SpringToItself { spring, particle } => {
            vec![("spring", v(spring)), ("particle", v(particle))]
        }
        SceneError::InvalidRestLength {
            spring,
            rest_length,
        } => vec![("spring", v(spring)), ("rest_length", v(rest_length))],
        SceneError::InvalidStiffness { spring, stiffness } => {
            vec![("spring", v(spring)), ("stiffness", v(stiffness))]
        }
        SceneError::InvalidDamping { spring, damping } => {
            vec![("spring", v(spring)), ("damping", v(damping))]
        }
        SceneError::InvalidParameter { name, value } => {
            vec![("name", v(name)), ("value", v(value))]
        }
        SceneError::InvalidRadius { particle, radius } => {
            vec![("particle", v(particle)), ("radius", v(radius))]
        }
        SceneError::InvalidCollider {
            collider,
            parameter,
            value,
        } => vec![
            ("collider", v(collider)),
            ("parameter", v(parameter)),
            ("value", v(value)),
        ],
        SceneError::ForceParticleOutOfRange {
            force,
            particle,
            particle_count,
        } => vec![
            ("force", v(force)),
            ("particle", v(particle)),
            ("particle_count", v(particle_count)),
        ],
        SceneError::RenumberedWithForces { forces } => vec![("forces", v(forces))],
    };
    raise(py, "SceneError", message, &fields)
}

/// `ShapeError`, with the fields of its Rust variant as attributes.
pub fn shape(py: Python<'_>, e: ShapeError) -> PyErr {
    let message = e.to_string();
    let v = |x: &dyn ToValue| x.to_value(py);
    let fields: Vec<(&str, Py<PyAny>)> = match &e {
        ShapeError::NonFinite { shape, parameter } => {
            vec![("shape", v(shape)), ("parameter", v(parameter))]
        }
        ShapeError::TooLarge {
            shape,
            parameter,
            value,
        } => vec![
            ("shape", v(shape)),
            ("parameter", v(parameter)),
            ("value", v(value)),
        ],
        ShapeError::NotPositive {
            shape,
            parameter,
            value,
        } => vec![
            ("shape", v(shape)),
            ("parameter", v(parameter)),
            ("value", v(value)),
        ],
        ShapeError::IndexOutOfRange {
            triangle,
            index,
            vertex_count,
        } => vec![
            ("triangle", v(triangle)),
            ("index", v(index)),
            ("vertex_count", v(vertex_count)),
        ],
        ShapeError::Degenerate { shape, reason } => {
            vec![("shape", v(shape)), ("reason", v(reason))]
        }
        ShapeError::Obj { path, reason } => vec![("path", v(path)), ("reason", v(reason))],
    };
    raise(py, "ShapeError", message, &fields)
}

/// `SceneFileError`, with the file, line, column and key as attributes.
pub fn scene_file(py: Python<'_>, e: SceneFileError) -> PyErr {
    let message = e.to_string();
    let v = |x: &dyn ToValue| x.to_value(py);
    let fields: Vec<(&str, Py<PyAny>)> = match &e {
        SceneFileError::Io { path, reason } => vec![("path", v(path)), ("reason", v(reason))],
        SceneFileError::Invalid {
            path,
            line,
            column,
            key,
            reason,
        } => vec![
            ("path", v(path)),
            ("line", v(line)),
            ("column", v(column)),
            ("key", v(key)),
            ("reason", v(reason)),
        ],
        SceneFileError::Unrepresentable { reason } => vec![("reason", v(reason))],
    };
    raise(py, "SceneFileError", message, &fields)
}

/// The exception for a failed step, with the fields of its Rust variant as attributes; a
/// Python force callback's own exception comes back as it was raised.
pub fn step(py: Python<'_>, e: StepError) -> PyErr {
    let message = e.to_string();
    let v = |x: &dyn ToValue| x.to_value(py);
    let (class, fields): (&str, Vec<(&str, Py<PyAny>)>) = match &e {
        StepError::InvalidTimeStep { dt } => ("TimeStepError", vec![("dt", v(dt))]),
        StepError::Diverged {
            step,
            particle,
            quantity,
        } => (
            "DivergenceError",
            vec![
                ("step", v(step)),
                ("particle", v(particle)),
                ("quantity", v(quantity)),
            ],
        ),
        StepError::NewtonDidNotConverge {
            step,
            iterations,
            residual,
        } => (
            "ConvergenceError",
            vec![
                ("step", v(step)),
                ("iterations", v(iterations)),
                ("residual", v(residual)),
            ],
        ),
        StepError::SingularNewtonMatrix { step } => ("ConvergenceError", vec![("step", v(step))]),
        StepError::StateMismatch {
            scene_particles,
            state_particles,
        } => (
            "StateError",
            vec![
                ("scene_particles", v(scene_particles)),
                ("state_particles", v(state_particles)),
            ],
        ),
        StepError::InvalidState { particle, quantity } => (
            "StateError",
            vec![("particle", v(particle)), ("quantity", v(quantity))],
        ),
        StepError::InvalidTime { time } => ("StateError", vec![("time", v(time))]),
        StepError::NotWholeSteps { duration, dt } => {
            ("InputError", vec![("duration", v(duration)), ("dt", v(dt))])
        }
        StepError::TooManySteps { steps } => ("InputError", vec![("steps", v(steps))]),
        StepError::InvalidSampleTime { index, time, dt } => (
            "InputError",
            vec![("index", v(index)), ("time", v(time)), ("dt", v(dt))],
        ),
        StepError::TooManyAdaptiveSteps { step, time, steps } => (
            "StepSizeError",
            vec![("step", v(step)), ("time", v(time)), ("steps", v(steps))],
        ),
        StepError::StepSizeTooSmall { step, time, size } => (
            "StepSizeError",
            vec![("step", v(step)), ("time", v(time)), ("size", v(size))],
        ),
        StepError::Interrupted { .. } => return PyKeyboardInterrupt::new_err(message),
        StepError::FactorOutOfMemory { step, bytes } => {
            let bytes = u64::try_from(*bytes).unwrap_or(u64::MAX);
            let error = PyMemoryError::new_err(message);
            let _ = error.value(py).setattr("bytes", bytes);
            let _ = error.value(py).setattr("step", *step);
            return error;
        }
        StepError::OutOfMemory { bytes } => {
            let bytes = u64::try_from(*bytes).unwrap_or(u64::MAX);
            let error = PyMemoryError::new_err(message);
            let _ = error.value(py).setattr("bytes", bytes);
            return error;
        }
        StepError::InvalidRun { parameter, value } => (
            "InputError",
            vec![("parameter", v(parameter)), ("value", v(value))],
        ),
        StepError::UnstableStep {
            dt,
            stable_dt,
            integrator,
        } => (
            "StabilityError",
            vec![
                ("dt", v(dt)),
                ("stable_dt", v(stable_dt)),
                ("integrator", v(integrator)),
            ],
        ),
        StepError::EnergyGrowth {
            step,
            ratio,
            factor,
        } => (
            "DivergenceError",
            vec![
                ("step", v(step)),
                ("ratio", v(ratio)),
                ("factor", v(factor)),
            ],
        ),
        StepError::Force { step, force, .. } => {
            let fields = vec![("step", v(step)), ("force", v(force))];
            let StepError::Force { source, .. } = e else {
                unreachable!("matched above")
            };
            return match source.downcast::<PyCallbackError>() {
                Ok(callback) => callback.0,
                Err(_) => raise(py, "ForceError", message, &fields),
            };
        }
    };
    raise(py, class, message, &fields)
}

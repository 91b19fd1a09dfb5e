//! Rust errors to Python exceptions (`mote._errors`), in one exhaustive match per error type.

use mote_core::{SceneError, ShapeError, StepError};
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

/// `InputError` (a bad argument shape, dtype or value before it reaches the engine).
pub fn input(py: Python<'_>, message: String) -> PyErr {
    raise(py, "InputError", message, &[])
}

/// `StateError`.
pub fn state(py: Python<'_>, message: String) -> PyErr {
    raise(py, "StateError", message, &[])
}

/// `SceneError`.
pub fn scene(py: Python<'_>, e: SceneError) -> PyErr {
    // Every variant is a refused scene description; the message names the culprit.
    let message = e.to_string();
    match e {
        SceneError::InvalidMass { .. }
        | SceneError::NonFiniteParticle { .. }
        | SceneError::ParticleOutOfRange { .. }
        | SceneError::SpringEndpointOutOfRange { .. }
        | SceneError::SpringToItself { .. }
        | SceneError::InvalidRestLength { .. }
        | SceneError::InvalidStiffness { .. }
        | SceneError::InvalidDamping { .. }
        | SceneError::InvalidParameter { .. }
        | SceneError::InvalidRadius { .. }
        | SceneError::InvalidCollider { .. }
        | SceneError::ForceParticleOutOfRange { .. } => raise(py, "SceneError", message, &[]),
    }
}

/// `ShapeError`.
pub fn shape(py: Python<'_>, e: ShapeError) -> PyErr {
    let message = e.to_string();
    match e {
        ShapeError::NonFinite { .. }
        | ShapeError::NotPositive { .. }
        | ShapeError::IndexOutOfRange { .. }
        | ShapeError::Degenerate { .. }
        | ShapeError::Obj { .. } => raise(py, "ShapeError", message, &[]),
    }
}

/// The exception for a failed step; a Python force callback's own exception comes back as it
/// was raised.
pub fn step(py: Python<'_>, e: StepError) -> PyErr {
    let message = e.to_string();
    let int = |v: u64| {
        v.into_pyobject(py)
            .map(|o| o.into_any().unbind())
            .expect("int")
    };
    match e {
        StepError::InvalidTimeStep { .. } => raise(py, "TimeStepError", message, &[]),
        StepError::Diverged {
            step,
            particle,
            quantity,
        } => {
            let quantity = quantity
                .to_string()
                .into_pyobject(py)
                .expect("str")
                .into_any()
                .unbind();
            raise(
                py,
                "DivergenceError",
                message,
                &[
                    ("step", int(step)),
                    ("particle", int(particle as u64)),
                    ("quantity", quantity),
                ],
            )
        }
        StepError::NewtonDidNotConverge {
            step,
            iterations,
            residual,
        } => {
            let residual = residual
                .into_pyobject(py)
                .expect("float")
                .into_any()
                .unbind();
            raise(
                py,
                "ConvergenceError",
                message,
                &[
                    ("step", int(step)),
                    ("iterations", int(iterations as u64)),
                    ("residual", residual),
                ],
            )
        }
        StepError::StateMismatch { .. } => raise(py, "StateError", message, &[]),
        StepError::UnstableStep { dt, stable_dt, .. } => {
            let float = |v: f64| v.into_pyobject(py).expect("float").into_any().unbind();
            raise(
                py,
                "StabilityError",
                message,
                &[("dt", float(dt)), ("stable_dt", float(stable_dt))],
            )
        }
        StepError::EnergyGrowth { step, ratio, .. } => {
            let ratio = ratio.into_pyobject(py).expect("float").into_any().unbind();
            raise(
                py,
                "DivergenceError",
                message,
                &[("step", int(step)), ("ratio", ratio)],
            )
        }
        StepError::Force {
            step,
            force,
            source,
        } => match source.downcast::<PyCallbackError>() {
            Ok(callback) => callback.0,
            Err(source) => raise(
                py,
                "ForceError",
                format!("step {step}: forces[{force}] failed: {source}"),
                &[("step", int(step)), ("force", int(force as u64))],
            ),
        },
    }
}

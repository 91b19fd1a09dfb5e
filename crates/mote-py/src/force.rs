//! A Python callable as a general force: `fn(x, v, t) -> (N, 3)`, with an optional Jacobian
//! callable `jacobian(x, v, t) -> (dfdx, dfdv)`, each `(N, 3, 3)`: per-particle blocks
//! `df_i/dx_i`, `df_i/dv_i` (the force on a particle depends on that particle's state only).
//! Without one, implicit integrators use finite differences.

use std::fmt;

use mote_core::{Force, ForceError, Jacobian, Mat3, Real, Vec3};
use pyo3::prelude::*;

use crate::convert;

/// A Python exception raised in a force callback, carried through the step unchanged.
pub struct PyCallbackError(pub PyErr);

impl fmt::Debug for PyCallbackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PyCallbackError({})", self.0)
    }
}

impl fmt::Display for PyCallbackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for PyCallbackError {}

/// A force whose value comes from Python.
pub struct PyForce {
    pub callback: Py<PyAny>,
    pub jacobian: Option<Py<PyAny>>,
}

impl fmt::Debug for PyForce {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PyForce(jacobian: {})", self.jacobian.is_some())
    }
}

fn wrap(e: PyErr) -> ForceError {
    Box::new(PyCallbackError(e))
}

/// Calls `callable(x, v, t)` with fresh `(N, 3)` arrays.
fn call<'py>(
    py: Python<'py>,
    callable: &Py<PyAny>,
    t: Real,
    x: &[Vec3],
    v: &[Vec3],
) -> PyResult<Bound<'py, PyAny>> {
    let xs = convert::vectors_to_numpy(py, x)?;
    let vs = convert::vectors_to_numpy(py, v)?;
    callable.bind(py).call1((xs, vs, t))
}

/// `(N, 3, 3)` blocks from a returned array.
fn blocks(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<Mat3>> {
    let (data, shape) = convert::floats(obj, name)?;
    if shape != [n, 3, 3] {
        return Err(convert::shape_mismatch(
            name,
            &format!("({n}, 3, 3)"),
            &shape,
        ));
    }
    Ok(data.chunks_exact(9).map(Mat3::from_row_slice).collect())
}

/// A callback returned something that is not an `(N, 3)` array of numbers: reported as
/// `mote.ForceError` (with the step and the force's index), unlike an exception the callback
/// raised itself, which propagates unchanged.
fn bad_result(what: String) -> ForceError {
    what.into()
}

impl Force for PyForce {
    fn add_forces(
        &self,
        t: Real,
        x: &[Vec3],
        v: &[Vec3],
        f: &mut [Vec3],
    ) -> Result<(), ForceError> {
        Python::attach(|py| {
            let out = call(py, &self.callback, t, x, v).map_err(wrap)?;
            let forces = convert::vectors(&out, "returned")
                .map_err(|e| bad_result(format!("{}", e.value(py))))?;
            if forces.len() != f.len() {
                return Err(bad_result(format!(
                    "returned {} forces for {} particles",
                    forces.len(),
                    f.len()
                )));
            }
            for (fi, gi) in f.iter_mut().zip(&forces) {
                *fi += gi;
            }
            Ok(())
        })
    }

    fn add_jacobian(
        &self,
        t: Real,
        x: &[Vec3],
        v: &[Vec3],
        jacobian: &mut Jacobian<'_>,
    ) -> Option<Result<(), ForceError>> {
        let callable = self.jacobian.as_ref()?;
        let result = Python::attach(|py| -> Result<(), ForceError> {
            let out = call(py, callable, t, x, v).map_err(wrap)?;
            let shaped = |e: PyErr| bad_result(format!("jacobian {}", e.value(py)));
            let (dfdx, dfdv): (Bound<'_, PyAny>, Bound<'_, PyAny>) = out
                .extract()
                .map_err(|_| bad_result("jacobian: expected a pair (dfdx, dfdv)".into()))?;
            let dfdx = blocks(&dfdx, "dfdx", x.len()).map_err(shaped)?;
            let dfdv = blocks(&dfdv, "dfdv", x.len()).map_err(shaped)?;
            for (i, (a, b)) in dfdx.into_iter().zip(dfdv).enumerate() {
                jacobian.add(i, i, a, b);
            }
            Ok(())
        });
        Some(result)
    }
}

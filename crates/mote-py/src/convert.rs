//! numpy and Python values in and out: every input goes through `numpy.asarray(..., float64)`
//! (so lists, tuples, float32 and integer arrays are accepted) and is checked for shape here,
//! naming the argument.

use mote_core::{Real, Vec3};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `obj` as a float64 array: `obj` itself where it is one (no copy is made to read it),
/// otherwise numpy's conversion.
fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<Real>>> {
    let py = obj.py();
    let numpy = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float64")?)?;
    let array = numpy
        .call_method("asarray", (obj,), Some(&kwargs))
        .map_err(|e| input(format!("{name}: cannot be read as float64 numbers ({e})")))?;
    array
        .cast_into::<PyArrayDyn<Real>>()
        .map_err(|_| input(format!("{name}: not a numeric array")))
}

/// A float64 copy of `obj`'s values in row-major order, with its shape.
pub fn floats(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<Real>, Vec<usize>)> {
    let array = float_array(obj, name)?;
    let shape = array.shape().to_vec();
    let data = array.readonly().as_array().iter().copied().collect();
    Ok((data, shape))
}

pub fn shape_mismatch(name: &str, expected: &str, shape: &[usize]) -> PyErr {
    input(format!("{name}: expected shape {expected}, got {shape:?}"))
}

/// `mote.InputError` with `message`.
pub fn input(message: String) -> PyErr {
    Python::attach(|py| crate::errors::input(py, message))
}

/// An `(N, 3)` array (or an empty one), read into vectors with no other copy.
pub fn vectors(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Vec3>> {
    let array = float_array(obj, name)?;
    let shape = array.shape().to_vec();
    match shape.as_slice() {
        [_, 3] => {
            let view = array.readonly();
            let rows = view.as_array();
            Ok(rows
                .outer_iter()
                .map(|r| Vec3::new(r[0], r[1], r[2]))
                .collect())
        }
        [0] => Ok(Vec::new()),
        _ => Err(shape_mismatch(name, "(N, 3)", &shape)),
    }
}

/// One 3-vector.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec3> {
    let (data, shape) = floats(obj, name)?;
    match shape.as_slice() {
        [3] => Ok(Vec3::from_column_slice(&data)),
        _ => Err(shape_mismatch(name, "(3,)", &shape)),
    }
}

/// A scalar broadcast to `n` values, or an `(n,)` array.
pub fn per_item(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<Real>> {
    let (data, shape) = floats(obj, name)?;
    match shape.as_slice() {
        [] => Ok(vec![data[0]; n]),
        [m] if *m == n => Ok(data),
        _ => Err(shape_mismatch(name, &format!("() or ({n},)"), &shape)),
    }
}

/// Non-negative integer indices of shape `expected` (`[None]` for any length, `[None, Some(2)]`
/// for pairs), from any integer array-like; floats that are whole numbers are refused too.
pub fn indices(
    obj: &Bound<'_, PyAny>,
    name: &str,
    columns: Option<usize>,
) -> PyResult<(Vec<usize>, Vec<usize>)> {
    let py = obj.py();
    let numpy = py.import("numpy")?;
    let array = numpy.call_method1("asarray", (obj,))?;
    let kind: String = array.getattr("dtype")?.getattr("kind")?.extract()?;
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    let empty = shape.iter().product::<usize>() == 0;
    if !(kind == "i" || kind == "u" || empty) {
        return Err(input(format!(
            "{name}: expected integer indices, got an array of dtype {}",
            array.getattr("dtype")?.str()?
        )));
    }
    let good_shape = match (columns, shape.as_slice()) {
        (None, [] | [_]) => true,
        (Some(c), [_, k]) => *k == c,
        (Some(_), [0]) => true,
        _ => false,
    };
    if !good_shape {
        let expected = columns.map_or("(N,)".to_string(), |c| format!("(N, {c})"));
        return Err(shape_mismatch(name, &expected, &shape));
    }
    let flat = array.call_method0("ravel")?;
    if empty {
        return Ok((Vec::new(), shape));
    }
    // Unsigned arrays (numpy's choice for ints past 2^63) are read as they are, not wrapped.
    let out = if kind == "u" {
        let values: Vec<u64> = flat.call_method1("astype", ("uint64",))?.extract()?;
        values
            .into_iter()
            .map(|v| usize::try_from(v).unwrap_or(usize::MAX))
            .collect()
    } else {
        let values: Vec<i64> = flat.call_method1("astype", ("int64",))?.extract()?;
        let mut out = Vec::with_capacity(values.len());
        for (k, v) in values.into_iter().enumerate() {
            if v < 0 {
                // Named by row and column for a table of indices (`pairs[3][1]`).
                let at = match columns {
                    Some(c) => format!("{name}[{}][{}]", k / c, k % c),
                    None => format!("{name}[{k}]"),
                };
                return Err(input(format!("{at}: index must be >= 0, got {v}")));
            }
            out.push(v as usize);
        }
        out
    };
    Ok((out, shape))
}

/// Positions or velocities as a new `(N, 3)` float64 array.
pub fn vectors_to_numpy<'py>(py: Python<'py>, v: &[Vec3]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<Real> = v.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    PyArray1::from_vec(py, flat)
        .reshape([v.len(), 3])
        .map(Bound::into_any)
}

/// A 3-vector as a new `(3,)` float64 array.
pub fn vector_to_numpy<'py>(py: Python<'py>, v: &Vec3) -> Bound<'py, PyAny> {
    PyArray1::from_slice(py, v.as_slice()).into_any()
}

/// Which of `n` particles being added are pinned: booleans (one, or shape (n,)), or the
/// integer indices of the pinned ones among them (as `Scene.pin` takes them).
pub fn pins(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<bool>> {
    let py = obj.py();
    let numpy = py.import("numpy")?;
    let array = numpy.call_method1("asarray", (obj,))?;
    let kind: String = array.getattr("dtype")?.getattr("kind")?.extract()?;
    let size: usize = array.getattr("size")?.extract()?;
    match kind.as_str() {
        "b" => numpy
            .call_method1("broadcast_to", (array, (n,)))
            .map_err(|_| input(format!("pinned: expected a bool or shape ({n},)")))?
            .call_method0("tolist")?
            .extract(),
        "i" | "u" => {
            let (list, _) = indices(obj, "pinned", None)?;
            let mut mask = vec![false; n];
            for (k, &i) in list.iter().enumerate() {
                if i >= n {
                    return Err(input(format!(
                        "pinned[{k}]: particle {i} is not among the {n} added"
                    )));
                }
                mask[i] = true;
            }
            Ok(mask)
        }
        _ if size == 0 => Ok(vec![false; n]),
        _ => Err(input(format!(
            "pinned: expected booleans or the integer indices of the pinned particles, got an array of dtype {}",
            array.getattr("dtype")?.str()?
        ))),
    }
}

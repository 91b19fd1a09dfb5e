//! Collider shapes: `mote._mote._make_shape(kind, params)` builds the engine's shape (checked
//! here, so a bad shape is refused when it is made); the Python classes in `mote.shapes`
//! (`HalfSpace`, `Sphere`, ...) hold it as `_handle`.

use mote_core::{Material, Real, Response, Shape, Vec3};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert;
use crate::errors;

/// A built collider shape (opaque; made by the `mote` shape classes).
#[pyclass(name = "_Shape", module = "mote._mote", frozen)]
pub struct PyShape {
    pub shape: Shape,
}

#[pymethods]
impl PyShape {
    /// The kind of shape ("sphere", "triangle mesh", ...).
    #[getter]
    fn kind(&self) -> &'static str {
        self.shape.kind()
    }

    /// Whether the shape has an inside (an open mesh has not).
    #[getter]
    fn has_interior(&self) -> bool {
        self.shape.has_interior()
    }

    fn __repr__(&self) -> String {
        format!("<mote shape: {}>", self.shape.kind())
    }
}

/// The engine shape a `mote` shape object holds, if `obj` is one.
pub fn handle(obj: &Bound<'_, PyAny>) -> Option<Shape> {
    let handle = obj.getattr("_handle").ok()?;
    let shape = handle.cast::<PyShape>().ok()?;
    Some(shape.get().shape.clone())
}

fn item<'py>(params: &Bound<'py, PyDict>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    params
        .get_item(name)?
        .ok_or_else(|| convert::input(format!("missing shape parameter {name:?}")))
}

fn real(params: &Bound<'_, PyDict>, name: &str) -> PyResult<Real> {
    let (v, shape) = convert::floats(&item(params, name)?, name)?;
    match shape.as_slice() {
        [] => Ok(v[0]),
        _ => Err(convert::shape_mismatch(name, "()", &shape)),
    }
}

fn vec3(params: &Bound<'_, PyDict>, name: &str) -> PyResult<Vec3> {
    convert::vector(&item(params, name)?, name)
}

/// The vertices (N, 3) and triangles (M, 3) of an OBJ file.
#[pyfunction]
pub fn _read_obj<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    errors::guard(py, "TriMesh.from_obj", || {
        let (vertices, triangles) = Shape::read_obj(path).map_err(|e| errors::shape(py, e))?;
        let (n, m) = (vertices.len(), triangles.len());
        let flat: Vec<Real> = vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let tris: Vec<i64> = triangles.iter().flatten().map(|&i| i as i64).collect();
        Ok((
            PyArray1::from_vec(py, flat).reshape([n, 3])?.into_any(),
            PyArray1::from_vec(py, tris).reshape([m, 3])?.into_any(),
        ))
    })
}

/// Builds a shape of `kind` from `params` (the shape class's constructor arguments).
#[pyfunction]
pub fn _make_shape(py: Python<'_>, kind: &str, params: &Bound<'_, PyDict>) -> PyResult<PyShape> {
    errors::guard(py, "Shape", || {
        let shape = match kind {
            "half_space" => Shape::half_space(vec3(params, "normal")?, real(params, "offset")?),
            "sphere" => Shape::sphere(real(params, "radius")?),
            "cuboid" => Shape::cuboid(vec3(params, "half_extents")?),
            "capsule" => Shape::capsule(
                vec3(params, "a")?,
                vec3(params, "b")?,
                real(params, "radius")?,
            ),
            "cylinder" => Shape::cylinder(real(params, "half_height")?, real(params, "radius")?),
            "convex_hull" => {
                Shape::convex_hull(&convert::vectors(&item(params, "points")?, "points")?)
            }
            "trimesh" => {
                let vertices = convert::vectors(&item(params, "vertices")?, "vertices")?;
                let (flat, _) =
                    convert::indices(&item(params, "triangles")?, "triangles", Some(3))?;
                let triangles: Vec<[usize; 3]> =
                    flat.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
                Shape::trimesh(&vertices, &triangles)
            }
            "obj" => {
                let path: std::path::PathBuf = item(params, "path")?.extract()?;
                Shape::trimesh_from_obj(path)
            }
            "height_field" => {
                let (data, shape) = convert::floats(&item(params, "heights")?, "heights")?;
                let [rows, cols] = shape.as_slice() else {
                    return Err(convert::shape_mismatch(
                        "heights",
                        "(rows, columns)",
                        &shape,
                    ));
                };
                let heights: Vec<Vec<Real>> = (0..*rows)
                    .map(|i| data[i * cols..(i + 1) * cols].to_vec())
                    .collect();
                Shape::height_field(&heights, vec3(params, "scale")?)
            }
            "compound" => {
                let mut parts = Vec::new();
                for (i, part) in item(params, "parts")?.try_iter()?.enumerate() {
                    let part = part?;
                    let (shape, position, rotation): (
                        Bound<'_, PyAny>,
                        Bound<'_, PyAny>,
                        Bound<'_, PyAny>,
                    ) = part.extract().map_err(|_| {
                        convert::input(format!("parts[{i}]: expected (shape, position, rotation)"))
                    })?;
                    let handle = handle(&shape)
                        .ok_or_else(|| convert::input(format!("parts[{i}]: not a mote shape")))?;
                    parts.push((
                        convert::vector(&position, &format!("parts[{i}].position"))?,
                        convert::vector(&rotation, &format!("parts[{i}].rotation"))?,
                        handle,
                    ));
                }
                Shape::compound(parts)
            }
            other => return Err(convert::input(format!("unknown shape kind {other:?}"))),
        };
        shape
            .map(|shape| PyShape { shape })
            .map_err(|e| errors::shape(py, e))
    })
}

/// How a collider's surface responds to a particle that hits it (Rust's `Material`):
/// `Material.sticky()`, `Material.inelastic()` (the default), `Material.elastic()` or
/// `Material.restitution(e)` with e in [0, 1], each `.with_friction(mu)` for Coulomb
/// friction mu >= 0. Checked when the collider is added.
#[pyclass(name = "Material", module = "mote", frozen, eq, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyMaterial(pub Material);

#[pymethods]
impl PyMaterial {
    /// The particle stops relative to the surface.
    #[staticmethod]
    fn sticky() -> Self {
        PyMaterial(Material::sticky())
    }

    /// The normal velocity is removed (e = 0).
    #[staticmethod]
    fn inelastic() -> Self {
        PyMaterial(Material::inelastic())
    }

    /// The normal velocity is reversed (e = 1).
    #[staticmethod]
    fn elastic() -> Self {
        PyMaterial(Material::elastic())
    }

    /// The normal velocity is reversed and scaled by the coefficient of restitution `e`.
    #[staticmethod]
    fn restitution(e: Real) -> Self {
        PyMaterial(Material::restitution(e))
    }

    /// The same material with Coulomb friction coefficient `mu` (>= 0).
    fn with_friction(&self, mu: Real) -> Self {
        PyMaterial(self.0.with_friction(mu))
    }

    /// The coefficient of restitution, or None for a sticky surface.
    #[getter]
    fn restitution_coefficient(&self) -> Option<Real> {
        match self.0.response {
            Response::Sticky => None,
            Response::Restitution(e) => Some(e),
        }
    }

    /// Coulomb's friction coefficient.
    #[getter]
    fn friction(&self) -> Real {
        self.0.friction
    }

    fn __repr__(&self) -> String {
        let base = match self.0.response {
            Response::Sticky => "mote.Material.sticky()".to_string(),
            Response::Restitution(e) => format!("mote.Material.restitution({e})"),
        };
        if self.0.friction == 0.0 {
            base
        } else {
            format!("{base}.with_friction({})", self.0.friction)
        }
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (e, mu) = match self.0.response {
            Response::Sticky => (None, self.0.friction),
            Response::Restitution(e) => (Some(e), self.0.friction),
        };
        let rebuild = py.import("mote._mote")?.getattr("_material")?;
        (rebuild, (e, mu)).into_pyobject(py)
    }
}

/// Rebuilds a material (pickling): restitution `e` (None: sticky) and friction `mu`.
#[pyfunction]
pub fn _material(e: Option<Real>, mu: Real) -> PyMaterial {
    let m = match e {
        None => Material::sticky(),
        Some(e) => Material::restitution(e),
    };
    PyMaterial(m.with_friction(mu))
}

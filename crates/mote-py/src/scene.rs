//! `mote.Scene`: particles, springs, colliders and forces, added in batches from numpy.
//!
//! Every successful call is also recorded (with copies of its converted arguments) so that a
//! scene, and a simulation of it, can be pickled and rebuilt exactly.

use mote_core::{Collider, Material, Particle, Real, Spring, Vec3, problems};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::convert::{self, vectors_to_numpy};
use crate::errors;
use crate::force::PyForce;
use crate::shapes::PyMaterial;

/// A particle system under construction (see the `mote` package docs).
///
/// A scene pickles by its data ([`PyLoadedScene`]), not by copies of the calls that built
/// it: no second copy of its particles and springs is kept. Only a scene with a Python force
/// records its calls from that force on (the data before it as one handle), since a force
/// pickles as its callables.
#[pyclass(name = "Scene", module = "mote")]
pub struct PyScene {
    pub inner: mote_core::Scene,
    /// `(method, args, kwargs)` of the calls since (and including) the data before the first
    /// Python force; empty while the scene has none.
    pub ops: Py<PyList>,
}

impl PyScene {
    /// Whether calls are recorded (after the scene's first Python force, which pickles by
    /// the calls that rebuild it): before, a call's arguments need not be copied for
    /// [`Self::record`].
    fn recording(&self, py: Python<'_>) -> bool {
        !self.ops.bind(py).is_empty()
    }

    /// Appends a call to the record, where calls are recorded (and always the first
    /// Python force, which starts the record).
    fn record(
        &self,
        py: Python<'_>,
        method: &str,
        args: Bound<'_, PyTuple>,
        kwargs: Option<Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let ops = self.ops.bind(py);
        if ops.is_empty() && method != "add_force" {
            return Ok(());
        }
        let kwargs = kwargs.unwrap_or_else(|| PyDict::new(py));
        ops.append((method, args, kwargs))
    }

    /// A Python scene of a scene made in Rust (read from a file).
    pub fn loaded(py: Python<'_>, scene: mote_core::Scene) -> PyResult<Self> {
        Ok(PyScene {
            inner: scene,
            ops: PyList::empty(py).unbind(),
        })
    }

    /// The calls that rebuild the scene: its data as one handle, then those recorded since
    /// its first Python force.
    pub fn pickle_ops<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let ops = self.ops.bind(py);
        if !ops.is_empty() {
            return PyList::new(py, ops.iter());
        }
        let list = PyList::empty(py);
        let handle = Py::new(
            py,
            PyLoadedScene {
                scene: self.inner.clone(),
            },
        )?;
        list.append(("_toml", (handle,), PyDict::new(py)))?;
        Ok(list)
    }
}

/// A scene's data (no user forces), as a pickled scene holds it: it shares the scene's arrays
/// (no copy) and pickles as arrays: particles, springs, settings, and the colliders as their
/// scene-file tables.
#[pyclass(name = "_LoadedScene", module = "mote._mote", frozen)]
pub struct PyLoadedScene {
    scene: mote_core::Scene,
}

#[pymethods]
impl PyLoadedScene {
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let s = &self.scene;
        let n = s.particle_count();
        let state = s.initial_state();
        let d = PyDict::new(py);
        d.set_item("gravity", convert::vector_to_numpy(py, &s.gravity()))?;
        d.set_item("drag", s.drag())?;
        d.set_item("particle_radius", s.particle_radius())?;
        d.set_item("positions", vectors_to_numpy(py, state.positions())?)?;
        d.set_item("velocities", vectors_to_numpy(py, state.velocities())?)?;
        d.set_item("masses", PyArray1::from_slice(py, s.masses()))?;
        let pinned: Vec<bool> = (0..n).map(|i| s.is_pinned(i)).collect();
        d.set_item("pinned", PyArray1::from_vec(py, pinned))?;
        let radii: Vec<Real> = (0..n)
            .map(|i| s.own_radius(i).unwrap_or(Real::NAN))
            .collect();
        d.set_item("radii", PyArray1::from_vec(py, radii))?;
        let count = s.spring_count();
        let (mut pairs, mut k, mut c, mut l) = (
            Vec::with_capacity(2 * count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        );
        for spring in s.springs() {
            pairs.extend([spring.a as u64, spring.b as u64]);
            k.push(spring.stiffness);
            c.push(spring.damping);
            l.push(spring.rest_length.unwrap_or(Real::NAN));
        }
        d.set_item("pairs", PyArray1::from_vec(py, pairs))?;
        d.set_item("stiffness", PyArray1::from_vec(py, k))?;
        d.set_item("damping", PyArray1::from_vec(py, c))?;
        d.set_item("rest_length", PyArray1::from_vec(py, l))?;
        let mut colliders = mote_core::Scene::new();
        colliders
            .add_colliders(s.colliders().iter().cloned())
            .map_err(|e| errors::scene(py, e))?;
        let text =
            mote_core::scenefile::to_toml(&colliders).map_err(|e| errors::scene_file(py, e))?;
        d.set_item("colliders", text)?;
        let rebuild = py.import("mote._mote")?.getattr("_scene_data")?;
        (rebuild, (d,)).into_pyobject(py)
    }
}

fn ids(py: Python<'_>, range: std::ops::Range<usize>) -> Bound<'_, PyArray1<i64>> {
    PyArray1::from_vec(py, (range.start as i64..range.end as i64).collect())
}

/// The scene a pickled [`PyLoadedScene`] holds.
#[pyfunction]
pub fn _scene_data(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<PyLoadedScene> {
    errors::guard(py, "Scene (unpickling)", || scene_data(py, d))
}

fn scene_data(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<PyLoadedScene> {
    let item = |name: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(name)?
            .ok_or_else(|| convert::input(format!("scene data: {name} missing")))
    };
    let floats = |name: &str| -> PyResult<Vec<Real>> { Ok(convert::floats(&item(name)?, name)?.0) };
    let mut scene = mote_core::Scene::new();
    let fail = |e| errors::scene(py, e);
    scene
        .set_gravity(convert::vector(&item("gravity")?, "gravity")?)
        .map_err(fail)?;
    scene.set_drag(item("drag")?.extract()?).map_err(fail)?;
    scene
        .set_particle_radius(item("particle_radius")?.extract()?)
        .map_err(fail)?;
    let x = convert::vectors(&item("positions")?, "positions")?;
    let v = convert::vectors(&item("velocities")?, "velocities")?;
    let m = floats("masses")?;
    let pinned: Vec<bool> = item("pinned")?.extract()?;
    let radii = floats("radii")?;
    let pairs: Vec<u64> = item("pairs")?.extract()?;
    let (k, c, l) = (
        floats("stiffness")?,
        floats("damping")?,
        floats("rest_length")?,
    );
    // Pickles are ours, but a damaged one is an error, not an index out of bounds.
    let (n, springs) = (x.len(), k.len());
    let per_particle = [v.len(), m.len(), pinned.len(), radii.len()];
    if per_particle.iter().any(|&len| len != n)
        || c.len() != springs
        || l.len() != springs
        || pairs.len() != 2 * springs
    {
        return Err(convert::input(format!(
            "scene data: the arrays do not fit: {n} positions against {per_particle:?} \
             velocities, masses, pins and radii; {springs} stiffnesses against {} dampings, \
             {} rest lengths and {} endpoints",
            c.len(),
            l.len(),
            pairs.len()
        )));
    }
    scene
        .add_particles((0..x.len()).map(|i| {
            let p = Particle::new(x[i]).with_velocity(v[i]).with_mass(m[i]);
            let p = if pinned[i] { p.pinned() } else { p };
            if radii[i].is_nan() {
                p
            } else {
                p.with_radius(radii[i])
            }
        }))
        .map_err(fail)?;
    scene
        .add_springs((0..k.len()).map(|i| {
            Spring::new(pairs[2 * i] as usize, pairs[2 * i + 1] as usize, k[i])
                .with_damping(c[i])
                .with_rest_length(l[i])
        }))
        .map_err(fail)?;
    let text: String = item("colliders")?.extract()?;
    let colliders = mote_core::scenefile::SceneFile::parse(&text, "<pickle>", ".".as_ref())
        .map_err(|e| errors::scene_file(py, e))?;
    scene
        .add_colliders(colliders.scene.colliders().iter().cloned())
        .map_err(fail)?;
    Ok(PyLoadedScene { scene })
}

#[pymethods]
impl PyScene {
    #[new]
    #[pyo3(signature = (gravity = None, drag = 0.0, particle_radius = 0.0))]
    fn new(
        py: Python<'_>,
        gravity: Option<&Bound<'_, PyAny>>,
        drag: Real,
        particle_radius: Real,
    ) -> PyResult<Self> {
        let mut scene = PyScene {
            inner: mote_core::Scene::new(),
            ops: PyList::empty(py).unbind(),
        };
        if let Some(g) = gravity {
            scene.set_gravity(py, g)?;
        }
        if drag != 0.0 {
            scene.set_drag(py, drag)?;
        }
        if particle_radius != 0.0 {
            scene.set_particle_radius(py, particle_radius)?;
        }
        Ok(scene)
    }

    /// Sets the gravitational acceleration (3,) [m/s^2].
    fn set_gravity(&mut self, py: Python<'_>, gravity: &Bound<'_, PyAny>) -> PyResult<()> {
        errors::guard(py, "Scene.set_gravity", || {
            let g = convert::vector(gravity, "gravity")?;
            self.inner
                .set_gravity(g)
                .map_err(|e| errors::scene(py, e))?;
            self.record(
                py,
                "set_gravity",
                (convert::vector_to_numpy(py, &g),).into_pyobject(py)?,
                None,
            )
        })
    }

    /// Sets the linear air drag coefficient [kg/s] (>= 0).
    fn set_drag(&mut self, py: Python<'_>, drag: Real) -> PyResult<()> {
        errors::guard(py, "Scene.set_drag", || {
            self.inner
                .set_drag(drag)
                .map_err(|e| errors::scene(py, e))?;
            self.record(py, "set_drag", (drag,).into_pyobject(py)?, None)
        })
    }

    /// Sets the collision radius [m] of every particle without its own.
    fn set_particle_radius(&mut self, py: Python<'_>, radius: Real) -> PyResult<()> {
        errors::guard(py, "Scene.set_particle_radius", || {
            self.inner
                .set_particle_radius(radius)
                .map_err(|e| errors::scene(py, e))?;
            self.record(
                py,
                "set_particle_radius",
                (radius,).into_pyobject(py)?,
                None,
            )
        })
    }

    /// Adds particles, all or none; returns their indices (int64).
    #[pyo3(signature = (positions, velocities = None, masses = None, radii = None, pinned = None))]
    fn add_particles<'py>(
        &mut self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        velocities: Option<&Bound<'py, PyAny>>,
        masses: Option<&Bound<'py, PyAny>>,
        radii: Option<&Bound<'py, PyAny>>,
        pinned: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        errors::guard(py, "Scene.add_particles", || {
            let x = convert::vectors(positions, "positions")?;
            let n = x.len();
            let v = match velocities {
                Some(v) => {
                    let v = convert::vectors(v, "velocities")?;
                    if v.len() != n {
                        return Err(convert::shape_mismatch(
                            "velocities",
                            &format!("({n}, 3)"),
                            &[v.len(), 3],
                        ));
                    }
                    Some(v)
                }
                None => None,
            };
            let m = match masses {
                Some(m) => convert::per_item(m, "masses", n)?,
                None => vec![1.0; n],
            };
            let r = match radii {
                Some(r) => Some(convert::per_item(r, "radii", n)?),
                None => None,
            };
            let pins: Vec<bool> = match pinned {
                Some(p) => convert::pins(p, n)?,
                None => vec![false; n],
            };
            let particles = (0..n).map(|i| {
                let velocity = v.as_ref().map_or(Vec3::zeros(), |v| v[i]);
                let mut p = Particle::new(x[i]).with_velocity(velocity).with_mass(m[i]);
                if pins[i] {
                    p = p.pinned();
                }
                if let Some(r) = &r {
                    p = p.with_radius(r[i]);
                }
                p
            });
            let range = self
                .inner
                .add_particles(particles)
                .map_err(|e| errors::scene(py, e))?;
            if self.recording(py) {
                let kwargs = PyDict::new(py);
                let v = v.unwrap_or_else(|| vec![Vec3::zeros(); n]);
                kwargs.set_item("velocities", vectors_to_numpy(py, &v)?)?;
                kwargs.set_item("masses", PyArray1::from_vec(py, m))?;
                if let Some(r) = r {
                    kwargs.set_item("radii", PyArray1::from_vec(py, r))?;
                }
                kwargs.set_item("pinned", PyArray1::from_vec(py, pins))?;
                self.record(
                    py,
                    "add_particles",
                    (vectors_to_numpy(py, &x)?,).into_pyobject(py)?,
                    Some(kwargs),
                )?;
            }
            Ok(ids(py, range))
        })
    }

    /// Adds one particle; returns its index.
    #[pyo3(signature = (position, velocity = None, mass = 1.0, radius = None, pinned = false))]
    fn add_particle(
        &mut self,
        py: Python<'_>,
        position: &Bound<'_, PyAny>,
        velocity: Option<&Bound<'_, PyAny>>,
        mass: Real,
        radius: Option<Real>,
        pinned: bool,
    ) -> PyResult<i64> {
        errors::guard(py, "Scene.add_particle", || {
            let x = convert::vector(position, "position")?;
            let v = match velocity {
                Some(v) => convert::vector(v, "velocity")?,
                None => Vec3::zeros(),
            };
            let xs = vectors_to_numpy(py, &[x])?;
            let vs = vectors_to_numpy(py, &[v])?;
            let masses = mass.into_pyobject(py)?.into_any();
            let radii = radius
                .map(|r| r.into_pyobject(py))
                .transpose()?
                .map(Bound::into_any);
            let pins = pinned.into_pyobject(py)?.to_owned().into_any();
            let out = self.add_particles(
                py,
                &xs,
                Some(&vs),
                Some(&masses),
                radii.as_ref(),
                Some(&pins),
            )?;
            let first: Vec<i64> = out.readonly_first()?;
            Ok(first[0])
        })
    }

    /// Pins particles (inverse mass 0): an index or an array of them, all or none.
    fn pin(&mut self, py: Python<'_>, particles: &Bound<'_, PyAny>) -> PyResult<()> {
        errors::guard(py, "Scene.pin", || {
            let (list, _) = convert::indices(particles, "particles", None)?;
            let n = self.inner.particle_count();
            if let Some(&bad) = list.iter().find(|&&p| p >= n) {
                return Err(errors::scene(
                    py,
                    mote_core::SceneError::ParticleOutOfRange {
                        particle: bad,
                        particle_count: n,
                    },
                ));
            }
            for &p in &list {
                self.inner.pin(p).map_err(|e| errors::scene(py, e))?;
            }
            let array = PyArray1::from_vec(py, list.iter().map(|&p| p as i64).collect());
            self.record(py, "pin", (array,).into_pyobject(py)?, None)
        })
    }

    /// Adds springs between `pairs` (S, 2), all or none; stiffness [N per unit strain] (given),
    /// damping [N s/m] and rest lengths [m] are scalars or (S,) arrays; a rest length that is
    /// None (or NaN in an array) is the current distance. Returns their indices.
    #[pyo3(signature = (pairs, stiffness, damping = None, rest_lengths = None))]
    fn add_springs<'py>(
        &mut self,
        py: Python<'py>,
        pairs: &Bound<'py, PyAny>,
        stiffness: &Bound<'py, PyAny>,
        damping: Option<&Bound<'py, PyAny>>,
        rest_lengths: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        errors::guard(py, "Scene.add_springs", || {
            let (flat, _) = convert::indices(pairs, "pairs", Some(2))?;
            let s = flat.len() / 2;
            let k = convert::per_item(stiffness, "stiffness", s)?;
            let c = match damping {
                Some(c) => convert::per_item(c, "damping", s)?,
                None => vec![0.0; s],
            };
            let l = match rest_lengths {
                Some(l) => convert::per_item(l, "rest_lengths", s)?,
                None => vec![Real::NAN; s],
            };
            let springs = (0..s).map(|i| {
                let spring = Spring::new(flat[2 * i], flat[2 * i + 1], k[i]).with_damping(c[i]);
                if l[i].is_nan() {
                    spring
                } else {
                    spring.with_rest_length(l[i])
                }
            });
            let range = self
                .inner
                .add_springs(springs)
                .map_err(|e| errors::scene(py, e))?;
            if self.recording(py) {
                // Record the rest lengths actually used, so a rebuilt scene does not depend on
                // the positions at the time of the call.
                let used: Vec<Real> = self
                    .inner
                    .springs()
                    .skip(range.start)
                    .map(|sp| sp.rest_length.unwrap_or(Real::NAN))
                    .collect();
                let kwargs = PyDict::new(py);
                kwargs.set_item("stiffness", PyArray1::from_vec(py, k))?;
                kwargs.set_item("damping", PyArray1::from_vec(py, c))?;
                kwargs.set_item("rest_lengths", PyArray1::from_vec(py, used))?;
                let pairs = PyArray1::from_vec(py, flat.iter().map(|&p| p as i64).collect())
                    .reshape([s, 2])?;
                self.record(py, "add_springs", (pairs,).into_pyobject(py)?, Some(kwargs))?;
            }
            Ok(ids(py, range))
        })
    }

    /// Adds one spring; returns its index.
    #[pyo3(signature = (a, b, stiffness, damping = 0.0, rest_length = None))]
    fn add_spring(
        &mut self,
        py: Python<'_>,
        a: i64,
        b: i64,
        stiffness: Real,
        damping: Real,
        rest_length: Option<Real>,
    ) -> PyResult<i64> {
        errors::guard(py, "Scene.add_spring", || {
            let pairs = PyList::new(py, [[a, b]])?.into_any();
            let k = stiffness.into_pyobject(py)?.into_any();
            let c = damping.into_pyobject(py)?.into_any();
            let l = rest_length
                .map(|l| l.into_pyobject(py))
                .transpose()?
                .map(Bound::into_any);
            let out = self.add_springs(py, &pairs, &k, Some(&c), l.as_ref())?;
            let first: Vec<i64> = out.readonly_first()?;
            Ok(first[0])
        })
    }

    /// Adds a collider of `shape`; returns its index. `material` (a `mote.Material`, default
    /// inelastic and frictionless) is how its surface responds; `position`, `rotation` (axis
    /// times angle [rad]) place it; `velocity` and `angular_velocity` make it kinematic.
    #[pyo3(signature = (shape, *, material = None, position = None, rotation = None, velocity = None, angular_velocity = None))]
    #[allow(clippy::too_many_arguments)]
    fn add_collider(
        &mut self,
        py: Python<'_>,
        shape: &Bound<'_, PyAny>,
        material: Option<PyMaterial>,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        angular_velocity: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<i64> {
        errors::guard(py, "Scene.add_collider", || {
            let handle = crate::shapes::handle(shape).ok_or_else(|| {
                let given = shape.repr().map(|r| r.to_string()).unwrap_or_default();
                convert::input(format!(
                    "shape: expected a mote shape (mote.HalfSpace(...), mote.Sphere(...), ...), got {given}"
                ))
            })?;
            let material = material.unwrap_or(PyMaterial(Material::default()));
            let get = |v: Option<&Bound<'_, PyAny>>, name: &str| -> PyResult<Vec3> {
                v.map_or(Ok(Vec3::zeros()), |v| convert::vector(v, name))
            };
            let (p, r, v, w) = (
                get(position, "position")?,
                get(rotation, "rotation")?,
                get(velocity, "velocity")?,
                get(angular_velocity, "angular_velocity")?,
            );
            let collider = Collider::new(handle)
                .at(p)
                .rotated(r)
                .moving(v, w)
                .with_material(material.0);
            let index = self
                .inner
                .add_collider(collider)
                .map_err(|e| errors::scene(py, e))?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("material", material)?;
            for (name, value) in [
                ("position", p),
                ("rotation", r),
                ("velocity", v),
                ("angular_velocity", w),
            ] {
                kwargs.set_item(name, convert::vector_to_numpy(py, &value))?;
            }
            self.record(
                py,
                "add_collider",
                (shape,).into_pyobject(py)?,
                Some(kwargs),
            )?;
            Ok(index as i64)
        })
    }

    /// Makes this empty scene Rust's ready-made scene `name` of `mote_core::problems`
    /// ("cloth", "damped_cloth", "cloth_on_sphere", "chain", "hanging_block") with its numeric
    /// arguments
    /// (see `mote.problems`).
    fn _problem(&mut self, py: Python<'_>, name: &str, values: Vec<Real>) -> PyResult<()> {
        errors::guard(py, "Scene._problem", || {
            if self.inner.particle_count() > 0 || !self.ops.bind(py).is_empty() {
                return Err(convert::input(
                    "a ready-made scene is built into an empty Scene".into(),
                ));
            }
            let count = |x: Real, what: &str| -> PyResult<usize> {
                if x.is_finite() && x >= 0.0 && x.fract() == 0.0 {
                    Ok(x as usize)
                } else {
                    Err(convert::input(format!("{what}: expected a count, got {x}")))
                }
            };
            let n = |need: usize| -> PyResult<()> {
                if values.len() == need {
                    Ok(())
                } else {
                    Err(convert::input(format!(
                        "{name}: expected {need} arguments, got {}",
                        values.len()
                    )))
                }
            };
            let scene = match name {
                "cloth" => {
                    n(2)?;
                    problems::cloth(count(values[0], "n")?, values[1])
                }
                "damped_cloth" => {
                    n(3)?;
                    problems::damped_cloth(count(values[0], "n")?, values[1], values[2])
                }
                "cloth_on_sphere" => {
                    n(2)?;
                    problems::cloth_on_sphere(count(values[0], "n")?, values[1])
                }
                "chain" => {
                    n(5)?;
                    problems::chain(count(values[0], "n")?, values[1], values[2], values[3], values[4])
                }
                "hanging_block" => {
                    n(2)?;
                    problems::hanging_block(count(values[0], "n")?, values[1])
                }
                other => {
                    return Err(convert::input(format!(
                        "problem: unknown {other:?}; expected 'cloth', 'damped_cloth', 'cloth_on_sphere', 'chain' or 'hanging_block'"
                    )));
                }
            }
            .map_err(|e| errors::scene(py, e))?;
            self.inner = scene;
            let args = (name, PyList::new(py, values)?).into_pyobject(py)?;
            self.record(py, "_problem", args, None)
        })
    }

    /// The scene of the TOML scene file at `path` (see `docs/scenes.md`); its `[integrator]`
    /// and `[run]` tables are read by `mote.SceneFile.read`. Raises `SceneFileError` naming
    /// the file, line and key of what is wrong.
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let file = crate::scenefile::read(py, path)?;
        PyScene::loaded(py, file.scene)
    }

    /// The scene as a TOML scene file's text: every particle and spring listed, the colliders
    /// with their shapes' arguments; `Scene.from_toml` of it gives the same scene, bit for bit.
    /// A scene with a Python force cannot be written (`SceneFileError`).
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        errors::guard(py, "Scene.to_toml", || {
            mote_core::scenefile::to_toml(&self.inner).map_err(|e| errors::scene_file(py, e))
        })
    }

    /// Makes this empty scene a scene read from a file (how a loaded scene is recorded).
    fn _toml(&mut self, py: Python<'_>, loaded: &Bound<'_, PyLoadedScene>) -> PyResult<()> {
        errors::guard(py, "Scene._toml", || {
            if self.inner.particle_count() > 0 || !self.ops.bind(py).is_empty() {
                return Err(convert::input(
                    "a scene file is read into an empty Scene".into(),
                ));
            }
            self.inner = loaded.get().scene.clone();
            let args = (loaded.clone(),).into_pyobject(py)?;
            self.record(py, "_toml", args, None)
        })
    }

    /// Adds a general force `fn(x, v, t) -> (N, 3)` [N]; `jacobian(x, v, t) -> (dfdx, dfdv)`,
    /// each (N, 3, 3) per-particle blocks, is optional (implicit integrators otherwise use
    /// finite differences). Returns its index. An exception the callback raises ends the step
    /// and propagates unchanged.
    #[pyo3(signature = (force, jacobian = None))]
    fn add_force(
        &mut self,
        py: Python<'_>,
        force: &Bound<'_, PyAny>,
        jacobian: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<i64> {
        errors::guard(py, "Scene.add_force", || {
            if !force.is_callable() {
                return Err(convert::input(
                    "force: expected a callable fn(x, v, t)".into(),
                ));
            }
            if let Some(j) = jacobian {
                if !j.is_callable() {
                    return Err(convert::input(
                        "jacobian: expected a callable fn(x, v, t)".into(),
                    ));
                }
            }
            if self.ops.bind(py).is_empty() {
                // From the first Python force on the calls are recorded, after the data so far.
                for op in self.pickle_ops(py)?.iter() {
                    self.ops.bind(py).append(op)?;
                }
            }
            let index = self
                .inner
                .add_force(PyForce {
                    callback: force.clone().unbind(),
                    jacobian: jacobian.map(|j| j.clone().unbind()),
                })
                .map_err(|e| errors::scene(py, e))?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("jacobian", jacobian)?;
            self.record(py, "add_force", (force,).into_pyobject(py)?, Some(kwargs))?;
            Ok(index as i64)
        })
    }

    /// The largest stable step [s] of `integrator` (an integrator or its name) for the scene
    /// about its initial state, from its fastest oscillation: infinite for implicit methods
    /// and scenes without springs, 0 for forward Euler with springs.
    fn stable_dt(&self, py: Python<'_>, integrator: &Bound<'_, PyAny>) -> PyResult<Real> {
        errors::guard(py, "Scene.stable_dt", || {
            let (spec, _) = crate::integrators::resolve(integrator)?;
            let scene = &self.inner;
            Ok(py.detach(|| mote_core::stability::stable_dt(scene, spec.build().as_ref())))
        })
    }

    /// Number of particles.
    #[getter]
    fn particle_count(&self) -> usize {
        self.inner.particle_count()
    }

    /// Number of springs.
    #[getter]
    fn spring_count(&self) -> usize {
        self.inner.spring_count()
    }

    /// Number of colliders.
    #[getter]
    fn collider_count(&self) -> usize {
        self.inner.collider_count()
    }

    /// Number of general forces.
    #[getter]
    fn force_count(&self) -> usize {
        self.inner.force_count()
    }

    /// Gravity (3,) [m/s^2] (a copy).
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        convert::vector_to_numpy(py, &self.inner.gravity())
    }

    /// Linear drag coefficient [kg/s].
    #[getter]
    fn drag(&self) -> Real {
        self.inner.drag()
    }

    /// Initial positions (N, 3) [m] (a copy).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, self.inner.initial_state().positions())
    }

    /// Initial velocities (N, 3) [m/s] (a copy).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, self.inner.initial_state().velocities())
    }

    /// Masses (N,) [kg] (a copy).
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<Real>> {
        PyArray1::from_slice(py, self.inner.masses())
    }

    /// The springs as arrays (copies), in the order they were added: ``pairs`` (S, 2) of
    /// particle indices, ``stiffness`` [N per unit strain], ``damping`` [N s/m] and
    /// ``rest_length`` [m], each (S,).
    #[getter]
    fn springs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let count = self.inner.spring_count();
        let (mut pairs, mut k, mut c, mut l) = (
            Vec::with_capacity(2 * count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        );
        for s in self.inner.springs() {
            pairs.extend([s.a as i64, s.b as i64]);
            k.push(s.stiffness);
            c.push(s.damping);
            l.push(s.rest_length.unwrap_or(Real::NAN));
        }
        let d = PyDict::new(py);
        d.set_item("pairs", PyArray1::from_vec(py, pairs).reshape([count, 2])?)?;
        d.set_item("stiffness", PyArray1::from_vec(py, k))?;
        d.set_item("damping", PyArray1::from_vec(py, c))?;
        d.set_item("rest_length", PyArray1::from_vec(py, l))?;
        Ok(d)
    }

    /// The colliders, each as the dict of its scene-file table: ``shape`` and the shape's
    /// arguments, ``position`` [m], ``rotation`` (axis times angle [rad]), ``velocity`` and
    /// ``angular_velocity`` if it moves, ``material``.
    #[getter]
    fn colliders<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for c in self.inner.colliders() {
            list.append(toml_to_python(
                py,
                &toml::Value::Table(mote_core::scenefile::collider_table(c)),
            )?)?;
        }
        Ok(list)
    }

    /// Whether each particle is pinned (N,) (a copy).
    #[getter]
    fn pinned<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_vec(
            py,
            (0..self.inner.particle_count())
                .map(|i| self.inner.is_pinned(i))
                .collect(),
        )
    }

    fn __repr__(&self) -> String {
        let g = self.inner.gravity();
        format!(
            "mote.Scene({} particles, {} springs, {} colliders, {} forces, gravity=({}, {}, {}), drag={})",
            self.inner.particle_count(),
            self.inner.spring_count(),
            self.inner.collider_count(),
            self.inner.force_count(),
            g.x,
            g.y,
            g.z,
            self.inner.drag()
        )
    }

    /// ``(scene, order)``: the same scene with its particles renumbered along its springs
    /// (reverse Cuthill–McKee), and ``order`` (N,): particle ``i`` of the new scene is
    /// particle ``order[i]`` of this one. Spring ``s`` is still spring ``s``; masses, pins,
    /// radii, colliders and settings come along. An explicit step on a scene whose springs
    /// join distant numbers (a mesh in its mesher's order) runs several times faster
    /// renumbered; trajectories agree to rounding. A ``Simulation`` of 10,000 particles or
    /// more does this itself behind its API; this gives the numbers. Results in this
    /// scene's numbering: ``x = np.empty_like(y); x[order] = y``. Raises ``SceneError`` on
    /// a scene with Python forces (they index particles): renumber first, then add them.
    fn renumbered<'py>(&self, py: Python<'py>) -> PyResult<(PyScene, Bound<'py, PyArray1<i64>>)> {
        errors::guard(py, "Scene.renumbered", || {
            let (scene, order) = self.inner.renumbered().map_err(|e| errors::scene(py, e))?;
            let order = PyArray1::from_vec(py, order.into_iter().map(|i| i as i64).collect());
            Ok((PyScene::loaded(py, scene)?, order))
        })
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let rebuild = py.import("mote._mote")?.getattr("_scene_from_ops")?;
        (rebuild, (self.pickle_ops(py)?,)).into_pyobject(py)
    }
}

/// Rebuilds a scene by replaying recorded calls (used by pickling).
#[pyfunction]
pub fn _scene_from_ops(py: Python<'_>, ops: &Bound<'_, PyList>) -> PyResult<Py<PyScene>> {
    let scene = Py::new(py, PyScene::new(py, None, 0.0, 0.0)?)?;
    for op in ops.iter() {
        let (method, args, kwargs): (String, Bound<'_, PyTuple>, Bound<'_, PyDict>) =
            op.extract()?;
        scene
            .bind(py)
            .call_method(method.as_str(), args, Some(&kwargs))?;
    }
    Ok(scene)
}

/// A TOML value as Python's: tables as dicts, arrays as lists.
fn toml_to_python<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(toml_to_python(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(table) => {
            let dict = PyDict::new(py);
            for (key, item) in table {
                dict.set_item(key, toml_to_python(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

trait FirstIds {
    fn readonly_first(&self) -> PyResult<Vec<i64>>;
}

impl FirstIds for Bound<'_, PyArray1<i64>> {
    fn readonly_first(&self) -> PyResult<Vec<i64>> {
        use numpy::PyArrayMethods;
        Ok(self.readonly().as_slice()?.to_vec())
    }
}

//! `mote.SceneFile`: a TOML scene file, read: the scene, its integrator and its settings.

use std::path::PathBuf;

use mote_core::scenefile::SceneFile;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::integrators;
use crate::scene::PyScene;

/// Reads the scene file at `path`.
pub fn read(py: Python<'_>, path: PathBuf) -> PyResult<SceneFile> {
    py.detach(|| SceneFile::read(&path))
        .map_err(|e| errors::scene_file(py, e))
}

/// A TOML scene file (see `docs/scenes.md`), read: ``SceneFile.read(path)``.
///
/// ``scene`` is the :class:`Scene`; ``integrator`` the integrator object its
/// ``[integrator]`` names (or None); ``run`` a dict of ``dt``, ``duration`` [s] and
/// ``record_every`` (None where the file gives none); ``output`` a dict of ``format``
/// (``"auto"``, ``"hdf5"``, ``"npz"``), ``vtk``, ``ply`` and ``render``.
#[pyclass(name = "SceneFile", module = "mote", frozen)]
pub struct PySceneFile {
    file: SceneFile,
    path: PathBuf,
}

#[pymethods]
impl PySceneFile {
    /// Reads the scene file at `path`; raises `SceneFileError` naming the file, line and key
    /// of what is wrong.
    #[staticmethod]
    fn read(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let file = read(py, path.clone())?;
        Ok(PySceneFile { file, path })
    }

    /// The file's path.
    #[getter]
    fn path(&self) -> String {
        self.path.display().to_string()
    }

    /// The scene (a new :class:`Scene` at each access).
    #[getter]
    fn scene(&self, py: Python<'_>) -> PyResult<PyScene> {
        PyScene::loaded(py, self.file.scene.clone())
    }

    /// The integrator of ``[integrator]``, or None.
    #[getter]
    fn integrator<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.file
            .integrator
            .map(|spec| integrators::object(py, spec))
            .transpose()
    }

    /// ``[run]``: ``dt`` and ``duration`` [s] (None if not given) and ``record_every``.
    #[getter]
    fn run<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("dt", self.file.run.dt)?;
        d.set_item("duration", self.file.run.duration)?;
        d.set_item("record_every", self.file.run.record_every)?;
        Ok(d)
    }

    /// ``[output]``: ``format``, ``vtk``, ``ply``, ``render``.
    #[getter]
    fn output<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = &self.file.output;
        let d = PyDict::new(py);
        d.set_item("format", o.format.name())?;
        d.set_item("vtk", o.vtk)?;
        d.set_item("ply", o.ply)?;
        d.set_item("render", o.render)?;
        Ok(d)
    }

    /// The file as text again, every particle and spring listed.
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        self.file.to_toml().map_err(|e| errors::scene_file(py, e))
    }

    fn __repr__(&self) -> String {
        format!(
            "mote.SceneFile({:?}: {} particles, {} springs, {} colliders, integrator {})",
            self.path.display().to_string(),
            self.file.scene.particle_count(),
            self.file.scene.spring_count(),
            self.file.scene.collider_count(),
            self.file.integrator.map_or("none", |s| s.name())
        )
    }
}

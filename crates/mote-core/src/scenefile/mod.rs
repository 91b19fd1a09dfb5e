//! Scenes as TOML files: the one loader that Rust, Python (`mote.Scene.from_toml`) and the
//! `mote run` command share. `docs/scenes.md` is the reference of every table and key.
//!
//! A file holds bodies of particles (`[[particles]]` listed one by one, `[[cloth]]` grids,
//! `[[chain]]`s, `[[block]]`s, `[[mesh]]`es from OBJ files), springs between any particles
//! (`[[springs]]`), pins by index or region (`[[pin]]`), gravity and drag (`[scene]`),
//! colliders (`[[collider]]`), and how to run it (`[integrator]`, `[run]`, `[output]`).
//! Particles are numbered in the order their bodies appear in the file. Every key is
//! checked: an unknown key, a wrong type or a bad value is a [`SceneFileError::Invalid`]
//! naming the file, the line and the key.
//!
//! ```
//! use mote_core::scenefile::SceneFile;
//! # fn main() -> Result<(), mote_core::SceneFileError> {
//! let file = SceneFile::parse(
//!     r#"
//! [scene]
//! gravity = [0.0, -9.8, 0.0]
//!
//! [[chain]]
//! count = 11
//! spacing = 0.1
//! mass = 0.01
//! stiffness = 1e4
//!
//! [integrator]
//! name = "backward_euler"
//!
//! [run]
//! dt = 0.01
//! duration = 1.0
//! "#,
//!     "chain.toml",
//!     std::path::Path::new("."),
//! )?;
//! assert_eq!((file.scene.particle_count(), file.scene.spring_count()), (11, 10));
//! assert!(file.scene.is_pinned(0)); // a chain hangs from its first particle
//! let mut sim = file.simulation();
//! sim.advance(file.run.dt.unwrap(), 10).unwrap();
//!
//! let bad = SceneFile::parse("[[chain]]\ncount = 3\nspasing = 0.1\n", "bad.toml", ".".as_ref());
//! assert!(bad.unwrap_err().to_string().starts_with("bad.toml:3:1: chain[0].spasing: unknown field"));
//! # Ok(()) }
//! ```

mod build;
mod raw;
mod write;

use std::ops::Range;
use std::path::Path;

pub use crate::error::SceneFileError;
use crate::integrate::IntegratorSpec;
use crate::math::Real;
use crate::scene::Scene;
use crate::simulation::Simulation;

/// A scene file, read: the scene and how to run it.
#[derive(Debug, Clone)]
pub struct SceneFile {
    /// The scene.
    pub scene: Scene,
    /// The integrator of `[integrator]`, if the file names one.
    pub integrator: Option<IntegratorSpec>,
    /// `[run]`.
    pub run: RunSettings,
    /// `[output]`.
    pub output: OutputSettings,
}

/// How long and how finely to run (`[run]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    /// The step \[s\] (for an adaptive method, the output interval).
    pub dt: Option<Real>,
    /// The simulated time \[s\].
    pub duration: Option<Real>,
    /// Record every this many steps (default 1).
    pub record_every: usize,
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings {
            dt: None,
            duration: None,
            record_every: 1,
        }
    }
}

/// The trajectory's file format (`[output] format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputFormat {
    /// HDF5 for large runs, `.npz` for small ones (the runner's choice).
    #[default]
    Auto,
    /// HDF5, streamed frame by frame.
    Hdf5,
    /// numpy's `.npz`, written at the end.
    Npz,
}

impl OutputFormat {
    /// Its name in a file: `"auto"`, `"hdf5"`, `"npz"`.
    pub fn name(self) -> &'static str {
        match self {
            OutputFormat::Auto => "auto",
            OutputFormat::Hdf5 => "hdf5",
            OutputFormat::Npz => "npz",
        }
    }
}

/// What a run writes besides its trajectory (`[output]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OutputSettings {
    /// The trajectory's format.
    pub format: OutputFormat,
    /// Also a VTK `.vtu` sequence with a `.pvd` (ParaView).
    pub vtk: bool,
    /// Also a PLY sequence (Blender).
    pub ply: bool,
    /// Also pictures: a PNG of chosen frames and an animation.
    pub render: bool,
}

impl SceneFile {
    /// Reads the scene file at `path`; paths in it (OBJ meshes) are relative to its folder.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, SceneFileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| SceneFileError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        SceneFile::parse(&text, &path.display().to_string(), base)
    }

    /// Parses a scene file's text; `name` names it in errors, and paths in it are relative
    /// to `base`.
    pub fn parse(text: &str, name: &str, base: &Path) -> Result<Self, SceneFileError> {
        let source = Source { name, text };
        let deserializer = toml::Deserializer::parse(text).map_err(|e| source.toml(e, ""))?;
        let raw: raw::RawFile = serde_path_to_error::deserialize(deserializer).map_err(|e| {
            let key = e.path().to_string();
            source.toml(e.into_inner(), &key)
        })?;
        build::file(&source, raw, base)
    }

    /// The file's text: the scene with every particle and spring listed, and the settings.
    pub fn to_toml(&self) -> Result<String, SceneFileError> {
        write::file(self)
    }

    /// Writes [`SceneFile::to_toml`] to `path`.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), SceneFileError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_toml()?).map_err(|e| SceneFileError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// A simulation of the scene with the file's integrator (backward Euler with its default
    /// options if it names none).
    pub fn simulation(&self) -> Simulation {
        let spec = self.integrator.unwrap_or(IntegratorSpec::BackwardEuler(
            crate::integrate::NewtonOptions::default(),
        ));
        Simulation::with_boxed(self.scene.clone(), spec.build())
    }
}

/// A scene alone as a file's text (no `[integrator]` or `[run]`): every particle and spring
/// listed, the colliders with their shapes' arguments. Read back, it gives the same scene,
/// bit for bit. A scene with a user [`crate::Force`] cannot be written.
pub fn to_toml(scene: &Scene) -> Result<String, SceneFileError> {
    write::file(&SceneFile {
        scene: scene.clone(),
        integrator: None,
        run: RunSettings::default(),
        output: OutputSettings::default(),
    })
}

/// The `[[collider]]` table a file holds for `collider`: its shape's name and arguments,
/// `position`, `rotation` (axis times angle), its motion if it moves, and its `material`.
///
/// ```
/// use mote_core::{Collider, Shape, Vec3};
/// let ball = Collider::new(Shape::sphere(0.5).unwrap()).at(Vec3::new(0.0, 1.0, 0.0));
/// let table = mote_core::scenefile::collider_table(&ball);
/// assert_eq!(table["shape"].as_str(), Some("sphere"));
/// assert_eq!(table["radius"].as_float(), Some(0.5));
/// ```
pub fn collider_table(collider: &crate::collision::Collider) -> toml::Table {
    write::collider(collider)
}

/// The text being read, to turn byte offsets into lines.
pub(crate) struct Source<'a> {
    name: &'a str,
    text: &'a str,
}

impl Source<'_> {
    /// An error at byte range `span`, about `key`.
    fn at(&self, span: Range<usize>, key: &str, reason: impl Into<String>) -> SceneFileError {
        let start = span.start.min(self.text.len());
        let before = &self.text[..start];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        SceneFileError::Invalid {
            path: self.name.to_string(),
            line,
            column,
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    fn toml(&self, e: toml::de::Error, key: &str) -> SceneFileError {
        // A `Spanned` table shows in the path as a private field of its own.
        let key = key.replace(".$__serde_spanned_private_value", "");
        let key = if key == "." { "" } else { key.as_str() };
        self.at(e.span().unwrap_or(0..0), key, e.message().trim())
    }
}

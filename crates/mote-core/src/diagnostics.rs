//! Diagnostics on demand: the energy and the momentum of a state.

use crate::forces::spring;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;

/// The mechanical energy of a state \[J\], by kind.
///
/// Kinetic and gravitational energy count free particles only (pinned particles are driven,
/// not dynamic); the spring energy counts every spring. With dampers, drag or user forces the
/// total decreases by the energy they dissipate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// `sum 1/2 m |v|^2` \[J\].
    pub kinetic: Real,
    /// `-sum m g . x` \[J\] (zero at the origin).
    pub gravitational: Real,
    /// `sum k/(2l) (|d| - l)^2` \[J\].
    pub spring: Real,
}

impl Energy {
    /// Kinetic + gravitational + spring energy \[J\].
    pub fn total(&self) -> Real {
        self.kinetic + self.gravitational + self.spring
    }

    /// Kinetic + spring + |gravitational| \[J\]: the size of the energy, unchanged when
    /// gravitational energy turns into kinetic.
    pub fn scale(&self) -> Real {
        self.kinetic + self.spring + self.gravitational.abs()
    }
}

/// The energy of `state` in `scene` (see [`Energy`]).
///
/// ```
/// use mote_core::{Particle, Scene, Vec3, diagnostics};
/// let mut scene = Scene::new();
/// scene.add_particle(Particle::new(Vec3::zeros()).with_mass(2.0).with_velocity(Vec3::x()))?;
/// assert_eq!(diagnostics::energy(&scene, &scene.initial_state()).kinetic, 1.0);
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn energy(scene: &Scene, state: &State) -> Energy {
    let (x, v) = (state.positions(), state.velocities());
    let g = scene.gravity();
    let mut e = Energy::default();
    for i in 0..x.len() {
        if scene.inverse_masses()[i] > 0.0 {
            let m = scene.masses()[i];
            e.kinetic += 0.5 * m * v[i].norm_squared();
            e.gravitational -= m * g.dot(&x[i]);
        }
    }
    for link in scene.links() {
        e.spring += spring::potential(link, (x[link.a()] - x[link.b()]).norm());
    }
    e
}

/// Total linear momentum `sum m v` of the free particles of `scene` in `state` [kg m/s].
pub fn momentum(scene: &Scene, state: &State) -> Vec3 {
    state
        .velocities()
        .iter()
        .zip(scene.masses().iter().zip(scene.inverse_masses()))
        .filter(|(_, (_, w))| **w > 0.0)
        .map(|(v, (m, _))| v * *m)
        .sum()
}

//! Forces: gravity, linear drag, springs with dampers, and general user forces.
//!
//! Each kind is evaluated only when the scene has it: a scene without springs runs no spring
//! loop, a scene without drag no drag term.

pub(crate) mod spring;

use std::fmt;

use crate::error::ForceError;
use crate::math::{Mat3, Real, Vec3};
use crate::scene::Scene;

/// Which particles a [`Force`] couples; this fixes the sparsity of its Jacobian.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Coupling {
    /// The force on particle `i` depends only on particle `i` (a field: wind, buoyancy, …).
    #[default]
    PerParticle,
    /// The force couples every pair of the listed particles (and acts on no other).
    Dense(Vec<usize>),
}

/// A general force, for what the built-in forces do not cover.
///
/// `add_forces` adds the force \[N\] at time `t` \[s\], positions `x` \[m\] and velocities `v` [m/s]
/// into `f` (one entry per particle). An error it returns stops the step and is handed back
/// unchanged in [`crate::StepError::Force`].
///
/// Implicit integrators need the force's Jacobian. A force may give it analytically in
/// [`Force::add_jacobian`]; otherwise they take a forward finite-difference Jacobian
/// (step `sqrt(eps) max(1, |x|)`) over the particles [`Force::coupling`] declares: 6 extra
/// evaluations for a per-particle force, `6 n` for a force densely coupling `n` particles.
/// The Jacobian only steers Newton's iteration; the residual, and so the converged step, uses
/// `add_forces` itself. Its symmetric part is what enters the (symmetric) Newton matrix.
///
/// ```
/// use mote_core::{Coupling, Force, ForceError, Real, Vec3};
///
/// /// A constant wind pushing every particle along +x.
/// #[derive(Debug)]
/// struct Wind(Real);
///
/// impl Force for Wind {
///     fn add_forces(&self, _t: Real, _x: &[Vec3], _v: &[Vec3], f: &mut [Vec3])
///         -> Result<(), ForceError> {
///         for fi in f.iter_mut() {
///             fi.x += self.0;
///         }
///         Ok(())
///     }
/// }
/// assert_eq!(Wind(1.0).coupling(), Coupling::PerParticle);
/// ```
pub trait Force: Send + Sync + fmt::Debug {
    /// Adds the force \[N\] at `(t, x, v)` into `f`.
    fn add_forces(&self, t: Real, x: &[Vec3], v: &[Vec3], f: &mut [Vec3])
    -> Result<(), ForceError>;

    /// The particles this force couples (default: each particle only with itself).
    fn coupling(&self) -> Coupling {
        Coupling::PerParticle
    }

    /// Adds the analytic Jacobian blocks `df_i/dx_j` [N/m] and `df_i/dv_j` [N s/m] through
    /// [`Jacobian::add`], for pairs `(i, j)` within [`Force::coupling`]. Return `None` (the
    /// default) to have implicit integrators use finite differences instead.
    fn add_jacobian(
        &self,
        _t: Real,
        _x: &[Vec3],
        _v: &[Vec3],
        _jacobian: &mut Jacobian<'_>,
    ) -> Option<Result<(), ForceError>> {
        None
    }
}

/// Collects the Jacobian blocks of a [`Force`].
#[derive(Debug)]
pub struct Jacobian<'a> {
    pub(crate) blocks: &'a mut Vec<JacobianBlock>,
}

/// One block pair of a force Jacobian: `df_i/dx_j` and `df_i/dv_j`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JacobianBlock {
    pub i: usize,
    pub j: usize,
    pub dfdx: Mat3,
    pub dfdv: Mat3,
}

impl Jacobian<'_> {
    /// Adds `df_i/dx_j` [N/m] and `df_i/dv_j` [N s/m] to the Jacobian.
    pub fn add(&mut self, i: usize, j: usize, dfdx: Mat3, dfdv: Mat3) {
        self.blocks.push(JacobianBlock { i, j, dfdx, dfdv });
    }
}

/// A user force failed: its index and its error.
pub(crate) type UserForceFailure = (usize, ForceError);

/// Sets `f` to the external and drag forces: `m g - c_air v` (no springs, no user forces).
#[inline]
pub(crate) fn set_external(scene: &Scene, v: &[Vec3], f: &mut [Vec3]) {
    let g = scene.gravity();
    let drag = scene.drag();
    let m = scene.masses();
    if drag > 0.0 {
        for ((fi, &mi), vi) in f.iter_mut().zip(m).zip(v) {
            *fi = g * mi - vi * drag;
        }
    } else {
        for (fi, &mi) in f.iter_mut().zip(m) {
            *fi = g * mi;
        }
    }
}

/// Adds the spring and damper forces at `(x, v)` into `f`.
#[inline]
pub(crate) fn add_springs(scene: &Scene, x: &[Vec3], v: &[Vec3], f: &mut [Vec3]) {
    for link in scene.links() {
        let (a, b) = (link.a, link.b);
        if let Some(s) = spring::eval(link, &x[a], &x[b]) {
            let mut fa = s.f_elastic;
            if link.c > 0.0 {
                fa += spring::damper_force(link, &s.u, &(v[a] - v[b]));
            }
            f[a] += fa;
            f[b] -= fa;
        }
    }
}

/// Adds every user force at `(t, x, v)` into `f`.
#[inline]
pub(crate) fn add_user(
    scene: &Scene,
    t: Real,
    x: &[Vec3],
    v: &[Vec3],
    f: &mut [Vec3],
) -> Result<(), UserForceFailure> {
    for (index, force) in scene.forces().iter().enumerate() {
        force.add_forces(t, x, v, f).map_err(|e| (index, e))?;
    }
    Ok(())
}

/// Sets `f` to the total force \[N\] at `(t, x, v)`.
pub(crate) fn total(
    scene: &Scene,
    t: Real,
    x: &[Vec3],
    v: &[Vec3],
    f: &mut [Vec3],
) -> Result<(), UserForceFailure> {
    set_external(scene, v, f);
    if scene.spring_count() > 0 {
        add_springs(scene, x, v, f);
    }
    if scene.force_count() > 0 {
        add_user(scene, t, x, v, f)?;
    }
    Ok(())
}

//! Force kernels: the spring and damper along it (force, potential, stiffness blocks), and
//! the [`Force`] trait for general user forces with their Jacobians (analytic, or by finite
//! differences). Nothing here knows a scene: the sums over a scene's forces are the
//! integrators' (`integrate::forces`).

#[cfg(feature = "implicit")]
pub(crate) mod jacobian;
pub(crate) mod spring;

use std::fmt;

use crate::error::ForceError;
use crate::math::{Mat3, Real, Vec3};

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
#[cfg_attr(not(feature = "implicit"), allow(dead_code))]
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

//! The stopping rule: the residual per free particle in velocity units against the relative
//! tolerance and the round-off floor (see [`NewtonOptions`](super::NewtonOptions)).

use crate::math::{EPS, Real, Vec3};

use super::{NewtonSolver, StepProblem};

/// Round-off allowance of the stopping rule, in units of `eps` times the size of the terms.
pub(super) const ROUNDOFF_ULPS: Real = 64.0;

impl NewtonSolver {
    /// Residual `r_i = m_i (w_i - v_i) - h f_i` of free particle `i` at the current iterate.
    #[inline]
    pub(super) fn residual(&self, p: &StepProblem<'_>, i: usize) -> Vec3 {
        (self.w[i] - p.v[i]) * p.scene.masses()[i] - self.f[i] * p.h
    }

    /// `max_i |r_i| / m_i` over free particles [m/s].
    pub(super) fn residual_norm(&self, p: &StepProblem<'_>) -> Real {
        self.blocks
            .free_particles
            .iter()
            .map(|&i| self.residual(p, i).norm() / p.scene.masses()[i])
            .fold(0.0, Real::max)
    }

    /// The stopping rule (see [`NewtonOptions`](super::NewtonOptions)): every free particle's
    /// residual within `threshold` [m/s] plus its round-off floor.
    pub(super) fn converged(&self, p: &StepProblem<'_>, threshold: Real) -> bool {
        self.blocks.free_particles.iter().all(|&i| {
            let m = p.scene.masses()[i];
            self.residual(p, i).norm() <= threshold * m + ROUNDOFF_ULPS * EPS * self.scale[i]
        })
    }

    /// Whether the fraction `alpha` of the correction in `rhs` is at round-off relative to the
    /// current iterate `w`: then no further iteration can change it.
    pub(super) fn stalled(&self, alpha: Real) -> bool {
        let correction = self.rhs.iter().fold(0.0, |m: Real, c| m.max(c.abs()));
        alpha * correction <= ROUNDOFF_ULPS * EPS * max_norm(&self.w)
    }
}

/// The largest component of any entry of `w`.
fn max_norm(w: &[Vec3]) -> Real {
    w.iter().fold(0.0, |m, wi| m.max(wi.amax()))
}

//! The stopping rule: the residual per free particle in velocity units against the relative
//! tolerance and the round-off floor (see [`NewtonOptions`](super::NewtonOptions)).

use crate::math::{EPS, Real, Vec3};

use crate::scene::Scene;

use super::{NewtonSolver, StepProblem};

/// Round-off allowance of the stopping rule, in units of `eps` times the size of the terms.
pub(super) const ROUNDOFF_ULPS: Real = 64.0;

/// The stopping rule on the correction: the observed contraction rate of Newton's
/// corrections bounds the error left after the last one (see
/// [`NewtonOptions`](super::NewtonOptions)).
#[derive(Debug, Clone, Copy)]
pub(super) struct Contraction {
    /// The position error a step may keep \[m\].
    bound: Real,
    /// The last full correction's size \[m\], if the last iteration took one.
    last: Option<Real>,
}

impl Contraction {
    pub fn new(bound: Real) -> Self {
        Contraction { bound, last: None }
    }

    /// The position error a step may keep \[m\].
    pub fn bound(&self) -> Real {
        self.bound
    }

    /// Records a correction of size `correction` \[m\] (`full`: the whole Newton step was
    /// taken) and tells whether the error it leaves, `rho/(1 - rho) correction` with
    /// `rho = correction / last`, is within the bound.
    pub fn converged(&mut self, correction: Real, full: bool) -> bool {
        let last = std::mem::replace(&mut self.last, full.then_some(correction));
        match last {
            Some(last) if full && correction < last => {
                let rho = correction / last;
                rho / (1.0 - rho) * correction <= self.bound
            }
            _ => false,
        }
    }
}

/// The length scale of the stopping rule: the smallest rest length of `scene`'s springs, or
/// 1 m without springs \[m\].
pub(super) fn length_scale(scene: &Scene) -> Real {
    scene
        .links()
        .iter()
        .map(|l| l.l)
        .reduce(Real::min)
        .unwrap_or(1.0)
}

impl NewtonSolver {
    /// The largest entry of the correction in `rhs` [m/s].
    pub(super) fn correction_norm(&self) -> Real {
        self.rhs.iter().fold(0.0, |m: Real, c| m.max(c.abs()))
    }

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
            .map(|&i| (self.residual(p, i) / p.scene.masses()[i]).norm())
            .fold(0.0, Real::max)
    }

    /// The stopping rule (see [`NewtonOptions`](super::NewtonOptions)): every free particle's
    /// residual within `threshold` [m/s] plus its round-off floor.
    pub(super) fn converged(&self, p: &StepProblem<'_>, threshold: Real) -> bool {
        self.blocks.free_particles.iter().all(|&i| {
            let m = p.scene.masses()[i];
            // Divided by the mass before the norm, which for a mass of 1e-200 kg would
            // underflow the square of the residual.
            (self.residual(p, i) / m).norm() <= threshold + ROUNDOFF_ULPS * EPS * self.scale[i] / m
        })
    }

    /// Whether the fraction `alpha` of the correction in `rhs` is at round-off relative to the
    /// current iterate `w`: then no further iteration can change it.
    pub(super) fn stalled(&self, alpha: Real) -> bool {
        alpha * self.correction_norm() <= ROUNDOFF_ULPS * EPS * max_norm(&self.w)
    }
}

/// The largest component of any entry of `w`.
fn max_norm(w: &[Vec3]) -> Real {
    w.iter().fold(0.0, |m, wi| m.max(wi.amax()))
}

#[cfg(test)]
mod tests {
    /// Corrections that shrink by 10 each iteration (rho = 0.1) leave `0.1/0.9` of the last:
    /// 1e-3 after 1e-2 leaves 1.1e-4, within a bound of 2e-4 and not within 1e-4. A damped
    /// correction, or one that grew, tells nothing, and neither does the first.
    #[test]
    fn the_contraction_rule_bounds_the_remaining_error() {
        let stops = |bound: Real, history: &[(Real, bool)]| {
            let mut rule = Contraction::new(bound);
            history
                .iter()
                .map(|&(c, full)| rule.converged(c, full))
                .collect::<Vec<_>>()
        };
        assert_eq!(stops(2e-4, &[(1e-2, true), (1e-3, true)]), [false, true]);
        assert_eq!(stops(1e-4, &[(1e-2, true), (1e-3, true)]), [false, false]);
        assert_eq!(stops(1.0, &[(1e-9, true)]), [false]);
        assert_eq!(stops(2e-4, &[(1e-2, false), (1e-3, true)]), [false, false]);
        assert_eq!(stops(2e-4, &[(1e-2, true), (1e-3, false)]), [false, false]);
        assert_eq!(stops(1.0, &[(1e-3, true), (1e-2, true)]), [false, false]);
    }

    use super::super::{NewtonOptions, NewtonSolver, StepProblem};
    use super::*;
    use crate::scene::{Particle, Scene, Spring};

    /// A bob hanging at rest at its static equilibrium on a stiff spring (k = 1e9 N, l = 1 m),
    /// 1e6 m from the origin: the residual there is the rounding of the strain alone, which
    /// the round-off floor accepts with no relative tolerance at all; 1 mm/s away from rest
    /// the residual is far above the floor.
    #[test]
    fn the_round_off_floor_accepts_rounding_and_nothing_more() {
        let (k, l, m, g) = (1e9, 1.0, 1.0, 9.8);
        let top = Vec3::new(1e6, 1e6, 0.0);
        let stretch = m * g * l / k;
        let mut scene = Scene::new();
        scene.set_gravity(Vec3::new(0.0, -g, 0.0)).unwrap();
        scene.add_particle(Particle::new(top).pinned()).unwrap();
        let bob = top - Vec3::y() * (l + stretch);
        scene.add_particle(Particle::new(bob).with_mass(m)).unwrap();
        scene
            .add_spring(Spring::new(0, 1, k).with_rest_length(l))
            .unwrap();
        let state = scene.initial_state();
        let problem = StepProblem {
            scene: &scene,
            x: state.positions(),
            v: state.velocities(),
            h: 1.0 / 60.0,
            t: 0.0,
            dt: 1.0 / 60.0,
            step: 1,
        };
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        solver.evaluate(&problem, false).unwrap();
        solver.accept_trial();
        assert!(
            solver.residual_norm(&problem) > 0.0,
            "rounding leaves a residual"
        );
        assert!(solver.converged(&problem, 0.0));
        solver.w[1] = Vec3::new(0.0, 1e-3, 0.0);
        solver.evaluate(&problem, false).unwrap();
        solver.accept_trial();
        assert!(!solver.converged(&problem, 0.0));
    }
}

//! The line search: backtracking (Armijo) on the incremental potential `E`, from the full
//! step, or where the projected matrix gave the direction from the minimiser of the full
//! quadratic model along it.

use crate::error::{ForceFault, StepError};
use crate::math::{EPS, Real};
use crate::stats::StepStats;

use super::merit::Merit;
use super::newton_cg::{dot, newton_operator};
use super::stopping::ROUNDOFF_ULPS;
use super::{NewtonSolver, StepProblem};

/// Armijo's sufficient-decrease constant.
pub(super) const ARMIJO: Real = 1e-4;
/// Largest multiple of a projected Newton step the line search starts from (its choice is
/// measured in `benches/README.md`).
const MAX_EXTRAPOLATION: Real = 16.0;
/// Step-length halvings before the line search gives up and takes the last trial.
const MAX_BACKTRACKS: usize = 30;

impl NewtonSolver {
    /// The fraction `alpha` of the correction in `rhs` to take, leaving the trial iterate
    /// `w + alpha s` evaluated (its merit in `merit`).
    pub(super) fn line_search(
        &mut self,
        p: &StepProblem<'_>,
        merit: &mut Merit,
        stats: &mut StepStats,
    ) -> Result<Real, StepError> {
        let opts = self.options;
        // Directional derivative of E along the correction: r . dw.
        let slope = -dot(&self.gradient, &self.rhs);
        // A decrease below the merit's own rounding cannot be seen: then the merit cannot
        // judge the step and the full Newton step is taken (the residual decides).
        let visible = slope < -ROUNDOFF_ULPS * EPS * merit.magnitude;
        let mut alpha = 1.0;
        if self.projected && opts.line_search && visible {
            // Where the projected matrix gave the direction, start at the minimiser of the
            // full quadratic model along it (or at the cap where its curvature is
            // negative): the projection overstates the curvature of compressed springs.
            let dampers = self.has_dampers.then_some(self.w.as_slice());
            let [.., q] = &mut self.pcg;
            newton_operator(&self.full, p.scene, &self.y, dampers, p.h, &self.rhs, q);
            let curvature = dot(&self.rhs, q);
            alpha = if curvature > 0.0 {
                (-slope / curvature).clamp(1.0, MAX_EXTRAPOLATION)
            } else {
                MAX_EXTRAPOLATION
            };
        }
        let mut backtracks = 0;
        loop {
            self.set_trial(alpha);
            let trial = self.evaluate(p, true);
            stats.force_evaluations += 1;
            let search = opts.line_search && visible && backtracks < MAX_BACKTRACKS;
            match trial {
                Ok(trial) => {
                    let decrease = self.decrease(merit, &trial, p.h);
                    let slack = ROUNDOFF_ULPS * EPS * (merit.magnitude + trial.magnitude);
                    if !search || decrease <= ARMIJO * alpha * slope + slack {
                        *merit = trial;
                        return Ok(alpha);
                    }
                }
                // A trial too long for the forces to stay finite is a reason to backtrack;
                // a user force's own error is not (it goes back to the caller unchanged).
                Err(e) if !search || !non_finite(&e) => return Err(e),
                Err(_) => {}
            }
            alpha *= 0.5;
            backtracks += 1;
            stats.line_search_backtracks += 1;
        }
    }
}

/// Whether `e` says the forces of a trial were not finite (the state's, or a user force's).
fn non_finite(e: &StepError) -> bool {
    match e {
        StepError::Diverged { .. } => true,
        StepError::Force { source, .. } => matches!(
            source.downcast_ref::<ForceFault>(),
            Some(ForceFault::NonFiniteForce { .. })
        ),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{NewtonOptions, NewtonSolver, StepProblem};
    use super::*;
    use crate::math::Vec3;
    use crate::scene::{Particle, Scene};

    /// One free particle of mass 2 kg and nothing else: `E(w) = m/2 |w - v|^2`, a quadratic
    /// whose Newton step from `w = v + 1 m/s` is exactly `-1 m/s`. Returns the step fraction
    /// the line search takes along `scale` times that step, and its backtracks.
    fn search(scale: Real) -> (Real, u64) {
        let mut scene = Scene::new();
        scene
            .add_particle(Particle::new(Vec3::zeros()).with_mass(2.0))
            .unwrap();
        let (x, v) = (vec![Vec3::zeros()], vec![Vec3::zeros()]);
        let problem = StepProblem {
            scene: &scene,
            x: &x,
            v: &v,
            h: 0.1,
            t: 0.0,
            dt: 0.1,
            step: 1,
        };
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        solver.w[0] = Vec3::x();
        let mut merit = solver.evaluate(&problem, false).unwrap();
        solver.accept_trial();
        // gradient = -r = -m (w - v); the correction is `scale` Newton steps.
        solver.gradient.copy_from_slice(&[-2.0, 0.0, 0.0]);
        solver.rhs.copy_from_slice(&[-scale, 0.0, 0.0]);
        let mut stats = StepStats::default();
        let alpha = solver
            .line_search(&problem, &mut merit, &mut stats)
            .unwrap();
        (alpha, stats.line_search_backtracks)
    }

    /// On a 1-D quadratic the Newton step is taken whole; three times it overshoots to
    /// `E = 4 E0` and is halved once, to `E = E0/4`, which Armijo accepts (exact in binary).
    #[test]
    fn line_search_on_a_quadratic() {
        assert_eq!(search(1.0), (1.0, 0));
        assert_eq!(search(3.0), (0.5, 1));
    }
}

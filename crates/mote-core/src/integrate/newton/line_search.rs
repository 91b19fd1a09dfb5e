//! The line search: backtracking (Armijo) on the incremental potential `E`, from the full
//! step, or where the projected matrix gave the direction from the minimiser of the full
//! quadratic model along it.

use crate::error::StepError;
use crate::math::{EPS, Real};
use crate::stats::StepStats;

use super::merit::Merit;
use super::newton_cg::{dot, newton_operator};
use super::stopping::ROUNDOFF_ULPS;
use super::{NewtonSolver, StepProblem};

/// Armijo's sufficient-decrease constant.
const ARMIJO: Real = 1e-4;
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
                Err(e) if !search => return Err(e),
                Err(_) => {}
            }
            alpha *= 0.5;
            backtracks += 1;
            stats.line_search_backtracks += 1;
        }
    }
}

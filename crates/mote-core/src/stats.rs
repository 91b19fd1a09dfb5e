//! The work counters of a step: what each step did and how long it took.

use std::ops::AddAssign;
use std::time::Duration;

use crate::math::Real;

/// The work one step (or several, added up) did.
///
/// These counters prove that a scene does only the work it needs: an explicit method reports
/// no Jacobian assemblies, backward Euler on a spring-free scene no factorisations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStats {
    /// Steps counted in these statistics.
    pub steps: u64,
    /// Internal steps an adaptive method accepted (0 for fixed-step methods).
    pub accepted_steps: u64,
    /// Internal steps an adaptive method rejected and retried smaller (its error estimate
    /// above the tolerance).
    pub rejected_steps: u64,
    /// The largest error estimate of the internal steps an adaptive method accepted, in
    /// units of its tolerance (the weighted RMS of [`crate::Tolerance`]: at most 1 under error
    /// control; with fixed steps, the estimate of the step taken). `None` for fixed-step
    /// methods.
    pub local_error: Option<Real>,
    /// Evaluations of the total force.
    pub force_evaluations: u64,
    /// Assemblies of the Newton matrix `M - h df/dv - h^2 df/dx`.
    pub jacobian_assemblies: u64,
    /// Sparse Cholesky numeric factorisations.
    pub factorizations: u64,
    /// Factorisations of the exact Newton matrix that failed (indefinite) and were redone with
    /// the positive-semidefinite projection of the spring blocks.
    pub projection_fallbacks: u64,
    /// Iterations of the iterative linear solver: conjugate gradients, or the truncated
    /// conjugate gradients on an indefinite Newton matrix.
    pub linear_iterations: u64,
    /// Newton iterations (each an assembly and a factorisation of the Newton matrix).
    pub newton_iterations: u64,
    /// Simplified Newton iterations: a residual and a solve with a factor already made, as
    /// TR-BDF2's and KenCarp4's stages, and backward Euler's steps, try first.
    pub simplified_iterations: u64,
    /// Step-length halvings of the line search.
    pub line_search_backtracks: u64,
    /// Softened problems an implicit step was solved through after Newton's iteration alone
    /// did not converge (continuation in stiffness, see [`crate::NewtonOptions`]); their
    /// iterations are in `newton_iterations`.
    pub continuation_stages: u64,
    /// Measurements of the position error a Newton iterate leaves (each one assembly,
    /// factorisation and solve of the projected matrix, counted in those too): the stopping
    /// rule checks its bound this way, and [`crate::NewtonOptions::estimate_error`] asks for
    /// one after the step.
    pub error_estimates: u64,
    /// Final Newton residual of the last step: the largest velocity error [m/s] (0 for
    /// explicit methods).
    pub residual: Real,
    /// Whether every Newton solve reached its tolerance (true for explicit methods).
    pub converged: bool,
    /// The position error an implicit step left \[m\], measured on request
    /// ([`crate::NewtonOptions::estimate_error`]); the largest over the steps added up.
    ///
    /// It is `dt |dw|_inf` for one Newton correction `dw` of the projected (positive
    /// definite) system at the returned velocities, `A dw = -r` with
    /// `A = M - h df/dv - h^2 K` (each spring block projected to positive semidefinite):
    /// the distance the solve's answer still is from the step's solution, to first order.
    /// `None` for explicit methods and when not asked for.
    pub error_estimate: Option<Real>,
    /// Time-of-impact queries of the collision pass: one per particle, collider and cast
    /// (0 in a scene without colliders).
    pub time_of_impact_queries: u64,
    /// Impacts a collider responded to (the particle was approaching the surface).
    pub contacts: u64,
    /// Pieces of particle motion after a hit: one per hit handled.
    pub collision_substeps: u64,
    /// Particles projected out of a collider they were inside.
    pub push_outs: u64,
    /// Time spent assembling Newton matrices.
    pub assembly_time: Duration,
    /// Time spent in numeric factorisations.
    pub factorization_time: Duration,
    /// Time spent in linear solves (triangular solves or conjugate gradients).
    pub solve_time: Duration,
    /// Time spent in the collision pass.
    pub collision_time: Duration,
}

impl StepStats {
    /// Statistics of one explicit step with `force_evaluations` evaluations.
    pub(crate) fn explicit(force_evaluations: u64) -> Self {
        StepStats {
            steps: 1,
            force_evaluations,
            converged: true,
            ..Default::default()
        }
    }
}

impl AddAssign for StepStats {
    /// Adds up counters and times; the residual becomes the later step's, `converged` the
    /// conjunction of the two sides' verdicts, where a side that took no step (`steps` 0: a
    /// collision pass's work, or a simplified solve that gave up) has none.
    fn add_assign(&mut self, o: StepStats) {
        let converged = match (self.steps, o.steps) {
            (0, _) => o.converged,
            (_, 0) => self.converged,
            _ => self.converged && o.converged,
        };
        self.steps += o.steps;
        self.accepted_steps += o.accepted_steps;
        self.rejected_steps += o.rejected_steps;
        self.force_evaluations += o.force_evaluations;
        self.jacobian_assemblies += o.jacobian_assemblies;
        self.factorizations += o.factorizations;
        self.projection_fallbacks += o.projection_fallbacks;
        self.linear_iterations += o.linear_iterations;
        self.newton_iterations += o.newton_iterations;
        self.simplified_iterations += o.simplified_iterations;
        self.line_search_backtracks += o.line_search_backtracks;
        self.continuation_stages += o.continuation_stages;
        self.error_estimates += o.error_estimates;
        self.time_of_impact_queries += o.time_of_impact_queries;
        self.contacts += o.contacts;
        self.collision_substeps += o.collision_substeps;
        self.push_outs += o.push_outs;
        if o.steps > 0 || self.steps == 0 {
            self.residual = o.residual;
        }
        self.local_error = match (self.local_error, o.local_error) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        self.error_estimate = match (self.error_estimate, o.error_estimate) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        self.converged = converged;
        self.assembly_time += o.assembly_time;
        self.factorization_time += o.factorization_time;
        self.solve_time += o.solve_time;
        self.collision_time += o.collision_time;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step's verdict and residual survive the collision pass's work added to them (a
    /// `StepStats` of no step, which counts contacts and time): before, every implicit step of
    /// a scene with colliders reported itself unconverged with a residual of 0.
    #[test]
    fn work_of_no_step_keeps_the_steps_verdict() {
        let mut step = StepStats {
            steps: 1,
            converged: true,
            residual: 3e-9,
            ..Default::default()
        };
        step += StepStats {
            contacts: 4,
            ..Default::default()
        };
        assert!(step.converged && step.residual == 3e-9 && step.contacts == 4);
        // Two steps: the conjunction, and the later residual.
        step += StepStats {
            steps: 1,
            converged: false,
            residual: 1.0,
            ..Default::default()
        };
        assert!(!step.converged && step.residual == 1.0 && step.steps == 2);
        // Work spent before a step (a simplified solve that gave up) takes the step's.
        let mut spent = StepStats::default();
        spent += StepStats {
            steps: 1,
            converged: true,
            residual: 2e-9,
            ..Default::default()
        };
        assert!(spent.converged && spent.residual == 2e-9);
    }
}

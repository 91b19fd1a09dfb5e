//! Simplified Newton: the iteration of the stiff codes (Radau5, CVODE), for the stage solves
//! of the ESDIRK methods.
//!
//! An ESDIRK step solves several problems of the same step `gamma h` whose solutions lie
//! close together. There one factorisation serves them all: the projected matrix at the
//! tensions of the lengths at the first stage's start, factorised once per attempt; each
//! iteration is a residual and a solve with it, `w <- w - A^-1 r(w)`, the whole correction.
//! The iteration converges linearly, at a rate `rho` measured from consecutive corrections.
//! It stops when `rho/(1 - rho)` times the last correction, in the weighted RMS norm of the
//! method's error control ([`CorrectionNorm`]), is within its bound, or when the first
//! correction alone is (CVODE's test). It gives up, and the stage is solved by the full
//! Newton iteration from its start:
//! - when the rate shows it cannot converge within [`MAX_ITERATIONS`] (Hairer's test:
//!   `rho^(left - 1)` times that estimate still above the bound) or diverges;
//! - when a correction does not decrease the incremental potential `E` by Armijo's rule.
//!
//! On cloth-8 a TR-BDF2 attempt then takes one factorisation instead of five, and the
//! soft-to-moderate stiffnesses run 3 to 4 times faster (`benches/README.md`).

use crate::error::StepError;
use crate::math::{EPS, Real, Vec3};
use crate::stats::StepStats;

use super::line_search::ARMIJO;
use super::newton_cg::dot;
use super::stopping::ROUNDOFF_ULPS;
use super::{NewtonSolver, StepProblem};

/// The norm a simplified solve stops on: a correction `dw` of the velocities, with the move
/// `dt dw` it makes of the positions, in the weighted RMS of the adaptive methods' error
/// (each component over `atol + rtol |value|` at the problem's start), against `bound`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CorrectionNorm {
    pub rtol: Real,
    /// \[m\]
    pub atol_position: Real,
    /// \[m/s\]
    pub atol_velocity: Real,
    /// The error a solve may leave, in units of the tolerances.
    pub bound: Real,
}

/// The most iterations of one simplified solve (Radau5's `NIT`).
const MAX_ITERATIONS: usize = 7;

/// A contraction rate from which the iteration is taken to diverge.
const DIVERGING: Real = 0.99;

impl NewtonSolver {
    /// Solves `p` from `w = p.v` by simplified Newton with the factor already held for the
    /// same `h`, or with a new one (the projected matrix at the tensions of the lengths at
    /// `p.v`) when `refactor` asks or no valid factor is held: its counts, or `None` where
    /// it gives up (then `w` is undefined) or there is no factor to use (no sparse
    /// Cholesky: conjugate gradients, a dense fill, or a scene without springs). With
    /// [`NewtonOptions::estimate_error`](super::NewtonOptions) it measures the error it
    /// leaves as the full iteration does.
    pub(crate) fn solve_simplified(
        &mut self,
        p: &StepProblem<'_>,
        refactor: bool,
        norm: &CorrectionNorm,
    ) -> Result<Option<StepStats>, StepError> {
        if self.cholesky.is_none() {
            return Ok(None);
        }
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        self.w.copy_from_slice(p.v);
        let mut merit = self.evaluate(p, false)?;
        self.accept_trial();
        stats.force_evaluations += 1;
        if refactor || !self.factored {
            if p.scene.force_count() > 0 {
                self.user_jacobian(p)?;
            }
            self.assemble_at_lengths(p, &mut stats);
            if !self.factorize(true, &mut stats) {
                return Ok(None);
            }
        }
        let r0 = self.residual_norm(p);
        let bound = norm.bound;
        let mut last: Option<Real> = None;
        let mut converged = r0 == 0.0;
        while !converged {
            if !crate::interrupt::keep_going() {
                return Err(StepError::Interrupted {
                    steps: p.step.saturating_sub(1),
                });
            }
            if stats.newton_iterations as usize == MAX_ITERATIONS {
                return Ok(None);
            }
            stats.newton_iterations += 1;
            self.set_gradient(p);
            self.rhs.copy_from_slice(&self.gradient);
            self.solve_factored(&mut stats);
            let stalled = self.stalled(1.0);
            // The correction descends `E` (its matrix is positive definite): a full one that
            // does not decrease it enough heads for another root than a minimum, such as a
            // buckled shape's saddle, and is left to the full iteration's line search.
            let slope = -dot(&self.gradient, &self.rhs);
            self.set_trial(1.0);
            let trial = self.evaluate(p, true)?;
            stats.force_evaluations += 1;
            let slack = ROUNDOFF_ULPS * EPS * (merit.magnitude + trial.magnitude);
            if self.decrease(&merit, &trial, p.h) > ARMIJO * slope + slack {
                return Ok(None);
            }
            merit = trial;
            self.accept_trial();
            let correction = self.weighted_correction(p, norm);
            // Not the residual's round-off floor: at k = 1e12 it allows 3e-3 m/s of a
            // stage's velocity, and the correction measures what the residual cannot.
            converged = stalled;
            match last {
                None => converged |= correction <= bound,
                Some(last) => {
                    let rho = correction / last;
                    let left = (MAX_ITERATIONS - stats.newton_iterations as usize) as i32;
                    if rho >= DIVERGING {
                        return Ok(None);
                    }
                    let remaining = rho / (1.0 - rho) * correction;
                    converged |= remaining <= bound;
                    if !converged && remaining * rho.powi(left - 1) > bound {
                        return Ok(None);
                    }
                }
            }
            last = Some(correction);
        }
        stats.residual = self.residual_norm(p);
        stats.converged = true;
        if self.options.estimate_error {
            stats.error_estimate = Some(self.error_estimate(p, &mut stats)?);
        }
        Ok(Some(stats))
    }

    /// The weighted RMS of the correction in `rhs` (see [`CorrectionNorm`]).
    fn weighted_correction(&self, p: &StepProblem<'_>, norm: &CorrectionNorm) -> Real {
        let mut sum = 0.0;
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let d = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
            for c in 0..3 {
                let sx = norm.atol_position + norm.rtol * p.x[i][c].abs();
                let sv = norm.atol_velocity + norm.rtol * p.v[i][c].abs();
                sum += (p.dt * d[c] / sx).powi(2) + (d[c] / sv).powi(2);
            }
        }
        let n = 6 * self.blocks.free_particles.len();
        if n == 0 {
            0.0
        } else {
            (sum / n as Real).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::NewtonOptions;
    use super::*;

    /// cloth-4 (k = 1e4 N) swinging through one stage-sized step of 2 ms: the simplified
    /// solve converges on its one factorisation, in a few iterations, to within its bound of
    /// the solution Newton reaches at a residual of 1e-13 (the weighted RMS difference is
    /// within twice the bound: the stopping rule estimates the error from the measured rate,
    /// which moves from one iteration to the next).
    #[test]
    fn a_simplified_solve_lands_within_its_bound_of_the_solution() {
        let scene = crate::problems::cloth(4, 1e4).unwrap();
        let x = scene.initial_state().positions().to_vec();
        let v: Vec<Vec3> = x
            .iter()
            .zip(scene.inverse_masses())
            .map(|(x, &w)| {
                let free = Vec3::new(0.1 * x.z, -(3.0 * x.x).sin(), 0.2 * x.z);
                if w > 0.0 { free } else { Vec3::zeros() }
            })
            .collect();
        let h = 2e-3;
        let p = StepProblem {
            scene: &scene,
            x: &x,
            v: &v,
            h,
            t: 0.0,
            dt: h,
            step: 1,
        };
        let norm = CorrectionNorm {
            rtol: 1e-6,
            atol_position: 1e-9,
            atol_velocity: 1e-9,
            bound: 1e-2,
        };
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        let stats = solver.solve_simplified(&p, true, &norm).unwrap();
        let stats = stats.expect("the simplified solve converges");
        println!("{} iterations", stats.newton_iterations);
        assert_eq!(stats.factorizations, 1);
        assert!((2..=MAX_ITERATIONS as u64).contains(&stats.newton_iterations));
        let simplified = solver.velocity().to_vec();
        solver.set_options(NewtonOptions {
            position_tolerance: 0.0,
            tolerance: 1e-13,
            ..Default::default()
        });
        solver.solve(&p).unwrap();
        for (k, &i) in solver.blocks.free_particles.clone().iter().enumerate() {
            let d = simplified[i] - solver.velocity()[i];
            solver.rhs[3 * k..3 * k + 3].copy_from_slice(d.as_slice());
        }
        let difference = solver.weighted_correction(&p, &norm);
        println!("weighted difference {difference:.3e}");
        assert!(difference > 0.0 && difference <= 2.0 * norm.bound);
    }
}

//! Simplified Newton: the iteration of the stiff codes (Radau5, CVODE), for the stage solves
//! of the ESDIRK methods and for backward Euler at small steps.
//!
//! An ESDIRK step solves several problems of the same step `gamma h` whose solutions lie
//! close together. There one factorisation serves them all: the projected matrix at the
//! tensions of the lengths at the first stage's start, factorised once per attempt; each
//! iteration is a residual and a solve with it, `w <- w - A^-1 r(w)`, the whole correction.
//! A backward Euler step starts from the factor its predecessor's error measurement left
//! (the projected matrix at the tensions of the lengths at the positions the step starts
//! from, [`StartFactor::AtPositions`]).
//!
//! The iteration converges linearly, at a rate `rho` measured from consecutive corrections.
//! It stops when `rho/(1 - rho)` times the last correction is within its bound
//! ([`CorrectionNorm`]: the method's weighted error norm for an ESDIRK; backward Euler's
//! position rule, where the last correction must be within it too, then measured), or when
//! the first correction alone is (CVODE's test). It
//! gives up, and the full Newton iteration solves the problem from its start:
//! - when the rate shows it cannot converge within [`MAX_ITERATIONS`] (Hairer's test:
//!   `rho^(left - 1)` times that estimate still above the bound) or diverges;
//! - when a correction does not decrease the incremental potential `E` by Armijo's rule;
//! - for backward Euler, when the measured error exceeds the bound.
//!
//! On cloth-8 a TR-BDF2 attempt then takes one factorisation instead of five, and a backward
//! Euler step of 1 ms one instead of three (`benches/README.md`).

use crate::error::StepError;
use crate::math::{EPS, Real, Vec3};
use crate::stats::StepStats;

use super::direction::Solve;
use super::line_search::ARMIJO;
use super::newton_cg::dot;
use super::stopping::ROUNDOFF_ULPS;
use super::{NewtonSolver, StepProblem};

/// The norm a simplified solve stops on, and its bound.
#[derive(Debug, Clone, Copy)]
pub(crate) enum CorrectionNorm {
    /// A correction `dw` of the velocities, with the move `dt dw` it makes of the positions,
    /// in the weighted RMS of the adaptive methods' error (each component over
    /// `atol + rtol |value|` at the problem's start), against `bound` (in units of the
    /// tolerances).
    Weighted {
        rtol: Real,
        /// \[m\]
        atol_position: Real,
        /// \[m/s\]
        atol_velocity: Real,
        bound: Real,
    },
    /// The position move `dt |dw|_inf` against the options' `position_tolerance` times the
    /// smallest rest length, and the error the solve leaves measured before it is taken
    /// (backward Euler's rule, [`NewtonOptions`](super::NewtonOptions)).
    Position,
}

/// Where a simplified solve's factor comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StartFactor {
    /// The projected matrix at the tensions of the lengths at the first iterate's positions
    /// `x + h w`, factorised now.
    AtGuess,
    /// The factor held, if any (an ESDIRK attempt's later stages).
    Held,
    /// The projected matrix at the tensions of the lengths at the start positions `x`: the
    /// last error measurement's factor where that was made there with the same `h` (a
    /// backward Euler step measures its error at its end, the next one's start), else
    /// factorised now. The same matrix either way, so a resumed run takes the same steps.
    AtPositions,
}

/// What a simplified solve did.
#[derive(Debug)]
pub(crate) enum Simplified {
    /// It converged: its counts.
    Solved(StepStats),
    /// It gave up: the work it spent (no step: `steps` 0), for the full iteration's counts.
    GaveUp(StepStats),
}

impl Simplified {
    /// The counts of a stage or step: this solve's if it converged, else the spent work
    /// added to the full iteration's, `full()`.
    pub(crate) fn or_else(
        self,
        full: impl FnOnce() -> Result<StepStats, StepError>,
    ) -> Result<StepStats, StepError> {
        match self {
            Simplified::Solved(stats) => Ok(stats),
            Simplified::GaveUp(mut spent) => {
                spent += full()?;
                Ok(spent)
            }
        }
    }
}

/// The most iterations of one simplified solve (Radau5's `NIT`).
const MAX_ITERATIONS: usize = 7;

/// The longest pause of factor reuse after kept factors failed, in backward Euler steps.
const MAX_REUSE_PAUSE: u32 = 64;

/// A contraction rate from which the iteration is taken to diverge.
const DIVERGING: Real = 0.99;

impl NewtonSolver {
    /// Solves `p` from `w = guess` by simplified Newton on the factor `factor` says, in
    /// `norm`: [`Simplified::Solved`] with its counts, or [`Simplified::GaveUp`] with the work
    /// it spent (then `w` is undefined); `None` where there is no sparse Cholesky factor to
    /// use (conjugate gradients, a dense fill, or a scene without springs). With
    /// [`NewtonOptions::estimate_error`](super::NewtonOptions) it measures the error it
    /// leaves as the full iteration does.
    pub(crate) fn solve_simplified(
        &mut self,
        p: &StepProblem<'_>,
        guess: &[Vec3],
        factor: StartFactor,
        norm: &CorrectionNorm,
    ) -> Result<Option<Simplified>, StepError> {
        self.check_solver(p)?;
        if self.cholesky.is_none() {
            return Ok(None);
        }
        // (An ESDIRK attempt's later stages go on with its first stage's factor.)
        if factor != StartFactor::Held {
            self.restart_factor();
        }
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        // A backward Euler step (the one caller from the start positions) in a pause of
        // reuse takes no kept factor and measures with a new one.
        self.reuse_paused = factor == StartFactor::AtPositions && self.reuse_pause > 0;
        if self.reuse_paused {
            self.reuse_pause -= 1;
        }
        let solved = self.simplified(p, guess, factor, norm, &mut stats)?;
        if self.stale_start {
            // Kept factors that keep failing are given up for a while, twice as long each
            // time (up to [`MAX_REUSE_PAUSE`] steps): where a factor lasts about one step
            // (cloth-100 at dt = 1 ms), each failed try costs two or three solves and saves
            // nothing.
            self.reuse_backoff = if solved {
                0
            } else {
                (2 * self.reuse_backoff).clamp(1, MAX_REUSE_PAUSE)
            };
            self.reuse_pause = self.reuse_backoff;
        }
        if solved {
            return Ok(Some(Simplified::Solved(stats)));
        }
        // A factor kept from an earlier step that no longer serves: once more on the matrix
        // at this step's start, as without reuse, before the full iteration. (On cloth-100 at
        // dt = 1 ms, going to the full iteration instead cost two more factorisations in every
        // other step, and the run took 1.4 times as long as without reuse.)
        if self.stale_start {
            self.held = None;
            if self.simplified(p, guess, factor, norm, &mut stats)? {
                return Ok(Some(Simplified::Solved(stats)));
            }
        }
        (stats.steps, stats.converged, stats.error_estimate) = (0, false, None);
        Ok(Some(Simplified::GaveUp(stats)))
    }

    /// [`Self::solve_simplified`]'s iteration, its work in `stats`: whether it converged.
    fn simplified(
        &mut self,
        p: &StepProblem<'_>,
        guess: &[Vec3],
        factor: StartFactor,
        norm: &CorrectionNorm,
        stats: &mut StepStats,
    ) -> Result<bool, StepError> {
        self.stale_start = false;
        if factor == StartFactor::AtPositions {
            // A user force's Jacobian depends on the iterate: no matrix of the positions alone.
            if p.scene.force_count() > 0 {
                return Ok(false);
            }
            let held = self.factored && self.measured == Some(p.h) && self.y[..] == p.x[..];
            // Under reuse, any measurement's factor for this `h`: the iteration's rate and
            // the measurement on this step's own matrix judge whether it still serves.
            let reused = self.options.reuse_factor && !self.reuse_paused && self.held == Some(p.h);
            self.factored |= reused;
            self.stale_start = reused && !held;
            if !(held || reused) {
                self.y.copy_from_slice(p.x);
                self.assemble_at_lengths(p, stats);
                if !self.factorize(true, stats) {
                    return Ok(false);
                }
                // A measurement's matrix, at the start: what reuse may keep.
                self.held = Some(p.h);
            }
        }
        self.w.copy_from_slice(guess);
        let mut merit = self.evaluate(p, false)?;
        self.accept_trial();
        stats.force_evaluations += 1;
        if factor == StartFactor::AtGuess || !self.factored {
            if p.scene.force_count() > 0 {
                self.user_jacobian(p)?;
            }
            self.assemble_at_lengths(p, stats);
            if !self.factorize(true, stats) {
                return Ok(false);
            }
        }
        let r0 = self.residual_norm(p);
        let bound = match *norm {
            CorrectionNorm::Weighted { bound, .. } => bound,
            CorrectionNorm::Position => self.options.position_tolerance * self.length_scale,
        };
        let mut last: Option<Real> = None;
        let mut iterations = 0;
        let mut converged = r0 == 0.0;
        while !converged {
            if !crate::interrupt::keep_going() {
                return Err(StepError::Interrupted {
                    steps: p.step.saturating_sub(1),
                });
            }
            if iterations == MAX_ITERATIONS {
                return Ok(false);
            }
            iterations += 1;
            stats.simplified_iterations += 1;
            self.set_gradient(p);
            self.rhs.copy_from_slice(&self.gradient);
            self.solve_factored(Solve::Preconditioner, stats);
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
                return Ok(false);
            }
            merit = trial;
            self.accept_trial();
            let correction = self.correction_size(p, norm);
            // Not the residual's round-off floor: at k = 1e12 it allows 3e-3 m/s of a
            // stage's velocity, and the correction measures what the residual cannot.
            converged = stalled;
            match last {
                None => converged |= correction <= bound,
                Some(last) => {
                    let rho = correction / last;
                    let left = (MAX_ITERATIONS - iterations) as i32;
                    if rho >= DIVERGING {
                        return Ok(false);
                    }
                    let remaining = rho / (1.0 - rho) * correction;
                    // Backward Euler's rule also wants the last correction itself within
                    // the bound: a rate from the first correction, which holds the step's
                    // whole motion, is no guide to the next ones. On cloth-100 at
                    // dt = 1 ms it put the error left at 1.2e-9 m where the measurement
                    // then found 4.0e-8 (the bound 1.0e-8), and every step gave up for
                    // the full iteration (`benches/README.md`, issue 12).
                    let within = correction <= bound || !matches!(norm, CorrectionNorm::Position);
                    converged |= remaining <= bound && within;
                    if !converged && remaining * rho.powi(left - 1) > bound {
                        return Ok(false);
                    }
                }
            }
            last = Some(correction);
        }
        stats.residual = self.residual_norm(p);
        stats.converged = true;
        let measure = matches!(norm, CorrectionNorm::Position) || self.options.estimate_error;
        if measure {
            let on_held = match norm {
                CorrectionNorm::Position => self.error_on_held_factor(p, stats),
                CorrectionNorm::Weighted { .. } => None,
            };
            let error = match on_held {
                Some(error) => error,
                None => self.error_estimate(p, stats)?,
            };
            // (A NaN measurement fails too.)
            let within = error <= bound;
            if matches!(norm, CorrectionNorm::Position) && !within {
                return Ok(false);
            }
            stats.error_estimate = Some(error);
        }
        Ok(true)
    }

    /// The size of the correction in `rhs` in `norm`.
    fn correction_size(&self, p: &StepProblem<'_>, norm: &CorrectionNorm) -> Real {
        let CorrectionNorm::Weighted {
            rtol,
            atol_position,
            atol_velocity,
            ..
        } = *norm
        else {
            return p.dt * self.correction_norm();
        };
        let mut sum = 0.0;
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let d = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
            for c in 0..3 {
                let sx = atol_position + rtol * p.x[i][c].abs();
                let sv = atol_velocity + rtol * p.v[i][c].abs();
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

    /// The error measured by conjugate gradients on the held factor (reuse) against the one
    /// measured with a new factor of the step's own matrix: a soft block's first step from
    /// rest, where the held factor is the start's matrix and the step's is at its end. The
    /// estimate counts the unfinished part of the conjugate gradients in full (`|x| + |z|`),
    /// so it lies at or above the exact correction, within the gradients' tolerance of 1e-1
    /// of it (measured: 1.002 times it).
    #[test]
    fn the_error_on_a_held_factor_is_the_measured_one() {
        let scene = crate::problems::hanging_block(6, 10.0).unwrap();
        let x = scene.initial_state().positions().to_vec();
        let v = vec![Vec3::zeros(); x.len()];
        let h = 1.0 / 60.0;
        let p = StepProblem {
            scene: &scene,
            x: &x,
            v: &v,
            h,
            t: h,
            dt: h,
            step: 1,
        };
        let options = NewtonOptions {
            reuse_factor: true,
            ..Default::default()
        };
        let mut solver = NewtonSolver::new(&scene, options);
        let solved =
            solver.solve_simplified(&p, &v, StartFactor::AtPositions, &CorrectionNorm::Position);
        let Some(Simplified::Solved(stats)) = solved.unwrap() else {
            panic!("the simplified solve gave up");
        };
        // One factorisation, the start's: the measurement took the held factor.
        assert_eq!((stats.factorizations, stats.error_estimates), (1, 1));
        assert!(stats.linear_iterations > 0);
        let on_held = stats.error_estimate.unwrap();
        let mut fresh = StepStats::default();
        let exact = solver.error_estimate(&p, &mut fresh).unwrap();
        assert_eq!(fresh.factorizations, 1);
        println!("on the held factor {on_held:e} m, with a new one {exact:e} m");
        assert!(exact > 0.0 && on_held >= 0.9 * exact && on_held <= 1.2 * exact);
    }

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
        let bound = 1e-2;
        let norm = CorrectionNorm::Weighted {
            rtol: 1e-6,
            atol_position: 1e-9,
            atol_velocity: 1e-9,
            bound,
        };
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        let solved = solver.solve_simplified(&p, &v, StartFactor::AtGuess, &norm);
        let Some(Simplified::Solved(stats)) = solved.unwrap() else {
            panic!("the simplified solve gave up");
        };
        println!("{} iterations", stats.simplified_iterations);
        assert_eq!(stats.factorizations, 1);
        assert!((2..=MAX_ITERATIONS as u64).contains(&stats.simplified_iterations));
        assert_eq!(stats.newton_iterations, 0);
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
        let difference = solver.correction_size(&p, &norm);
        println!("weighted difference {difference:.3e}");
        assert!(difference > 0.0 && difference <= 2.0 * bound);
    }
}

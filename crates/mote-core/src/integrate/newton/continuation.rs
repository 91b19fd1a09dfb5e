//! Continuation in stiffness: the fallback for a step Newton's iteration does not solve.
//!
//! Where springs are far stiffer than the masses can follow in one step (the stiffness ratio
//! `h^2 (k/l) / m` of 1e10 and more: a cloth of k = 1e10 N at dt = 1 s), the solution is a
//! nearly rigid motion, often a large turn about the pins. Every straight Newton step that
//! turns a spring also lengthens it, to second order, and at these stiffnesses the line
//! search then cuts the step to a sliver: the iterate creeps, and the step fails after its
//! iterations (`benches/README.md`, the stability cells). If a step has not converged after
//! [`PLAIN_ITERATIONS`] (and the cap allows more), it is solved again from its start through a sequence of softer
//! problems: every spring's stiffness times `s`, `s` rising by [`STAGE_FACTOR`] from the
//! value that makes the stiffest spring's ratio [`FIRST_RATIO`] (a problem Newton solves in a
//! few iterations) to 1, each solved loosely ([`STAGE_TOLERANCE`]) from the solution of the
//! one before. Each stage's solution is already turned to nearly where the stiffer one lies,
//! and the last stage is the step itself, to its own tolerance. On the cloth-8 cells of
//! `mote report stability` that failed (k = 1e10 at dt = 1 s, k = 1e12 at 0.1 and 1 s) every
//! step then converges, in 60 to 240 iterations of continuation.

use crate::error::StepError;
use crate::math::Real;
use crate::stats::StepStats;

use super::{NewtonSolver, StepProblem};

/// Newton iterations a step gets before continuation takes over: above what the cloth
/// benchmarks' steps take (6 to 250 on average, the most about 700; `benches/README.md`),
/// where continuation is no help (cloth-100 at k = 1e9 took over 400 iterations in its
/// stages against 243 without), and half the default cap.
pub(super) const PLAIN_ITERATIONS: usize = 1000;
/// The stiffness ratio `h^2 (k/l) / m` of the first, softest stage.
const FIRST_RATIO: Real = 100.0;
/// The ratio of the stiffness scales of consecutive stages.
const STAGE_FACTOR: Real = 10.0;
/// The position tolerance of the stages before the last, relative to the smallest rest
/// length (the last takes the step's own).
const STAGE_TOLERANCE: Real = 1e-3;

impl NewtonSolver {
    /// The step `p` solved again from its start velocity by continuation in stiffness, in
    /// at most `budget` iterations: its counts, converged or not, or `None` where the scene
    /// is not stiff enough for a softer start (the stiffest ratio already below
    /// [`FIRST_RATIO`]).
    pub(super) fn continuation(
        &mut self,
        p: &StepProblem<'_>,
        budget: usize,
    ) -> Result<Option<StepStats>, StepError> {
        let mut s = FIRST_RATIO / stiffness_ratio(p);
        if s.is_nan() || s >= 1.0 {
            return Ok(None);
        }
        let mut softened = p.scene.clone();
        self.w.copy_from_slice(p.v);
        let mut stats = StepStats::default();
        let mut left = budget;
        while s < 1.0 && left > 0 {
            softened.scale_stiffness_from(p.scene, s);
            let stage = StepProblem {
                scene: &softened,
                ..*p
            };
            let done = self.iterate(&stage, STAGE_TOLERANCE, left)?;
            left = left.saturating_sub(done.newton_iterations as usize);
            stats += done;
            stats.continuation_stages += 1;
            s *= STAGE_FACTOR;
        }
        let last = self.iterate(p, self.options.position_tolerance, left)?;
        let (converged, error, residual) = (last.converged, last.error_estimate, last.residual);
        stats += last;
        (stats.converged, stats.error_estimate, stats.residual) = (converged, error, residual);
        Ok(Some(stats))
    }
}

/// The largest `h^2 (k/l) / m` over the springs, `m` the lighter free endpoint's mass.
fn stiffness_ratio(p: &StepProblem<'_>) -> Real {
    let (m, w) = (p.scene.masses(), p.scene.inverse_masses());
    let mut ratio: Real = 0.0;
    for link in p.scene.links() {
        let lighter = [link.a(), link.b()]
            .into_iter()
            .filter(|&i| w[i] > 0.0)
            .map(|i| m[i])
            .fold(Real::INFINITY, Real::min);
        if lighter.is_finite() {
            ratio = ratio.max(p.h * p.h * link.hooke / lighter);
        }
    }
    ratio
}

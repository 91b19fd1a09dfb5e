//! Newton's method for one implicit step, shared by backward Euler and implicit midpoint.
//!
//! Both methods reduce to one problem, a [`StepProblem`]: given `(x, v)`, a step `h` and a
//! time `t`, find the velocity `w` with
//!
//! `r(w) = M (w - v) - h f(x + h w, w) = 0`.
//!
//! Backward Euler takes `h = dt` and `v' = w`; implicit midpoint takes `h = dt/2`, `w` the
//! midpoint velocity, `v' = 2w - v` (both then move `x' = x + dt w`). `r` is the gradient of
//! the incremental potential ([`merit`])
//!
//! `E(w) = 1/2 (w - v)^T M (w - v) + U(x + h w) - h m g . w + h D(w)`,
//!
//! with `U` the spring energy and `D` the dissipation of drag and dampers (damper directions
//! lagged at the current iterate, user forces linearised there), so the step is found by
//! minimising `E`. Each iteration:
//!
//! 1. [`direction`]: assemble `H = M - h df/dv - h^2 df/dx` and factorise it by Cholesky: the
//!    full matrix if it is positive definite, otherwise the projected one (each compressed
//!    spring's block clamped to positive semidefinite; compressed springs make `H`
//!    indefinite, as in a buckling cloth);
//! 2. [`newton_cg`]: refine the factorised step by conjugate gradients on the Newton operator
//!    (the full `H`, plus the symmetric part of the dampers' position derivative, which `E`
//!    holds fixed), preconditioned by that factor, stopped at the inner tolerance or on the
//!    first direction of negative curvature. Without dampers and with a positive definite
//!    `H`, the factorised step is already the Newton step;
//! 3. [`tensions`]: predict each spring's tension after the correction; the next matrix takes
//!    its transverse stiffness there (Newton with the tensions as unknowns, eliminated);
//! 4. [`line_search`]: backtracking (Armijo) on `E`;
//! 5. [`stopping`]: the position error the iterate leaves, against `position_tolerance` times
//!    the smallest rest length. The contraction of the corrections predicts when it is met;
//!    then one correction of the projected system at the tensions of the lengths measures it
//!    ([`crate::StepStats::error_estimate`]), and the iteration stops only if the measurement
//!    agrees. Also the residual per particle against its tolerance and round-off floor (that
//!    too is measured before stopping when the position rule is on: at k = 1e9 the floor
//!    stopped a cloth-20 step with 1e-3 of a rest length left).
//!
//! A step not converged after 1000 iterations is solved again by continuation in stiffness
//! ([`continuation`]): softened springs first, stiffened stage by stage.
//!
//! Backward Euler first tries simplified Newton ([`simplified`]) on the factor its last
//! step's measurement left. With [`NewtonOptions::reuse_factor`] it keeps that factor across
//! steps: the measurement is then conjugate gradients on the step's own projected matrix,
//! preconditioned by the held factor, and only a step whose simplified iteration gives up, or
//! whose gradients do not converge within a few iterations, factorises anew.
//!
//! Where it is slow: large cloth, whose buckling steps fall back to the projected matrix in
//! most iterations (at N = 100 and k = 1e3 a compressive strain of 4e-6 already outweighs the
//! masses, `m l / (k h^2)`), where the corrections stay near 1e-3 of a rest length for a
//! hundred iterations while the iterate wanders among buckled shapes; iterations per step
//! grow with k and with N. A trust region (Steihaug–Toint CG in the factor's norm), a warm
//! start from the last step's velocity change, faer's parallel factorisation and skipping the
//! exact factorisation after a fallback were measured and lost; the counts and the losers
//! are in `benches/README.md`.

mod continuation;
mod direction;
mod line_search;
mod merit;
mod newton_cg;
mod options;
mod simplified;
mod stopping;
mod tensions;

pub use options::{Hessian, LinearSolver, NewtonOptions};
pub(crate) use simplified::{CorrectionNorm, Simplified, StartFactor};

use crate::error::StepError;
use crate::forces::jacobian::Differences;
use crate::forces::{Coupling, JacobianBlock};
use crate::linsolve::{BlockMatrix, Cholesky, ConjugateGradient, NoFactor};
use crate::math::{Real, Vec3};
use crate::scene::{Layout, Scene};
use crate::stats::StepStats;

use stopping::{Contraction, length_scale};

/// One implicit step's nonlinear problem: find `w` with `M (w - v) = h f(x + h w, w)` at time
/// `t`, in step number `step` (which names the step in errors).
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepProblem<'a> {
    pub scene: &'a Scene,
    /// Positions at the start of the step \[m\].
    pub x: &'a [Vec3],
    /// Velocities at the start of the step [m/s].
    pub v: &'a [Vec3],
    /// The step of the velocity update \[s\].
    pub h: Real,
    /// The time the forces are evaluated at \[s\].
    pub t: Real,
    /// The step the positions move by: `x' = x + dt w` \[s\].
    pub dt: Real,
    pub step: u64,
}

/// Newton's workspace for one scene: block pattern, factorisation, buffers.
#[derive(Debug)]
pub(crate) struct NewtonSolver {
    layout: Layout,
    options: NewtonOptions,
    blocks: BlockMatrix,
    cholesky: Option<Cholesky>,
    cg: Option<ConjugateGradient>,
    /// The bytes the sparse Cholesky's factor needs, where they could not be had: then
    /// there is no solver, and every solve is refused.
    factor_out_of_memory: Option<u128>,
    has_dampers: bool,
    /// Whether the last correction came from the projected matrix.
    projected: bool,
    /// Whether the numeric factor holds a matrix factorised in the current solve.
    factored: bool,
    /// The step `h` for which the factor holds the projected matrix at the tensions of the
    /// lengths at the positions `y`, exactly (an error measurement's, with `y` unchanged
    /// since): backward Euler's next step starts there (see [`simplified`]).
    measured: Option<Real>,
    /// The step `h` for which the factor holds the projected matrix of an error measurement,
    /// at whatever positions it was made (cleared by any other factorisation): what
    /// [`NewtonOptions::reuse_factor`] keeps across steps.
    held: Option<Real>,
    /// Whether the last simplified solve started on a held factor made at other positions
    /// than its start's.
    stale_start: bool,
    /// Under reuse, backward Euler steps left that factorise as without it (after a kept
    /// factor failed), and the length of the last such pause (doubled at each failure).
    reuse_pause: u32,
    reuse_backoff: u32,
    /// Whether the current step is one of them.
    reuse_paused: bool,
    /// The full matrix `H` at the current iterate (`blocks` holds the projected one).
    full: BlockMatrix,
    // Per free unknown: `-r`, the factorised solution for it, and Newton–CG's r, z, p, q (its
    // iterate is built in `rhs`).
    gradient: Vec<Real>,
    newton_step: Vec<Real>,
    pcg: [Vec<Real>; 4],
    // Per particle.
    w: Vec<Vec3>,
    w_trial: Vec<Vec3>,
    y: Vec<Vec3>,
    f: Vec<Vec3>,
    f_trial: Vec<Vec3>,
    f_user: Vec<Vec3>,
    f_user_trial: Vec<Vec3>,
    scale: Vec<Real>,
    // Per spring (only with dampers): directions at the current iterate and the trial.
    u: Vec<Vec3>,
    u_trial: Vec<Vec3>,
    // Per spring: the tension the Newton matrix takes for it, and the one the current
    // correction predicts (see [`NewtonSolver::predict_tensions`]).
    tension: Vec<Real>,
    predicted: Vec<Real>,
    // Per free unknown.
    rhs: Vec<Real>,
    // User-force Jacobians.
    jacobian: Vec<JacobianBlock>,
    /// The blocks of each user force in `jacobian`.
    jacobian_ranges: Vec<std::ops::Range<usize>>,
    differences: Differences,
    /// The scene's smallest rest length (1 m without springs): the length scale of the
    /// stopping rule \[m\].
    length_scale: Real,
}

impl NewtonSolver {
    pub fn new(scene: &Scene, options: NewtonOptions) -> Self {
        let dense: Vec<Vec<usize>> = scene
            .forces()
            .iter()
            .filter_map(|f| match f.coupling() {
                Coupling::Dense(particles) => Some(particles),
                Coupling::PerParticle => None,
            })
            .collect();
        let springs = scene.links().iter().map(|l| (l.a(), l.b()));
        let blocks = BlockMatrix::new(
            scene.inverse_masses(),
            springs,
            dense.iter().map(Vec::as_slice),
        );
        let n = scene.particle_count();
        let direct = !blocks.is_block_diagonal();
        let mut factor_out_of_memory = None;
        let (cholesky, cg) = match options.linear_solver {
            _ if !direct => (None, None),
            solver @ (LinearSolver::Cholesky | LinearSolver::MixedPrecisionCholesky) => {
                match Cholesky::new(&blocks, solver == LinearSolver::MixedPrecisionCholesky) {
                    Ok(cholesky) => (Some(cholesky), None),
                    // A dense fill makes conjugate gradients the better tool (see
                    // `linsolve::MAX_FILL`).
                    Err(NoFactor::DenseFill { .. }) => {
                        (None, Some(ConjugateGradient::new(&blocks)))
                    }
                    // Each step says so ([`StepError::FactorOutOfMemory`]).
                    Err(NoFactor::OutOfMemory { bytes }) => {
                        factor_out_of_memory = Some(bytes);
                        (None, None)
                    }
                }
            }
            LinearSolver::ConjugateGradient { .. } => (None, Some(ConjugateGradient::new(&blocks))),
        };
        let has_dampers = scene.has_dampers();
        let springs = if has_dampers { scene.spring_count() } else { 0 };
        let users = scene.force_count() > 0;
        let per_user = |len| {
            if users {
                vec![Vec3::zeros(); len]
            } else {
                Vec::new()
            }
        };
        let unknowns = 3 * blocks.block_count();
        let full = blocks.clone();
        let pcg = std::array::from_fn(|_| vec![0.0; 3 * blocks.block_count()]);
        NewtonSolver {
            layout: scene.layout(),
            options,
            rhs: vec![0.0; 3 * blocks.block_count()],
            blocks,
            cholesky,
            cg,
            factor_out_of_memory,
            has_dampers,
            projected: false,
            factored: false,
            measured: None,
            held: None,
            stale_start: false,
            reuse_pause: 0,
            reuse_backoff: 0,
            reuse_paused: false,
            full,
            gradient: vec![0.0; unknowns],
            newton_step: vec![0.0; unknowns],
            pcg,
            w: vec![Vec3::zeros(); n],
            w_trial: vec![Vec3::zeros(); n],
            y: vec![Vec3::zeros(); n],
            f: vec![Vec3::zeros(); n],
            f_trial: vec![Vec3::zeros(); n],
            f_user: per_user(n),
            f_user_trial: per_user(n),
            scale: vec![0.0; n],
            u: vec![Vec3::zeros(); springs],
            u_trial: vec![Vec3::zeros(); springs],
            tension: vec![0.0; scene.spring_count()],
            predicted: vec![0.0; scene.spring_count()],
            jacobian: Vec::new(),
            jacobian_ranges: Vec::with_capacity(scene.force_count()),
            differences: Differences::new(if users { n } else { 0 }),
            length_scale: length_scale(scene),
        }
    }

    /// Whether this workspace was built for `scene` as it is now.
    pub fn fits(&self, scene: &Scene) -> bool {
        self.layout == scene.layout()
    }

    /// Lets the options change without rebuilding the pattern when the solver kind stays.
    pub fn options_match(&self, options: &NewtonOptions) -> bool {
        std::mem::discriminant(&self.options.linear_solver)
            == std::mem::discriminant(&options.linear_solver)
    }

    pub fn set_options(&mut self, options: NewtonOptions) {
        self.options = options;
    }

    /// The solution velocity `w` of the last solve.
    pub fn velocity(&self) -> &[Vec3] {
        &self.w
    }

    /// [`StepError::FactorOutOfMemory`] where the linear solver could not be made: every
    /// entry point that solves starts with it.
    pub(crate) fn check_solver(&self, p: &StepProblem<'_>) -> Result<(), StepError> {
        match self.factor_out_of_memory {
            Some(bytes) => Err(StepError::FactorOutOfMemory {
                step: p.step,
                bytes,
            }),
            None => Ok(()),
        }
    }

    /// Solves `M (w - v) = h f(x + h w, w)` at time `t` for `w` (then in [`Self::velocity`]).
    pub fn solve(&mut self, p: &StepProblem<'_>) -> Result<StepStats, StepError> {
        self.check_solver(p)?;
        self.restart_factor();
        let opts = self.options;
        self.w.copy_from_slice(p.v);
        let plain = opts.max_iterations.min(continuation::PLAIN_ITERATIONS);
        let mut stats = self.iterate(p, opts.position_tolerance, plain)?;
        if !stats.converged && plain < opts.max_iterations {
            let left = opts.max_iterations - plain;
            if let Some(continued) = self.continuation(p, left)? {
                let (converged, error) = (continued.converged, continued.error_estimate);
                stats += continued;
                (stats.converged, stats.error_estimate) = (converged, error);
            }
        }
        stats.steps = 1;
        if opts.estimate_error && !(stats.converged && stats.error_estimate.is_some()) {
            stats.error_estimate = Some(self.error_estimate(p, &mut stats)?);
        }
        if !stats.converged && !opts.accept_unconverged {
            return Err(StepError::NewtonDidNotConverge {
                step: p.step,
                iterations: stats.newton_iterations as usize,
                residual: stats.residual,
            });
        }
        Ok(stats)
    }

    /// Newton's iteration on `p` from the current `w`, at most `max_iterations` of them, to
    /// `position_tolerance` (and the options' residual tolerances): its counts, residual and
    /// whether it converged.
    fn iterate(
        &mut self,
        p: &StepProblem<'_>,
        position_tolerance: Real,
        max_iterations: usize,
    ) -> Result<StepStats, StepError> {
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        let opts = self.options;
        self.factored = false;
        let mut merit = self.evaluate(p, false)?;
        stats.force_evaluations += 1;
        self.accept_trial();
        self.start_tensions(p.scene);
        let r0 = self.residual_norm(p);
        let threshold = opts.tolerance * r0 + opts.absolute_tolerance;
        let mut contraction = Contraction::new(position_tolerance * self.length_scale);
        // At least one iteration unless the residual is zero: the round-off floor is a
        // conservative bound, and on cloth-100 at k = 1e9 it exceeds the residual of gravity
        // itself (5.7 against 0.16 m/s), where stopping at once leaves the cloth in the air.
        let mut converged = r0 == 0.0;
        while !converged && (stats.newton_iterations as usize) < max_iterations {
            if !crate::interrupt::keep_going() {
                return Err(StepError::Interrupted {
                    steps: p.step.saturating_sub(1),
                });
            }
            stats.newton_iterations += 1;
            self.direction(p, &mut stats)?;
            self.newton_cg(p.scene, p.h, &mut stats);
            self.predict_tensions(p.scene, p.h);
            let alpha = self.line_search(p, &mut merit, &mut stats)?;
            let stalled = self.stalled(alpha);
            self.accept_trial();
            self.move_tensions(p.scene, alpha);
            let correction = alpha * p.dt * self.correction_norm();
            // The contraction rule needs to see every correction.
            let contracted = contraction.converged(correction, alpha == 1.0);
            converged = stalled;
            if !stalled && (contracted || self.converged(p, threshold)) {
                converged = position_tolerance == 0.0 || {
                    // The bound is predicted met (or the residual is at round-off, whose
                    // floor is conservative): measure it.
                    let error = self.error_estimate(p, &mut stats)?;
                    stats.error_estimate = Some(error);
                    error <= contraction.bound()
                };
            }
        }
        stats.residual = self.residual_norm(p);
        stats.converged = converged;
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A solver whose factor could not be had refuses each step, by every entry point,
    /// naming the step and the bytes (a cloth of 2.25e6 particles needs 35 GB of factor in
    /// double precision; the allocation aborted the process when the solver was made).
    #[test]
    fn a_factor_out_of_memory_refuses_each_step() {
        let scene = crate::problems::chain(3, 1e3, 0.1, 0.1, 0.1).unwrap();
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        (solver.cholesky, solver.factor_out_of_memory) = (None, Some(35 << 30));
        let state = scene.initial_state();
        let (x, v) = (state.positions(), state.velocities());
        let h = 1.0 / 60.0;
        let p = StepProblem {
            scene: &scene,
            x,
            v,
            h,
            t: h,
            dt: h,
            step: 7,
        };
        let refused = |e: StepError| matches!(e, StepError::FactorOutOfMemory { step: 7, bytes } if bytes == 35 << 30);
        assert!(refused(solver.solve(&p).unwrap_err()));
        let norm = CorrectionNorm::Position;
        let simplified = solver.solve_simplified(&p, v, StartFactor::AtPositions, &norm);
        assert!(refused(simplified.unwrap_err()));
        let (mut ex, mut ev) = (vec![Vec3::zeros(); 4], vec![Vec3::zeros(); 4]);
        let filtered = solver.filter_error(&p, &mut ex, &mut ev, &mut StepStats::default());
        assert!(refused(filtered.unwrap_err()));
    }
}

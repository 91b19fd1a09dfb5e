//! Newton's method for one implicit step, shared by backward Euler and implicit midpoint.
//!
//! Both methods reduce to one problem: given `(x, v)`, a step `h` and a time `t`, find the
//! velocity `w` with
//!
//! `r(w) = M (w - v) - h f(x + h w, w) = 0`.
//!
//! Backward Euler takes `h = dt` and `v' = w`; implicit midpoint takes `h = dt/2`, `w` the
//! midpoint velocity, `v' = 2w - v` (both then move `x' = x + dt w`). `r` is the gradient of
//! the incremental potential
//!
//! `E(w) = 1/2 (w - v)^T M (w - v) + U(x + h w) - h m g . w + h D(w)`,
//!
//! with `U` the spring energy and `D` the dissipation of drag and dampers (damper directions
//! lagged at the current iterate, user forces linearised there), so the step is found by
//! minimising `E`: Newton directions from the Newton operator (below), and a backtracking
//! (Armijo) line search on `E`.
//!
//! **The direction.** `H = M - h df/dv - h^2 df/dx` is factorised by Cholesky: the full
//! matrix if it is positive definite, otherwise the projected one (each compressed spring's
//! block clamped to positive semidefinite; compressed springs make `H` indefinite, as in a
//! buckling cloth). The factorised step is then refined by Steihaug's truncated conjugate
//! gradients on the Newton operator, preconditioned by that factor: the full `H`, plus the
//! symmetric part of the dampers' position derivative (their directions turn with the
//! positions; `E` holds them fixed). It stops at the inner tolerance or on the first
//! direction of negative curvature. Without dampers and with a positive definite `H`, the
//! factorised step is already the Newton step.
//!
//! **Predicted tensions.** A spring's block of `H` is `(k/l) u u^T + (T/|d|) (I - u u^T)`,
//! and the exact Hessian of `E` takes the tension `T = (k/l)(|d| - l)` from the iterate's
//! length. A stiff spring's iterates overshoot that length by far more than the solution
//! stretches it (a straight step along a turning spring lengthens it), and the transverse
//! term then stiffens the spring against the very turn it must make. So `H` takes each
//! spring's tension as a separate unknown instead: Newton on the step's equations together
//! with `|d| - l = (l/k) T`, with the tensions eliminated, gives the same linear system with
//! `T` the tension predicted by the previous correction, `(k/l)(|d| - l + u . (dy_a - dy_b))`
//! (moved by the accepted fraction of the step). The tensions start at the ones the lengths
//! give, and meet them again as the iteration converges, so it keeps its quadratic rate; the
//! line search on `E` is unchanged. On a net of structural springs at k = 1e9 this took a step
//! from 239 iterations to 6 (`tests/newton.rs`), and step 1 of cloth-100 at k = 1e7, which ran
//! past 3000 iterations, converged in 230 (measured).
//!
//! On cloth-100 (k = 1e3, c = 0.01, dt = 1/60 s, 30 steps) the projected step alone took 49.6
//! iterations per step, and 3 steps ran past the 200-iteration cap; the truncated CG on the
//! exact `H` took 34 with one step past the cap (step 26: past 2000 too); with the dampers'
//! derivative, every step converges (measured; `tests/newton.rs` checks smaller cases).
//!
//! **Where it is slow.** Very stiff, large cloth. On cloth-100 at k >= 1e5 almost every
//! iteration of the first steps falls back to the projected matrix (at k = 1e5 a compressive
//! strain of 4e-8 already outweighs the masses, `m l / (k h^2)`), and those steps take
//! hundreds of iterations: every step converges, within a cap chosen for it (see
//! [`NewtonOptions::max_iterations`]). Iterations per step grow with k and with N.

use std::time::Instant;

use crate::diagnostics::StepStats;
use crate::error::{Quantity, StepError};
use crate::forces::{self, Coupling, Jacobian, JacobianBlock, spring};
use crate::linsolve::{BlockMatrix, Cholesky, ConjugateGradient, NONE};
use crate::math::{EPS, Mat3, Real, Vec3, outer};
use crate::scene::Scene;

/// How the Newton matrix treats compressed springs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hessian {
    /// The full spring stiffness first (its transverse term at the predicted tension, see
    /// the module docs); if the matrix is then indefinite (Cholesky fails), the projected
    /// one's factor preconditions truncated conjugate gradients on the full Newton operator
    /// for that iteration (counted in [`StepStats::projection_fallbacks`], with the inner
    /// iterations in [`StepStats::linear_iterations`]).
    #[default]
    ExactWithFallback,
    /// Always project each spring block to positive semidefinite (clamp the tension of the
    /// transverse term at 0), and take the factorised step as it is: the matrix is always
    /// positive definite and the iteration is quasi-Newton.
    Projected,
}

/// The linear solver for Newton's correction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LinearSolver {
    /// faer's sparse Cholesky (`LL^T`), symbolic factorisation reused across steps.
    #[default]
    Cholesky,
    /// faer's conjugate gradients with a 3x3 block-Jacobi preconditioner.
    ConjugateGradient {
        /// Relative residual at which CG stops.
        tolerance: Real,
        /// Iteration cap per solve.
        max_iterations: usize,
    },
}

/// Options of the Newton iteration in an implicit step.
///
/// **Stopping rule.** The residual is measured per free particle in velocity units,
/// `|r_i| / m_i` [m/s] (the correction Newton still has to make), and the iteration stops when
/// for every free particle
///
/// `|r_i|/m_i <= tolerance * R0 + absolute_tolerance + 64 eps s_i/m_i`,
///
/// where `R0` is the largest initial `|r_i|/m_i` and `s_i` is the sum of the magnitudes of the
/// terms that make up `r_i` (`m |w - v|`, and `h` times gravity, drag, each spring's
/// `k/l (|d| + l + |y_a| + |y_b|)` with `y = x + h w` the positions whose rounding enters the
/// strain, and damper terms): the last term is the round-off level of `r_i`, below which no
/// iteration can go (a stiff chain hanging at rest starts there), and 64 allows a few ulps of
/// error in each of its terms. It also stops when the correction is at round-off relative to
/// `w`. It takes at least one iteration unless the residual is zero: the floor is a
/// conservative bound, which on cloth-100 at k = 1e9 exceeds the residual of gravity itself.
///
/// ```
/// use mote_core::{BackwardEuler, NewtonOptions};
/// let exact = BackwardEuler::new(NewtonOptions { tolerance: 1e-10, ..Default::default() });
/// let baraff_witkin = BackwardEuler::new(NewtonOptions::linearized());
/// # let _ = (exact, baraff_witkin);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Relative tolerance on the residual (default 1e-8).
    pub tolerance: Real,
    /// Absolute tolerance on the residual [m/s] (default 0).
    pub absolute_tolerance: Real,
    /// Iteration cap per step (default 2000). Measured at dt = 1/60 s with the other
    /// defaults, Newton iterations per step on average (and the most in one step) for k from
    /// 1e3 to 1e9: cloth-20 over 2 s, 4.9 to 13.5 (48); cloth-32 over 0.5 s, 9.5 to 21.7 (86);
    /// cloth-50 over 0.5 s, 11.4 to 37.2 (198); cloth-100 over 0.5 s, 31.3 at k = 1e3, 63.4
    /// (625) at 1e5, 89.5 (249) at 1e7 and 110.1 (370) at 1e9. The cap is 3 times the most:
    /// the path through these nonconvex problems moves with rounding, and that step of 625
    /// took 448 in a build that differed only in rounding.
    pub max_iterations: usize,
    /// Backtracking line search on the incremental potential (default on).
    pub line_search: bool,
    /// Treatment of compressed springs in the Newton matrix.
    pub hessian: Hessian,
    /// The linear solver (default sparse Cholesky).
    pub linear_solver: LinearSolver,
    /// Accept a step whose Newton iteration did not converge (then
    /// [`StepStats::converged`] is false) instead of failing with
    /// [`StepError::NewtonDidNotConverge`].
    pub accept_unconverged: bool,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tolerance: 1e-8,
            absolute_tolerance: 0.0,
            max_iterations: 2000,
            line_search: true,
            hessian: Hessian::ExactWithFallback,
            linear_solver: LinearSolver::Cholesky,
            accept_unconverged: false,
        }
    }
}

impl NewtonOptions {
    /// One Newton iteration per step, full step, always accepted: the linearised backward
    /// Euler of Baraff and Witkin (1998).
    pub fn linearized() -> Self {
        NewtonOptions {
            max_iterations: 1,
            line_search: false,
            accept_unconverged: true,
            ..Default::default()
        }
    }
}

/// Round-off allowance of the stopping rule, in units of `eps` times the size of the terms.
const ROUNDOFF_ULPS: Real = 64.0;
/// Armijo's sufficient-decrease constant.
const ARMIJO: Real = 1e-4;
/// Largest multiple of a projected Newton step the line search starts from (measured on
/// cloth-50, k = 1e3, dt = 1/60 s: 42 iterations per step without extrapolation, 27 with a
/// cap of 2, 24 with 4 or 16).
const MAX_EXTRAPOLATION: Real = 16.0;
/// Step-length halvings before the line search gives up and takes the last trial.
const MAX_BACKTRACKS: usize = 30;
/// Steihaug's iteration cap.
const MAX_INNER: usize = 10;
/// Steihaug's relative tolerance, in the norm of the preconditioner.
const INNER_TOLERANCE: Real = 1e-2;

/// The merit function's parts at one iterate, kept to compare with the next trial.
#[derive(Debug, Clone, Copy, Default)]
struct Merit {
    /// Kinetic-like term, spring energy and external work: the exact part of `E`.
    exact: Real,
    /// Damper dissipation with the directions of this iterate.
    damping_own: Real,
    /// Damper dissipation with the lagged directions (of the previous iterate).
    damping_lagged: Real,
    /// The size of the rounding of `E` in units of `eps`: the magnitudes of its terms plus
    /// what the rounding of the velocities and positions they come from does to them (a
    /// spring's energy changes by `|f| eps |y|` when its end positions `y` are rounded, however
    /// small the energy itself).
    magnitude: Real,
}

/// Newton's workspace for one scene: block pattern, factorisation, buffers.
#[derive(Debug)]
pub(crate) struct NewtonSolver {
    revision: u64,
    options: NewtonOptions,
    blocks: BlockMatrix,
    cholesky: Option<Cholesky>,
    cg: Option<ConjugateGradient>,
    has_dampers: bool,
    /// Whether the last correction came from the projected matrix.
    projected: bool,
    /// The full matrix `H` at the current iterate (`blocks` holds the projected one).
    full: BlockMatrix,
    // Per free unknown: `-r`, the factorised solution for it, and Steihaug's r, z, p, q (its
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
    fd_y: Vec<Vec3>,
    fd_w: Vec<Vec3>,
    fd_f0: Vec<Vec3>,
    fd_f1: Vec<Vec3>,
}

impl NewtonSolver {
    pub fn new(scene: &Scene, options: NewtonOptions) -> Self {
        let blocks = BlockMatrix::new(scene);
        let n = scene.particle_count();
        let direct = !blocks.is_block_diagonal();
        let (cholesky, cg) = match options.linear_solver {
            _ if !direct => (None, None),
            LinearSolver::Cholesky => (Some(Cholesky::new(&blocks)), None),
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
            revision: scene.revision(),
            options,
            rhs: vec![0.0; 3 * blocks.block_count()],
            blocks,
            cholesky,
            cg,
            has_dampers,
            projected: false,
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
            fd_y: per_user(n),
            fd_w: per_user(n),
            fd_f0: per_user(n),
            fd_f1: per_user(n),
        }
    }

    /// Whether this workspace was built for `scene` as it is now.
    pub fn fits(&self, scene: &Scene) -> bool {
        self.revision == scene.revision()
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

    /// Solves `M (w - v) = h f(x + h w, w)` at time `t` for `w` (then in [`Self::velocity`]).
    pub fn solve(
        &mut self,
        scene: &Scene,
        x: &[Vec3],
        v: &[Vec3],
        h: Real,
        t: Real,
        step: u64,
    ) -> Result<StepStats, StepError> {
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        let opts = self.options;
        self.w.copy_from_slice(v);
        let mut merit = self.evaluate(scene, x, v, h, t, step, false)?;
        stats.force_evaluations += 1;
        self.accept_trial();
        for (t, link) in self.tension.iter_mut().zip(scene.links()) {
            *t = spring::tension(link, (self.y[link.a] - self.y[link.b]).norm());
        }
        let r0 = self.residual_norm(scene, v, h);
        let threshold = opts.tolerance * r0 + opts.absolute_tolerance;
        // At least one iteration unless the residual is zero: the round-off floor is a
        // conservative bound, and on cloth-100 at k = 1e9 it exceeds the residual of gravity
        // itself (5.7 against 0.16 m/s), where stopping at once leaves the cloth in the air.
        let mut converged = r0 == 0.0;
        while !converged && (stats.newton_iterations as usize) < opts.max_iterations {
            stats.newton_iterations += 1;
            self.direction(scene, v, h, t, step, &mut stats)?;
            self.truncated_newton(scene, h, &mut stats);
            self.predict_tensions(scene, h);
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
                newton_operator(&self.full, scene, &self.y, dampers, h, &self.rhs, q);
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
                let trial = self.evaluate(scene, x, v, h, t, step, true);
                stats.force_evaluations += 1;
                let search = opts.line_search && visible && backtracks < MAX_BACKTRACKS;
                match trial {
                    Ok(trial) => {
                        let decrease = self.decrease(&merit, &trial, h);
                        let slack = ROUNDOFF_ULPS * EPS * (merit.magnitude + trial.magnitude);
                        if !search || decrease <= ARMIJO * alpha * slope + slack {
                            merit = trial;
                            break;
                        }
                    }
                    Err(e) if !search => return Err(e),
                    Err(_) => {}
                }
                alpha *= 0.5;
                backtracks += 1;
                stats.line_search_backtracks += 1;
            }
            let stalled = alpha * self.correction_norm() <= ROUNDOFF_ULPS * EPS * max_norm(&self.w);
            self.accept_trial();
            for (t, p) in self.tension.iter_mut().zip(&self.predicted) {
                *t += alpha * (p - *t);
            }
            converged = self.converged(scene, v, h, threshold) || stalled;
        }
        stats.residual = self.residual_norm(scene, v, h);
        stats.converged = converged;
        if !converged && !opts.accept_unconverged {
            return Err(StepError::NewtonDidNotConverge {
                step,
                iterations: stats.newton_iterations as usize,
                residual: stats.residual,
            });
        }
        Ok(stats)
    }

    /// The tension each spring will carry after the correction in `rhs`, to first order:
    /// `(k/l) (|d| - l + u . h (s_a - s_b))` at the current positions. Newton on the step's
    /// equations with the tensions as unknowns (`|d| - l = (l/k) T` for each spring) and
    /// eliminated gives the same correction as Newton on `E`, except that each spring's
    /// transverse stiffness is `T/|d|` at its tension `T`; the iteration moves the tensions
    /// with the velocities, towards these predictions.
    fn predict_tensions(&mut self, scene: &Scene, h: Real) {
        let step = |i: usize| self.blocks.entries_of(&self.rhs, i);
        for (p, link) in self.predicted.iter_mut().zip(scene.links()) {
            let d = self.y[link.a] - self.y[link.b];
            let len = d.norm();
            let stretch = if len > 0.0 {
                (step(link.a) - step(link.b)).dot(&d) * h / len
            } else {
                0.0
            };
            *p = spring::tension(link, len) + link.k / link.l * stretch;
        }
    }

    /// `w_trial = w + alpha s` for the step `s` in `rhs`.
    fn set_trial(&mut self, alpha: Real) {
        for (k, &p) in self.blocks.free_particles.iter().enumerate() {
            let d = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
            self.w_trial[p] = self.w[p] + d * alpha;
        }
    }

    /// The change of `E` from `merit` to `trial` (at `w_trial`).
    fn decrease(&self, merit: &Merit, trial: &Merit, h: Real) -> Real {
        trial.exact - merit.exact + trial.damping_lagged - merit.damping_own - self.user_work(h)
    }

    /// Makes the last trial the current iterate.
    fn accept_trial(&mut self) {
        std::mem::swap(&mut self.w, &mut self.w_trial);
        std::mem::swap(&mut self.f, &mut self.f_trial);
        std::mem::swap(&mut self.u, &mut self.u_trial);
        std::mem::swap(&mut self.f_user, &mut self.f_user_trial);
    }

    /// `h f_user(w_k) . (w_trial - w_k)`: the work of the linearised user forces.
    fn user_work(&self, h: Real) -> Real {
        self.f_user
            .iter()
            .zip(self.w_trial.iter().zip(&self.w))
            .map(|(f, (wt, w))| f.dot(&(wt - w)))
            .sum::<Real>()
            * h
    }

    /// Evaluates forces, merit and round-off scale at `w_trial` (all of `w` at the first
    /// call, when `lagged` is false and there is no previous iterate).
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &mut self,
        scene: &Scene,
        x: &[Vec3],
        v: &[Vec3],
        h: Real,
        t: Real,
        step: u64,
        lagged: bool,
    ) -> Result<Merit, StepError> {
        if !lagged {
            self.w_trial.copy_from_slice(&self.w);
        }
        let (w, y, f) = (&self.w_trial, &mut self.y, &mut self.f_trial);
        let m = scene.masses();
        let inv = scene.inverse_masses();
        let g = scene.gravity();
        let drag = scene.drag();
        let mut merit = Merit::default();
        let mut exact = 0.0;
        let mut magnitude = 0.0;
        for i in 0..x.len() {
            y[i] = x[i] + w[i] * h;
        }
        forces::set_external(scene, w, f);
        for i in 0..x.len() {
            if inv[i] > 0.0 {
                let dw = w[i] - v[i];
                let kinetic = 0.5 * m[i] * dw.norm_squared();
                let external = h * (-m[i] * g.dot(&w[i]) + 0.5 * drag * w[i].norm_squared());
                exact += kinetic + external;
                magnitude += kinetic + external.abs() + m[i] * dw.norm() * w[i].amax();
                self.scale[i] = m[i] * dw.norm() + h * (m[i] * g.norm() + drag * w[i].norm());
            } else {
                self.scale[i] = 0.0;
            }
        }
        let mut damping_own = 0.0;
        let mut damping_lagged = 0.0;
        for (s, link) in scene.links().iter().enumerate() {
            let (a, b) = (link.a, link.b);
            let Some(e) = spring::eval(link, &y[a], &y[b]) else {
                if self.has_dampers {
                    self.u_trial[s] = Vec3::zeros();
                }
                continue;
            };
            let potential = spring::potential(link, e.len);
            exact += potential;
            magnitude += potential + e.f_elastic.norm() * (y[a].amax() + y[b].amax() + e.len);
            let mut fa = e.f_elastic;
            // Terms of the spring force and the rounding of the absolute positions they come
            // from: the strain of a spring far from the origin carries eps |y| / l of noise.
            let mut size = link.k / link.l * (e.len + link.l + y[a].amax() + y[b].amax());
            if self.has_dampers {
                self.u_trial[s] = e.u;
                if link.c > 0.0 {
                    let w_rel = w[a] - w[b];
                    let along = w_rel.dot(&e.u);
                    fa += e.u * (-link.c * along);
                    size += link.c * along.abs();
                    damping_own += 0.5 * h * link.c * along * along;
                    if lagged {
                        let along_lagged = w_rel.dot(&self.u[s]);
                        damping_lagged += 0.5 * h * link.c * along_lagged * along_lagged;
                    }
                }
            }
            f[a] += fa;
            f[b] -= fa;
            self.scale[a] += h * size;
            self.scale[b] += h * size;
        }
        if scene.force_count() > 0 {
            let fu = &mut self.f_user_trial;
            fu.fill(Vec3::zeros());
            forces::add_user(scene, t, y, w, fu).map_err(|e| super::force_failure(step, e))?;
            for i in 0..x.len() {
                f[i] += fu[i];
                self.scale[i] += h * fu[i].norm();
            }
        }
        let blown = (0..x.len()).find(|&i| inv[i] > 0.0 && !f[i].iter().all(|c| c.is_finite()));
        if let Some(i) = blown {
            return Err(StepError::Diverged {
                step,
                particle: i,
                quantity: Quantity::Force,
            });
        }
        merit.exact = exact;
        merit.damping_own = damping_own;
        merit.damping_lagged = if lagged { damping_lagged } else { damping_own };
        merit.magnitude = magnitude + damping_own + damping_lagged;
        if !merit.exact.is_finite() || !merit.damping_lagged.is_finite() {
            return Err(StepError::Diverged {
                step,
                particle: 0,
                quantity: Quantity::Position,
            });
        }
        Ok(merit)
    }

    /// Residual `r_i = m_i (w_i - v_i) - h f_i` of free particle `i` at the current iterate.
    #[inline]
    fn residual(&self, scene: &Scene, v: &[Vec3], h: Real, i: usize) -> Vec3 {
        (self.w[i] - v[i]) * scene.masses()[i] - self.f[i] * h
    }

    /// `max_i |r_i| / m_i` over free particles [m/s].
    fn residual_norm(&self, scene: &Scene, v: &[Vec3], h: Real) -> Real {
        self.blocks
            .free_particles
            .iter()
            .map(|&i| self.residual(scene, v, h, i).norm() / scene.masses()[i])
            .fold(0.0, Real::max)
    }

    /// The stopping rule (see [`NewtonOptions`]).
    fn converged(&self, scene: &Scene, v: &[Vec3], h: Real, threshold: Real) -> bool {
        self.blocks.free_particles.iter().all(|&i| {
            let m = scene.masses()[i];
            self.residual(scene, v, h, i).norm()
                <= threshold * m + ROUNDOFF_ULPS * EPS * self.scale[i]
        })
    }

    /// Assembles the full matrix `H` at the current iterate and factorises it, or, where it
    /// is not positive definite (or [`Hessian::Projected`] asks), the projected one; leaves
    /// `gradient = -r` and the solution of the factorised system for it in `rhs`.
    fn direction(
        &mut self,
        scene: &Scene,
        v: &[Vec3],
        h: Real,
        t: Real,
        step: u64,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        if scene.force_count() > 0 {
            self.user_jacobian(scene, t, step)?;
        }
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let r = self.residual(scene, v, h, i);
            self.gradient[3 * k..3 * k + 3].copy_from_slice(&[-r.x, -r.y, -r.z]);
        }
        self.assemble(scene, h, false, stats);
        self.projected = false;
        if self.options.hessian != Hessian::Projected {
            self.rhs.copy_from_slice(&self.gradient);
            if self.solve_linear(false, stats) {
                self.newton_step.copy_from_slice(&self.rhs);
                return Ok(());
            }
            stats.projection_fallbacks += 1;
        }
        self.projected = true;
        self.assemble(scene, h, true, stats);
        self.rhs.copy_from_slice(&self.gradient);
        if self.solve_linear(true, stats) {
            self.newton_step.copy_from_slice(&self.rhs);
            return Ok(());
        }
        // Only an indefinite user-force Jacobian can get here.
        Err(StepError::NewtonDidNotConverge {
            step,
            iterations: stats.newton_iterations as usize,
            residual: self.residual_norm(scene, v, h),
        })
    }

    /// Assembles the full matrix (into `full`) or the projected one (into `blocks`) at the
    /// current iterate, counted and timed in `stats`.
    fn assemble(&mut self, scene: &Scene, h: Real, projected: bool, stats: &mut StepStats) {
        let started = Instant::now();
        let matrix = if projected {
            &mut self.blocks
        } else {
            &mut self.full
        };
        assemble(
            matrix,
            scene,
            &self.y,
            &self.tension,
            &self.jacobian,
            h,
            projected,
        );
        stats.jacobian_assemblies += 1;
        stats.assembly_time += started.elapsed();
    }

    /// Newton's correction (into `rhs`). Where the full matrix was factorised and the scene
    /// has no dampers, it is the solution of the factorised system. Otherwise it is Steihaug's
    /// truncated conjugate gradients on the Newton operator ([`newton_operator`]: the full
    /// `H`, plus the symmetric part of the dampers' position derivative), preconditioned by
    /// the factor (of the full matrix, or of the projected one where the full one is
    /// indefinite): from the factorised step towards the operator's, stopping at the inner
    /// tolerance or on a direction of negative curvature (the first direction, if it is the
    /// first).
    fn truncated_newton(&mut self, scene: &Scene, h: Real, stats: &mut StepStats) {
        // `rhs` holds the factorised step; CG builds its iterate there.
        let factor_is_operator = !self.projected && !self.has_dampers;
        if factor_is_operator || self.options.hessian == Hessian::Projected {
            return;
        }
        let Some(cholesky) = self.cholesky.as_mut() else {
            return;
        };
        let [r, z, p, q] = &mut self.pcg;
        let x = &mut self.rhs;
        let started = Instant::now();
        x.fill(0.0);
        r.copy_from_slice(&self.gradient);
        z.copy_from_slice(&self.newton_step);
        p.copy_from_slice(z);
        let mut rz = dot(r, z);
        let rz0 = rz;
        for j in 0..MAX_INNER {
            let dampers = self.has_dampers.then_some(self.w.as_slice());
            newton_operator(&self.full, scene, &self.y, dampers, h, p, q);
            let kappa = dot(p, q);
            if kappa <= 0.0 {
                if j == 0 {
                    x.copy_from_slice(p);
                }
                break;
            }
            let alpha = rz / kappa;
            axpy(x, alpha, p);
            axpy(r, -alpha, q);
            stats.linear_iterations += 1;
            z.copy_from_slice(r);
            cholesky.solve_in_place(z);
            let rz_next = dot(r, z);
            if rz_next <= INNER_TOLERANCE * INNER_TOLERANCE * rz0 {
                break;
            }
            let beta = rz_next / rz;
            for (pi, zi) in p.iter_mut().zip(z.iter()) {
                *pi = zi + beta * *pi;
            }
            rz = rz_next;
        }
        stats.solve_time += started.elapsed();
    }

    /// Solves the factorised system for `rhs` in place, with the full matrix or the projected
    /// one; false if that matrix is not positive definite.
    fn solve_linear(&mut self, projected: bool, stats: &mut StepStats) -> bool {
        let matrix = if projected { &self.blocks } else { &self.full };
        if let Some(cholesky) = &mut self.cholesky {
            let started = Instant::now();
            let factored = cholesky.factorize(matrix).is_ok();
            stats.factorization_time += started.elapsed();
            if !factored {
                return false;
            }
            stats.factorizations += 1;
            let started = Instant::now();
            cholesky.solve_in_place(&mut self.rhs);
            stats.solve_time += started.elapsed();
            true
        } else if let Some(cg) = &mut self.cg {
            let LinearSolver::ConjugateGradient {
                tolerance,
                max_iterations,
            } = self.options.linear_solver
            else {
                unreachable!("a CG workspace exists only for the CG solver")
            };
            let started = Instant::now();
            let result = cg.solve_in_place(matrix, &mut self.rhs, tolerance, max_iterations);
            stats.solve_time += started.elapsed();
            match result {
                Ok(iterations) => {
                    stats.linear_iterations += iterations as u64;
                    true
                }
                Err(_) => false,
            }
        } else {
            // Block-diagonal system: one 3x3 solve per free particle, no sparse machinery.
            let started = Instant::now();
            for (k, d) in matrix.diag.iter().enumerate() {
                let Some(llt) = d.cholesky() else {
                    return false;
                };
                let b = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
                self.rhs[3 * k..3 * k + 3].copy_from_slice(llt.solve(&b).as_slice());
            }
            stats.solve_time += started.elapsed();
            true
        }
    }

    /// The user forces' Jacobian blocks at the current iterate, analytic where a force has
    /// one, forward differences otherwise.
    fn user_jacobian(&mut self, scene: &Scene, t: Real, step: u64) -> Result<(), StepError> {
        self.jacobian.clear();
        let fail = |e| super::force_failure(step, e);
        for (index, force) in scene.forces().iter().enumerate() {
            let mut sink = Jacobian {
                blocks: &mut self.jacobian,
            };
            match force.add_jacobian(t, &self.y, &self.w, &mut sink) {
                Some(result) => result.map_err(|e| fail((index, e)))?,
                None => {
                    let coupling = force.coupling();
                    let eval = |y: &[Vec3], w: &[Vec3], out: &mut Vec<Vec3>| {
                        out.fill(Vec3::zeros());
                        force.add_forces(t, y, w, out).map_err(|e| fail((index, e)))
                    };
                    eval(&self.y, &self.w, &mut self.fd_f0)?;
                    let delta = |c: &Vec3| EPS.sqrt() * c.amax().max(1.0);
                    let groups: Vec<Vec<usize>> = match &coupling {
                        // Independent particles: perturb all of them at once.
                        Coupling::PerParticle => vec![(0..self.y.len()).collect()],
                        Coupling::Dense(list) => list.iter().map(|&p| vec![p]).collect(),
                    };
                    let targets: Vec<usize> = match &coupling {
                        Coupling::PerParticle => Vec::new(),
                        Coupling::Dense(list) => list.clone(),
                    };
                    for group in &groups {
                        for wrt_velocity in [false, true] {
                            for q in 0..3 {
                                self.fd_y.copy_from_slice(&self.y);
                                self.fd_w.copy_from_slice(&self.w);
                                for &p in group {
                                    if wrt_velocity {
                                        self.fd_w[p][q] += delta(&self.w[p]);
                                    } else {
                                        self.fd_y[p][q] += delta(&self.y[p]);
                                    }
                                }
                                eval(&self.fd_y, &self.fd_w, &mut self.fd_f1)?;
                                let mut column = |i: usize, p: usize| {
                                    let step = if wrt_velocity {
                                        delta(&self.w[p])
                                    } else {
                                        delta(&self.y[p])
                                    };
                                    let col = (self.fd_f1[i] - self.fd_f0[i]) / step;
                                    let mut block = Mat3::zeros();
                                    block.set_column(q, &col);
                                    let (dfdx, dfdv) = if wrt_velocity {
                                        (Mat3::zeros(), block)
                                    } else {
                                        (block, Mat3::zeros())
                                    };
                                    self.jacobian.push(JacobianBlock {
                                        i,
                                        j: p,
                                        dfdx,
                                        dfdv,
                                    });
                                };
                                if targets.is_empty() {
                                    for &p in group {
                                        column(p, p);
                                    }
                                } else {
                                    for &i in &targets {
                                        column(i, group[0]);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Largest component of the correction in `rhs`.
    fn correction_norm(&self) -> Real {
        self.rhs.iter().fold(0.0, |m, c| m.max(c.abs()))
    }
}

fn max_norm(w: &[Vec3]) -> Real {
    w.iter().fold(0.0, |m, wi| m.max(wi.amax()))
}

/// Fills the blocks of `H = M - h df/dv - h^2 df/dx` at the positions `y`, each spring's
/// transverse stiffness taken at its entry of `tension` \[N\], with the user-force blocks
/// `jacobian`; `project` clamps the tensions at 0, which makes each block positive
/// semidefinite.
fn assemble(
    blocks: &mut BlockMatrix,
    scene: &Scene,
    y: &[Vec3],
    tension: &[Real],
    jacobian: &[JacobianBlock],
    h: Real,
    project: bool,
) {
    let drag = scene.drag();
    for (d, &i) in blocks.diag.iter_mut().zip(&blocks.free_particles) {
        *d = Mat3::identity() * (scene.masses()[i] + h * drag);
    }
    blocks.off.fill(Mat3::zeros());
    let h2 = h * h;
    for ((link, &sb), &t) in scene.links().iter().zip(&blocks.spring_block).zip(tension) {
        let (a, b) = (link.a, link.b);
        let Some(e) = spring::eval(link, &y[a], &y[b]) else {
            continue;
        };
        let mut block = spring::stiffness_at_tension(link, &e.u, e.len, t, project) * h2;
        if link.c > 0.0 {
            // Damper: -df/dv = c u u^T. Its position derivative is left out (quasi-Newton).
            block += outer(&e.u) * (h * link.c);
        }
        for p in [a, b] {
            let fp = blocks.free_index[p];
            if fp != NONE {
                blocks.diag[fp] += block;
            }
        }
        if sb != NONE {
            blocks.off[sb] -= block;
        }
    }
    for jb in jacobian {
        let (fi, fj) = (blocks.free_index[jb.i], blocks.free_index[jb.j]);
        if fi == NONE || fj == NONE {
            continue;
        }
        let x = -(jb.dfdx * h2 + jb.dfdv * h);
        if fi == fj {
            blocks.diag[fi] += (x + x.transpose()) * 0.5;
        } else if let Some((b, transposed)) = blocks.pair(fi, fj) {
            blocks.off[b] += if transposed { x.transpose() } else { x } * 0.5;
        }
    }
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// `y += a x`.
fn axpy(y: &mut [Real], a: Real, x: &[Real]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// `q = A p` for the Newton operator `A`: the full matrix `full`, plus, with the iterate's
/// velocities `dampers` where the scene has dampers, the symmetric part of `G = -h^2 df/dy`
/// of the damper forces `f_a = -c (w_rel . u) u`: their directions `u` turn with the positions
/// (`E` holds them fixed, so `H` lacks this). Per damper, `G = (h^2 c/|d|) [u (P w_rel)^T +
/// (w_rel . u) P]` on `p_a - p_b`, `P = I - u u^T`. Leaving it out makes Newton stall where
/// dampers are strong next to the masses (cloth-20 at c = 1 N s/m: 5 of 30 steps past 200
/// iterations without it, 6.7 iterations per step with it); its antisymmetric part cannot
/// enter a symmetric solver, and measured no better through GMRES.
#[allow(clippy::too_many_arguments)]
fn newton_operator(
    full: &BlockMatrix,
    scene: &Scene,
    y: &[Vec3],
    dampers: Option<&[Vec3]>,
    h: Real,
    p: &[Real],
    q: &mut [Real],
) {
    full.mul(p, q);
    let Some(w) = dampers else {
        return;
    };
    for link in scene.links().iter().filter(|l| l.c > 0.0) {
        let (a, b) = (link.a, link.b);
        let d = y[a] - y[b];
        let len = d.norm();
        if len == 0.0 {
            continue;
        }
        let u = d / len;
        let w_rel = w[a] - w[b];
        let along = w_rel.dot(&u);
        let transverse = w_rel - u * along;
        let delta = full.entries_of(p, a) - full.entries_of(p, b);
        let u_delta = u.dot(&delta);
        let g = ((u * transverse.dot(&delta) + transverse * u_delta) * 0.5
            + (delta - u * u_delta) * along)
            * (h * h * link.c / len);
        for (i, sign) in [(a, 1.0), (b, -1.0)] {
            let k = full.free_index[i];
            if k != NONE {
                for c in 0..3 {
                    q[3 * k + c] += sign * g[c];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Newton operator is the symmetric part of the true Jacobian `dr/dw` of the damped
    /// spring residual: its quadratic form matches central differences of `r` to their error,
    /// and without the dampers' position derivative it does not.
    #[test]
    fn newton_operator_is_the_symmetric_part_of_the_jacobian() {
        let scene = crate::problems::damped_cloth(5, 1e3, 1.0).unwrap();
        let n = scene.particle_count();
        let x = scene.initial_state().positions().to_vec();
        let wave = |i: usize, f: Real| (i as Real * f).sin();
        let v: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(wave(i, 0.37), wave(i, 0.71), wave(i, 1.3)))
            .collect();
        let h = 1.0 / 60.0;
        let mut solver = NewtonSolver::new(&scene, NewtonOptions::default());
        let free = solver.blocks.free_particles.clone();
        let d: Vec<Real> = (0..3 * free.len()).map(|k| wave(k, 0.913)).collect();
        // r(w + t d) . d at the iterate w = v + t d.
        let along = |t: Real, solver: &mut NewtonSolver| {
            for (k, &p) in free.iter().enumerate() {
                solver.w[p] = v[p] + Vec3::new(d[3 * k], d[3 * k + 1], d[3 * k + 2]) * t;
            }
            solver.evaluate(&scene, &x, &v, h, 0.0, 1, false).unwrap();
            solver.accept_trial();
            let r: Vec<Vec3> = free
                .iter()
                .map(|&p| solver.residual(&scene, &v, h, p))
                .collect();
            (0..free.len())
                .map(|k| r[k].dot(&Vec3::new(d[3 * k], d[3 * k + 1], d[3 * k + 2])))
                .sum::<Real>()
        };
        let eps = 1e-5;
        let fd = (along(eps, &mut solver) - along(-eps, &mut solver)) / (2.0 * eps);
        along(0.0, &mut solver);
        // At the tensions the lengths give, the matrix is the exact Hessian of E.
        let tension: Vec<Real> = scene
            .links()
            .iter()
            .map(|l| spring::tension(l, (solver.y[l.a] - solver.y[l.b]).norm()))
            .collect();
        let y = &solver.y;
        assemble(&mut solver.full, &scene, y, &tension, &[], h, false);
        let mut q = vec![0.0; d.len()];
        let (y, w) = (&solver.y, &solver.w);
        newton_operator(&solver.full, &scene, y, Some(w), h, &d, &mut q);
        let with = dot(&d, &q);
        newton_operator(&solver.full, &scene, y, None, h, &d, &mut q);
        let without = dot(&d, &q);
        // Central differences of a smooth residual: error O(eps^2), measured 2e-11 relative.
        assert!((with - fd).abs() <= 1e-8 * fd.abs(), "{with} vs {fd}");
        // The dampers' position derivative is 5e-4 of this quadratic form (measured).
        assert!((without - fd).abs() > 1e-4 * fd.abs(), "{without} vs {fd}");
    }
}

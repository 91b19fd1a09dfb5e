//! The options of Newton's iteration: tolerances, cap, line search, the treatment of
//! compressed springs and the linear solver.

use crate::math::Real;

/// How the Newton matrix treats compressed springs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hessian {
    /// The full spring stiffness first (its transverse term at the predicted tension, see
    /// the module docs); if the matrix is then indefinite (Cholesky fails, or is not tried
    /// where a particle's own 3x3 block is clearly indefinite), the projected
    /// one's factor preconditions Newton–CG (truncated conjugate gradients) on the full Newton
    /// operator
    /// for that iteration (counted in [`crate::StepStats::projection_fallbacks`], with the inner
    /// iterations in [`crate::StepStats::linear_iterations`]).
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
    /// faer's sparse Cholesky (`LL^T`), symbolic factorisation reused across steps. Where
    /// the symbolic factorisation shows a dense fill (more than 64 times the matrix's entries
    /// and more than 1e7: coincident particles joined by random springs), conjugate
    /// gradients (relative tolerance 1e-8, at most 1000 iterations) solve instead, and
    /// [`crate::StepStats::factorizations`] stays 0. Where the factor does not fit in memory
    /// (a cloth of 2.25e6 particles needs 35 GB), each step is refused with
    /// [`crate::StepError::FactorOutOfMemory`].
    #[default]
    Cholesky,
    /// [`LinearSolver::Cholesky`] with the factorisation made in single precision. A solve
    /// that is Newton's direction is refined in double precision (iterative refinement
    /// against the matrix in double precision, until the last correction is below 1e-6 of
    /// the solution); one that Newton–CG goes on from is checked by one refinement; as a
    /// preconditioner (inside Newton–CG, the simplified iteration) the factor is applied
    /// once. Where single precision does not resolve a matrix (its refinement stalls, or a
    /// matrix positive definite by construction does not factorise), that matrix and every
    /// later one of the step are factorised in double precision; the next step starts in
    /// single precision again, so that a run resumed from a saved state steps as the
    /// uninterrupted one, bit for bit (about one factorisation more per step where single
    /// precision stalls: cloth-32 at k = 1e7 and 1e9, 18.9 and 24.2 per step against 18.0
    /// and 23.2). The matrix is scaled symmetrically by
    /// powers of two to a diagonal near 1 before it is rounded to single precision, and each
    /// right-hand side likewise, which changes no bit of the result where the values fit
    /// single precision's range and keeps scenes in any units solvable where they do not
    /// (masses of 1e-40 or 1e40 kg move as the same scene in kilograms).
    ///
    /// On cloth-100 (30,000 unknowns) a factorisation takes about two thirds of the time and
    /// a solve with the factor moves half the bytes: a linearised step
    /// ([`NewtonOptions::linearized`]) takes 103 to 107 ms against 136 to 140 ms, and on
    /// cloth-316 2.1 to 2.3 s against 3.2 to 3.5 s (`benches/README.md`, issue 12). It is not the default: in the converged iteration a
    /// Newton iteration costs 0.7 to 0.9 times as much, but on the buckling cloth the
    /// iteration counts move with the rounding, by up to two times (a single-precision
    /// factor resolves the soft directions of a nearly singular matrix less well): 3 steps
    /// took 1.13 times as long at k = 1e3, 0.56 times at 1e5 and 0.96 times at 1e7. Momentum
    /// is conserved to the refinement's tolerance instead of round-off (an exact solve
    /// conserves it whatever the iteration's residual).
    MixedPrecisionCholesky,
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
/// **Stopping rule.** The step's accuracy is a position error against a length scale: the
/// iteration stops when the position correction it still has to make is estimated to be at
/// most `position_tolerance` times the smallest rest length of the scene's springs (1 m in a
/// scene without springs). After a full Newton correction `dx_k = dt |dw_k|_inf` whose
/// contraction against the last one is `rho = dx_k / dx_{k-1} < 1`, the remaining error is
/// about `rho/(1 - rho) dx_k` (the rule of CVODE and diffsol); a damped correction (the line
/// search shortened it) says nothing about the rate and does not stop the iteration. The
/// default, 1e-6 of the smallest rest length, is the accuracy bound of
/// [`crate::StepStats::error_estimate`], which measures it after the step on request
/// ([`NewtonOptions::estimate_error`]).
///
/// It also stops on the residual, measured per free particle in velocity units, `|r_i| / m_i`
/// [m/s], when for every free particle
///
/// `|r_i|/m_i <= tolerance * R0 + absolute_tolerance + 64 eps s_i/m_i`,
///
/// where `R0` is the largest initial `|r_i|/m_i` and `s_i` is the sum of the magnitudes of the
/// terms that make up `r_i` (`m |w - v|`, and `h` times gravity, drag, each spring's
/// `k/l (|d| + l + |y_a| + |y_b|)` with `y = x + h w` the positions whose rounding enters the
/// strain, and damper terms): the last term is the round-off level of `r_i`, below which no
/// iteration can go (a stiff chain hanging at rest starts there), and 64 allows a few ulps of
/// error in each of its terms. Both residual tolerances are 0 by default, which leaves the
/// round-off floor. It also stops when the correction is at round-off relative to `w`. It
/// takes at least one iteration unless the residual is zero: the floor is a conservative
/// bound, which on cloth-100 at k = 1e9 exceeds the residual of gravity itself.
///
/// To solve to a residual instead, set `position_tolerance` to 0 and `tolerance` to the
/// ratio wanted:
///
/// ```
/// use mote_core::{BackwardEuler, NewtonOptions};
/// let tight = NewtonOptions { position_tolerance: 0.0, tolerance: 1e-10, ..Default::default() };
/// let exact = BackwardEuler::new(tight);
/// let baraff_witkin = BackwardEuler::new(NewtonOptions::linearized());
/// # let _ = (exact, baraff_witkin);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// The position error a step may keep, relative to the smallest rest length (default
    /// 1e-6; 0 stops on the residual alone).
    pub position_tolerance: Real,
    /// Relative tolerance on the residual (default 0: the round-off floor).
    pub tolerance: Real,
    /// Absolute tolerance on the residual [m/s] (default 0).
    pub absolute_tolerance: Real,
    /// Iteration cap per step (default 2000: about three times the most any step of the cloth
    /// benchmarks takes at k up to 1e9, see `benches/README.md`; the path through these
    /// nonconvex problems moves with rounding, so the cap leaves room). A step that has not
    /// converged after 1000 iterations, with more allowed, is solved again from its start by
    /// continuation in stiffness, within what is left of the cap: its springs softened so
    /// that the stiffest is 100 times its masses' inertia over the step, then stiffened
    /// tenfold per stage back to theirs, each stage starting from the last one's solution
    /// (counted in [`crate::StepStats::continuation_stages`]). That solves the steps where
    /// a nearly rigid cloth must turn far (k = 1e10 N at dt = 1 s), in which every straight
    /// Newton step lengthens the springs it turns and the line search creeps.
    pub max_iterations: usize,
    /// Backtracking line search on the incremental potential (default on).
    pub line_search: bool,
    /// Treatment of compressed springs in the Newton matrix.
    pub hessian: Hessian,
    /// The linear solver (default sparse Cholesky).
    pub linear_solver: LinearSolver,
    /// Accept a step whose Newton iteration did not converge (then
    /// [`crate::StepStats::converged`] is false) instead of failing with
    /// [`crate::StepError::NewtonDidNotConverge`].
    pub accept_unconverged: bool,
    /// Measure each step's remaining position error into
    /// [`crate::StepStats::error_estimate`] (default off: it costs one more assembly,
    /// factorisation and solve per step).
    pub estimate_error: bool,
    /// Backward Euler keeps one factor across steps while it serves (default off). Each step
    /// first runs simplified Newton on the factor it holds (the projected matrix of an earlier
    /// step's error measurement), and then measures its error by conjugate gradients on this
    /// step's projected matrix, preconditioned by that factor, instead of factorising the
    /// matrix anew: a step costs residuals and solves, no factorisation, while the factor
    /// still models the matrix. Where the simplified iteration gives up on a factor kept from
    /// an earlier step, it runs again on the matrix at the step's start, as without reuse,
    /// before the full iteration; where the conjugate gradients do not reach 1e-1 of their
    /// start (in the factor's norm) within 4 iterations, the measurement factorises the
    /// matrix as without reuse. Either way the new factor is the one held. Where kept
    /// factors keep failing, the steps after a failure factorise as without reuse, for a
    /// pause that doubles with each failure (up to 64 steps). The
    /// error bound holds either way (the measurement is of this step's matrix); what changes
    /// is that a step depends on where the held factor was made, so a run resumed from a
    /// saved [`State`](crate::State) (which holds no factor) takes steps that differ from the
    /// uninterrupted run's within that bound, not bit for bit. For scenes whose matrix
    /// changes slowly and whose factor is expensive, such as a soft block hanging at rest
    /// ([`crate::problems::hanging_block`]); other implicit methods ignore it.
    pub reuse_factor: bool,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            position_tolerance: 1e-6,
            tolerance: 0.0,
            absolute_tolerance: 0.0,
            max_iterations: 2000,
            line_search: true,
            hessian: Hessian::ExactWithFallback,
            linear_solver: LinearSolver::Cholesky,
            accept_unconverged: false,
            estimate_error: false,
            reuse_factor: false,
        }
    }
}

impl NewtonOptions {
    /// One Newton iteration per step, full step, always accepted: the linearised backward
    /// Euler of Baraff and Witkin (1998). It does not measure its error (no position rule).
    pub fn linearized() -> Self {
        NewtonOptions {
            max_iterations: 1,
            position_tolerance: 0.0,
            line_search: false,
            accept_unconverged: true,
            ..Default::default()
        }
    }
}

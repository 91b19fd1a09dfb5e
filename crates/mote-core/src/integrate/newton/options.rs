//! The options of Newton's iteration: tolerances, cap, line search, the treatment of
//! compressed springs and the linear solver.

use crate::math::Real;

/// How the Newton matrix treats compressed springs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hessian {
    /// The full spring stiffness first (its transverse term at the predicted tension, see
    /// the module docs); if the matrix is then indefinite (Cholesky fails), the projected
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
    /// Iteration cap per step (default 2000: about three times the most any step of the cloth
    /// benchmarks takes at k up to 1e9, see `benches/README.md`; the path through these
    /// nonconvex problems moves with rounding, so the cap leaves room).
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

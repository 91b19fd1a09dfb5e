//! Predicted tensions. A spring's block of the Newton matrix is
//! `(k/l) u u^T + (T/|d|) (I - u u^T)`, and the exact Hessian of `E` takes the tension
//! `T = (k/l)(|d| - l)` from the iterate's length. A stiff spring's iterates overshoot that
//! length by far more than the solution stretches it (a straight step along a turning spring
//! lengthens it), and the transverse term then stiffens the spring against the very turn it
//! must make. So the matrix takes each spring's tension as a separate unknown instead: Newton
//! on the step's equations together with `|d| - l = (l/k) T`, with the tensions eliminated,
//! gives the same linear system with `T` the tension predicted by the previous correction,
//! `(k/l)(|d| - l + u . (dy_a - dy_b))`, moved by the accepted fraction of the step. The
//! tensions start at the ones the lengths give and meet them again as the iteration
//! converges, so it keeps its quadratic rate; the line search on `E` is unchanged.

use crate::forces::spring;
use crate::math::Real;
use crate::scene::Scene;

use super::NewtonSolver;

/// The step fraction below which the line search says the predicted tensions misjudged the
/// step: the next matrix then takes the tensions of the lengths (exact Newton for that
/// iteration). A flat stiff cloth at a long step (cloth-8 at k = 1e8 and dt = 1 s) starts
/// at zero tension, where a straight step that turns a spring lengthens it only to second
/// order, so the predicted tensions stay near zero while the lengths stretch, and the line
/// search takes 3e-5 of each step for 2000 iterations; with this rule that step converges
/// (in about 1600). At 0.1 the cloth benchmarks' counts stay as they were (cloth-32 at k = 1e3
/// to 1e9, 30 steps: 8.67 to 22.3 iterations per step, against 8.87 to 21.0); at 0.6 they grow
/// by up to 50% (measurements in `benches/README.md`).
const RESYNC_BELOW: Real = 0.1;

impl NewtonSolver {
    /// The tensions at the lengths of the current iterate.
    pub(super) fn start_tensions(&mut self, scene: &Scene) {
        for (t, link) in self.tension.iter_mut().zip(scene.links()) {
            *t = spring::tension(link, (self.y[link.a()] - self.y[link.b()]).norm());
        }
    }

    /// The tension each spring will carry after the correction in `rhs`, to first order:
    /// `(k/l) (|d| - l + u . h (s_a - s_b))` at the current positions. Newton on the step's
    /// equations with the tensions as unknowns (`|d| - l = (l/k) T` for each spring) and
    /// eliminated gives the same correction as Newton on `E`, except that each spring's
    /// transverse stiffness is `T/|d|` at its tension `T`; the iteration moves the tensions
    /// with the velocities, towards these predictions.
    pub(super) fn predict_tensions(&mut self, scene: &Scene, h: Real) {
        let step = |i: usize| self.blocks.entries_of(&self.rhs, i);
        for (p, link) in self.predicted.iter_mut().zip(scene.links()) {
            let d = self.y[link.a()] - self.y[link.b()];
            let len = d.norm();
            let stretch = if len > 0.0 {
                (step(link.a()) - step(link.b())).dot(&d) * h / len
            } else {
                0.0
            };
            *p = spring::tension(link, len) + link.hooke * stretch;
        }
    }

    /// Moves the tensions by the accepted fraction `alpha` of the step towards the predicted;
    /// below [`RESYNC_BELOW`], takes the tensions the new lengths give instead.
    pub(super) fn move_tensions(&mut self, scene: &Scene, alpha: Real) {
        if alpha < RESYNC_BELOW {
            self.start_tensions(scene);
            return;
        }
        for (t, p) in self.tension.iter_mut().zip(&self.predicted) {
            *t += alpha * (p - *t);
        }
    }
}

//! Newton–CG: truncated conjugate gradients on the Newton operator, preconditioned by the
//! factor of the Newton matrix, stopped on the first direction of negative curvature (a
//! line-search Newton–CG, as in Nocedal and Wright, Algorithm 7.1; there is no trust region).

use std::time::Instant;

use crate::forces::spring;
use crate::linsolve::{BlockMatrix, NONE};
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::stats::StepStats;

use super::{Hessian, NewtonSolver};

/// Relative tolerance of the inner conjugate gradients, in the norm of the preconditioner,
/// and their iteration cap.
const INNER: (Real, usize) = (1e-2, 10);

impl NewtonSolver {
    /// Newton's correction (into `rhs`). Where the full matrix was factorised and the scene
    /// has no dampers, it is the solution of the factorised system. Otherwise it is
    /// [`truncated_cg`] on the Newton operator ([`newton_operator`]: the full `H`, plus the
    /// symmetric part of the dampers' position derivative), preconditioned by the factor (of
    /// the full matrix, or of the projected one where the full one is indefinite).
    pub(super) fn newton_cg(&mut self, scene: &Scene, h: Real, stats: &mut StepStats) {
        // `rhs` holds the factorised step; CG builds its iterate there.
        let factor_is_operator = !self.projected && !self.has_dampers;
        if factor_is_operator || self.options.hessian == Hessian::Projected {
            return;
        }
        let Some(cholesky) = self.cholesky.as_mut() else {
            return;
        };
        let started = Instant::now();
        let (full, y) = (&self.full, &self.y);
        let dampers = self.has_dampers.then_some(self.w.as_slice());
        stats.linear_iterations += truncated_cg(
            |p, q| newton_operator(full, scene, y, dampers, h, p, q),
            |z| cholesky.precondition_in_place(z),
            &self.gradient,
            &self.newton_step,
            &mut self.rhs,
            &mut self.pcg,
            INNER,
        )
        .0;
        stats.solve_time += started.elapsed();
    }
}

/// Preconditioned conjugate gradients for `A x = g` from `x = 0`, truncated: it stops at the
/// relative tolerance `limits.0` (in the preconditioner's norm), after `limits.1`
/// iterations, or on the first direction `p` of non-positive curvature `p . A p` (then `x` is
/// the iterate so far, or `p` itself if it is the first, which is the preconditioned gradient
/// `preconditioned = P^-1 g`: always a descent direction). `apply` computes `q = A p`,
/// `precondition` applies `P^-1` in place; `work` holds r, z, p, q (z is `P^-1` of the last
/// residual when it returns). Returns the iterations taken and whether the tolerance was met.
pub(super) fn truncated_cg(
    mut apply: impl FnMut(&[Real], &mut [Real]),
    mut precondition: impl FnMut(&mut [Real]),
    gradient: &[Real],
    preconditioned: &[Real],
    x: &mut [Real],
    work: &mut [Vec<Real>; 4],
    (tolerance, max_iterations): (Real, usize),
) -> (u64, bool) {
    let [r, z, p, q] = work;
    x.fill(0.0);
    r.copy_from_slice(gradient);
    z.copy_from_slice(preconditioned);
    p.copy_from_slice(z);
    let mut rz = dot(r, z);
    let rz0 = rz;
    let mut iterations = 0;
    let mut converged = rz0 == 0.0;
    for j in 0..max_iterations {
        if converged {
            break;
        }
        apply(p, q);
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
        iterations += 1;
        z.copy_from_slice(r);
        precondition(z);
        let rz_next = dot(r, z);
        if rz_next <= tolerance * tolerance * rz0 {
            converged = true;
            break;
        }
        let beta = rz_next / rz;
        for (pi, zi) in p.iter_mut().zip(z.iter()) {
            *pi = zi + beta * *pi;
        }
        rz = rz_next;
    }
    (iterations, converged)
}

/// `a . b`.
pub(super) fn dot(a: &[Real], b: &[Real]) -> Real {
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
/// dampers are strong next to the masses (`tests/newton.rs`; the measurements are in
/// `benches/README.md`); its antisymmetric part cannot enter a symmetric solver.
#[allow(clippy::too_many_arguments)]
pub(super) fn newton_operator(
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
        let (a, b) = (link.a(), link.b());
        let d = y[a] - y[b];
        let len = d.norm();
        if len == 0.0 {
            continue;
        }
        let delta = full.entries_of(p, a) - full.entries_of(p, b);
        let g = spring::damper_position_product(link, &(d / len), len, &(w[a] - w[b]), &delta, h);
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
    use super::super::direction::assemble;
    use super::super::{NewtonOptions, StepProblem};
    use super::*;

    /// `q = A p` for a dense row-major 2x2 `A`.
    fn apply(a: [[Real; 2]; 2]) -> impl FnMut(&[Real], &mut [Real]) {
        move |p, q| {
            for (r, row) in a.iter().enumerate() {
                q[r] = row[0] * p[0] + row[1] * p[1];
            }
        }
    }

    fn work() -> [Vec<Real>; 4] {
        std::array::from_fn(|_| vec![0.0; 2])
    }

    /// On a positive definite 2x2, unpreconditioned CG is exact in two iterations (to
    /// rounding: a few ulps of the solution's size).
    #[test]
    fn truncated_cg_solves_a_positive_definite_system() {
        let a = [[4.0, 1.0], [1.0, 3.0]];
        let g = [1.0, 2.0];
        let mut x = [0.0; 2];
        let (iterations, _) = truncated_cg(apply(a), |_| {}, &g, &g, &mut x, &mut work(), INNER);
        let exact = [1.0 / 11.0, 7.0 / 11.0];
        assert!(iterations <= 2);
        for (xi, ei) in x.iter().zip(exact) {
            assert!((xi - ei).abs() <= 8.0 * Real::EPSILON, "{x:?}");
        }
    }

    /// On an indefinite 2x2 it stops at the first direction of negative curvature and
    /// returns the iterate before it: the first CG step along the gradient, a descent
    /// direction (`g . x > 0`).
    #[test]
    fn truncated_cg_stops_on_negative_curvature() {
        let a = [[2.0, 0.0], [0.0, -1.0]];
        let g = [1.0, 0.1];
        let mut x = [0.0; 2];
        let (iterations, _) = truncated_cg(apply(a), |_| {}, &g, &g, &mut x, &mut work(), INNER);
        assert_eq!(iterations, 1);
        // g . g / g . A g = 1.01 / 1.99.
        let alpha = 1.01 / 1.99;
        for (xi, gi) in x.iter().zip(g) {
            assert!((xi - alpha * gi).abs() <= 4.0 * Real::EPSILON, "{x:?}");
        }
        assert!(dot(&g, &x) > 0.0);
        // With negative curvature along the gradient itself, the gradient is returned.
        let mut x = [0.0; 2];
        let (iterations, _) = truncated_cg(
            apply(a),
            |_| {},
            &[0.1, 1.0],
            &[0.1, 1.0],
            &mut x,
            &mut work(),
            INNER,
        );
        assert_eq!((iterations, x), (0, [0.1, 1.0]));
    }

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
        let problem = StepProblem {
            scene: &scene,
            x: &x,
            v: &v,
            h,
            t: 0.0,
            dt: h,
            step: 1,
        };
        let free = solver.blocks.free_particles.clone();
        let d: Vec<Real> = (0..3 * free.len()).map(|k| wave(k, 0.913)).collect();
        // r(w + t d) . d at the iterate w = v + t d.
        let along = |t: Real, solver: &mut NewtonSolver| {
            for (k, &p) in free.iter().enumerate() {
                solver.w[p] = v[p] + Vec3::new(d[3 * k], d[3 * k + 1], d[3 * k + 2]) * t;
            }
            solver.evaluate(&problem, false).unwrap();
            solver.accept_trial();
            let r: Vec<Vec3> = free.iter().map(|&p| solver.residual(&problem, p)).collect();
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
            .map(|l| spring::tension(l, (solver.y[l.a()] - solver.y[l.b()]).norm()))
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

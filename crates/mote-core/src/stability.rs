//! The largest stable step of the explicit integrators for a scene.
//!
//! A mass-spring scene linearised about a state oscillates with angular frequencies
//! `w = sqrt(lambda)`, `lambda` the eigenvalues of `M^-1 K` (`K` the stiffness of the springs
//! and user forces' position Jacobians are not included). An explicit method applied to an
//! undamped oscillation of frequency `w` is stable when `w dt` is below its limit on the
//! imaginary axis ([`Integrator::stability_limit`]): 2 for symplectic Euler and velocity
//! Verlet, `2 sqrt(2)` for RK4, and none for forward Euler (it gains energy on every undamped
//! oscillation, by `1 + w^2 dt^2` per step). So the largest stable step is
//! `limit / w_max`.
//!
//! `lambda_max` is estimated by power iteration on `M^-1 K` in the mass inner product (a lower
//! bound, converging on the largest eigenvalue), capped by a Gershgorin bound (an upper bound,
//! within a factor of a few on meshes). Spring blocks are projected to positive semidefinite
//! (a compressed spring's negative transverse stiffness does not oscillate).

use crate::forces::spring;
use crate::integrate::Integrator;
use crate::math::{Mat3, Real, Vec3};
use crate::scene::Scene;
use crate::state::State;

/// Power iterations of the estimate (measured: the estimate on cloth-32 settles to 1% within
/// 30; the cap keeps a 1e6-particle scene under a second).
const POWER_ITERATIONS: usize = 60;

/// The estimate of the fastest oscillation of a scene about a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyEstimate {
    /// Largest angular frequency [rad/s] from power iteration (a lower bound that converges
    /// to `w_max`).
    pub omega_max: Real,
    /// Gershgorin's upper bound on `w_max` [rad/s].
    pub omega_bound: Real,
}

/// The largest absolute row sum of a 3x3 block.
fn row_norm(m: &Mat3) -> Real {
    (0..3)
        .map(|r| m.row(r).iter().map(|c| c.abs()).sum::<Real>())
        .fold(0.0, Real::max)
}

/// Estimates the fastest oscillation of `scene` linearised about `state` (see the
/// [module docs](crate::stability)). A scene without springs has `w_max = 0`.
///
/// ```
/// use mote_core::{Particle, Scene, Spring, Vec3, stability};
/// let mut scene = Scene::new();
/// scene.add_particle(Particle::new(Vec3::zeros()).pinned()).unwrap();
/// scene.add_particle(Particle::new(Vec3::x()).with_mass(0.5)).unwrap();
/// scene.add_spring(Spring::new(0, 1, 2.0)).unwrap(); // k/l = 2 N/m, m = 0.5 kg: w = 2
/// let w = stability::frequency_estimate(&scene, &scene.initial_state());
/// assert!((w.omega_max - 2.0).abs() < 1e-9 && w.omega_bound >= w.omega_max);
/// ```
pub fn frequency_estimate(scene: &Scene, state: &State) -> FrequencyEstimate {
    let n = scene.particle_count();
    let x = state.positions();
    let inv = scene.inverse_masses();
    // Spring blocks at `state`; Gershgorin row sums of M^-1 K per particle.
    let mut blocks = Vec::with_capacity(scene.spring_count());
    let mut rows = vec![0.0; n];
    for link in scene.links() {
        let d = x[link.a()] - x[link.b()];
        let len = d.norm();
        let block = if len > 0.0 {
            spring::stiffness(link, &(d / len), len, true)
        } else {
            Mat3::identity() * link.hooke
        };
        let r = row_norm(&block);
        rows[link.a()] += 2.0 * r;
        rows[link.b()] += 2.0 * r;
        blocks.push(block);
    }
    let bound = (0..n).map(|i| rows[i] * inv[i]).fold(0.0, Real::max);
    if bound == 0.0 {
        return FrequencyEstimate {
            omega_max: 0.0,
            omega_bound: 0.0,
        };
    }
    // Power iteration on A = M^-1 K with the mass inner product, in which A is symmetric.
    let mut q: Vec<Vec3> = (0..n)
        .map(|i| {
            // A fixed, irregular start vector (so runs repeat exactly).
            let s = (i as Real + 1.0) * 0.754_877_666;
            if inv[i] > 0.0 {
                Vec3::new((s * 7.1).sin(), (s * 3.3).cos(), (s * 5.7).sin())
            } else {
                Vec3::zeros()
            }
        })
        .collect();
    let mut kq = vec![Vec3::zeros(); n];
    let mut lambda: Real = 0.0;
    for _ in 0..POWER_ITERATIONS {
        kq.fill(Vec3::zeros());
        for (link, block) in scene.links().iter().zip(&blocks) {
            let f = block * (q[link.a()] - q[link.b()]);
            kq[link.a()] += f;
            kq[link.b()] -= f;
        }
        // Rayleigh quotient q^T K q / q^T M q, then q <- M^-1 K q.
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            if inv[i] > 0.0 {
                num += q[i].dot(&kq[i]);
                den += q[i].norm_squared() / inv[i];
            }
        }
        if den == 0.0 {
            break;
        }
        lambda = lambda.max(num / den);
        let mut norm: Real = 0.0;
        for i in 0..n {
            q[i] = kq[i] * inv[i];
            norm = norm.max(q[i].amax());
        }
        if norm == 0.0 {
            break;
        }
        q.iter_mut().for_each(|qi| *qi /= norm);
    }
    FrequencyEstimate {
        omega_max: lambda.min(bound).sqrt(),
        omega_bound: bound.sqrt(),
    }
}

/// The largest stable step \[s\] of `integrator` for `scene` about its initial state:
/// `limit / w_max` with the method's [`Integrator::stability_limit`]; infinite for
/// implicit methods and for scenes without springs, 0 for forward Euler with springs.
///
/// ```
/// use mote_core::{BackwardEuler, SymplecticEuler, problems, stability};
/// let scene = problems::cloth(32, 1e3).unwrap();
/// let dt = stability::stable_dt(&scene, &SymplecticEuler::new());
/// // 1.37e-4 s; symplectic Euler blows up within 10% of it (tests/stability.rs).
/// assert!(dt > 1.2e-4 && dt < 1.5e-4);
/// assert!(stability::stable_dt(&scene, &BackwardEuler::default()).is_infinite());
/// ```
pub fn stable_dt(scene: &Scene, integrator: &dyn Integrator) -> Real {
    match integrator.stability_limit() {
        None => Real::INFINITY,
        Some(limit) => {
            let w = frequency_estimate(scene, &scene.initial_state()).omega_max;
            if w == 0.0 { Real::INFINITY } else { limit / w }
        }
    }
}

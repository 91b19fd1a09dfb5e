//! Analytic solutions: the damped oscillator (exact underdamped solution) and the projectile
//! (exact parabola, with the known O(dt) offsets of the Euler variants). A failure here means
//! a force or an integrator is wrong by far more than its truncation error.

mod common;
use common::{Oscillator, all, run};
use mote::{Particle, Scene, Vec3};

/// The damped oscillator at zeta = 0.1: every method within its own truncation error of the
/// exact solution at t = 3: the global error of an order-p method on this unit problem is
/// about T (w dt)^p x0, so the bound is that with w = 1.
#[test]
fn damped_oscillator_follows_the_exact_solution() {
    let osc = Oscillator {
        c: 0.2,
        ..Oscillator::UNIT
    };
    let t_end = 3.0;
    let steps = 3000;
    let dt = t_end / steps as f64;
    for name in all() {
        let sim = run(osc.scene(), name, t_end, steps);
        let x = sim.state().positions()[1].x - osc.l;
        let error = (x - osc.displacement(t_end)).abs();
        let order = match name {
            "rk4" => 4,
            "implicit_midpoint" => 2,
            // Velocity Verlet evaluates the damper at the half-step velocity: first order.
            _ => 1,
        };
        let bound = t_end * osc.x0 * dt.powi(order);
        assert!(error < bound, "{name}: error {error:e} above {bound:e}");
    }
}

/// Under gravity alone the position after n steps is exact up to a known offset:
/// forward Euler lags by g t dt/2, symplectic and backward Euler lead by g t dt/2, and
/// velocity Verlet, RK4 and implicit midpoint are exact (to round-off) on a parabola.
#[test]
fn projectile_matches_the_parabola_with_the_known_offsets() {
    let g = Vec3::new(0.0, -9.8, 0.0);
    let v0 = Vec3::new(3.0, 4.0, 1.0);
    let (t, steps) = (1.0, 100);
    let dt = t / steps as f64;
    for name in all() {
        let mut scene = Scene::new();
        scene.set_gravity(g).unwrap();
        scene
            .add_particle(Particle::new(Vec3::zeros()).with_velocity(v0))
            .unwrap();
        let sim = run(scene, name, t, steps);
        let exact = v0 * t + g * (0.5 * t * t);
        let offset = match name {
            "forward_euler" => -g * (0.5 * t * dt),
            "symplectic_euler" | "backward_euler" => g * (0.5 * t * dt),
            _ => Vec3::zeros(),
        };
        let error = (sim.state().positions()[0] - (exact + offset)).norm();
        // Round-off of 100 steps of O(10) m: a few hundred ulps.
        let tolerance = 1e3 * f64::EPSILON * 10.0;
        assert!(error < tolerance, "{name}: off the parabola by {error:e}");
        let v_exact = v0 + g * t;
        assert!((sim.state().velocities()[0] - v_exact).norm() < tolerance);
    }
}

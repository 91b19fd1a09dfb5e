//! Adaptive methods (Tsit5, Dop853, TR-BDF2): orders with the steps forced fixed, the
//! embedded estimate against the true local error, the global error against the tolerance,
//! sampled runs by dense output, resuming bit for bit, and collision events located on the
//! dense output.

mod common;
use common::Oscillator;
use mote::{
    AdaptiveOptions, Dop853, Integrator, Real, Simulation, StepError, Tolerance, Tsit5, Vec3,
};

/// The adaptive methods of this build (TR-BDF2 needs the `implicit` feature).
const ADAPTIVE: &[&str] = &[
    "tsit5",
    "dop853",
    #[cfg(feature = "implicit")]
    "trbdf2",
    #[cfg(feature = "implicit")]
    "kencarp4",
];

fn make(name: &str, options: AdaptiveOptions) -> Box<dyn Integrator> {
    match name {
        "tsit5" => Box::new(Tsit5::new(options)),
        "dop853" => Box::new(Dop853::new(options)),
        #[cfg(feature = "implicit")]
        "trbdf2" => Box::new(mote::TrBdf2::new(options)),
        #[cfg(feature = "implicit")]
        "kencarp4" => Box::new(mote::KenCarp4::new(options)),
        _ => unreachable!(),
    }
}

/// The elastic pendulum of the accuracy report (a nonlinear spring swinging under gravity,
/// w = 10 rad/s) at `t_end` after `steps` fixed steps.
fn pendulum(name: &str, options: AdaptiveOptions, t_end: Real, steps: u64) -> Vec3 {
    let scene = mote::report::problem("elastic_pendulum").unwrap().scene;
    let mut sim = Simulation::with_boxed(scene, make(name, options));
    sim.advance(t_end / steps as Real, steps).unwrap();
    sim.state().positions()[1]
}

/// With the steps forced fixed, the error on the (nonlinear) elastic pendulum at t = 1 s
/// against Dop853 at 4000 steps falls at the design order: 5, 8, 2. The step pairs are in
/// the asymptotic range, where the next term moves the measured order by less than the
/// tolerance (0.15 for orders 5 and 2; 0.5 for Dop853, whose ninth-order term still shows at
/// the smallest steps its error stays above round-off with).
#[test]
fn with_fixed_steps_the_orders_are_the_designs() {
    let reference = pendulum("dop853", AdaptiveOptions::fixed(), 1.0, 4000);
    for (name, order, steps, tolerance) in [
        ("tsit5", 5.0, 80, 0.15),
        ("dop853", 8.0, 10, 0.5),
        ("trbdf2", 2.0, 200, 0.15),
        ("kencarp4", 4.0, 100, 0.15),
    ]
    .into_iter()
    .filter(|case| ADAPTIVE.contains(&case.0))
    {
        let error = |n| (pendulum(name, AdaptiveOptions::fixed(), 1.0, n) - reference).norm();
        let (coarse, fine) = (error(steps), error(2 * steps));
        let measured = (coarse / fine).log2();
        println!("{name}: e = {coarse:.3e}, {fine:.3e}: order {measured:.3}");
        assert!(
            (measured - order).abs() < tolerance,
            "{name}: measured order {measured}, expected {order}"
        );
    }
}

/// One fixed step `h` of the unit oscillator from `x0 = 0.1`, with the tolerance 1 in every
/// component (so the estimate is the raw RMS): (estimate, true local error).
fn local_errors(name: &str, h: Real) -> (Real, Real) {
    let osc = Oscillator::UNIT;
    let options = AdaptiveOptions {
        tolerance: Tolerance::new(0.0, 1.0),
        ..AdaptiveOptions::fixed()
    };
    let mut sim = Simulation::with_boxed(osc.scene(), make(name, options));
    let estimate = sim.step(h).unwrap().local_error.unwrap();
    let (x, v) = (sim.state().positions()[1], sim.state().velocities()[1]);
    let ex = x.x - osc.l - osc.x0 * h.cos();
    let ev = v.x + osc.x0 * h.sin();
    (estimate, ((ex * ex + ev * ev) / 6.0).sqrt())
}

/// The embedded estimate tracks the true local error on the oscillator. The explicit pairs
/// keep the higher-order solution, so their estimate (of the lower-order one's error; for
/// Dop853 the fifth-order estimate damped by the third) bounds the error; TR-BDF2 keeps the
/// second-order solution and its third-order companion estimates that solution's error
/// itself, within 10% at these steps. Each falls with the step as a local error of its
/// estimator's order (Tsit5 4, Dop853 7, TR-BDF2 2: as `h^5`, `h^8`, `h^3`, within 0.3, the
/// steps being in the asymptotic range).
#[test]
fn the_estimate_tracks_the_local_error() {
    for (name, order, h) in [
        ("tsit5", 5.0, 0.1),
        ("dop853", 8.0, 0.4),
        ("trbdf2", 3.0, 0.05),
        ("kencarp4", 4.0, 0.05),
    ]
    .into_iter()
    .filter(|case| ADAPTIVE.contains(&case.0))
    {
        let (e1, true1) = local_errors(name, h);
        let (e2, true2) = local_errors(name, h / 2.0);
        let measured = (e1 / e2).log2();
        println!(
            "{name}: estimate {e1:.3e} {e2:.3e} (order {measured:.2}), true {true1:.3e} {true2:.3e}"
        );
        if name == "trbdf2" {
            for (e, t) in [(e1, true1), (e2, true2)] {
                assert!(
                    (e / t - 1.0).abs() < 0.1,
                    "{name}: estimate {e:e}, error {t:e}"
                );
            }
        } else {
            assert!(
                e1 >= true1 && e2 >= true2,
                "{name}: the estimate is below the error"
            );
        }
        assert!(
            (measured - order).abs() < 0.3,
            "{name}: estimate order {measured}"
        );
    }
}

/// How many times the tolerance a method's global error may reach (see below).
fn factor(name: &str) -> Real {
    if name == "trbdf2" { 100.0 } else { 10.0 }
}

/// The global error falls with the tolerance: on the oscillator over 5 s (atol = rtol 1e-3),
/// each hundredfold tighter rtol gives at least a tenfold smaller error, and the error stays
/// below `C rtol` times the position it is relative to (about 1.1 m): `C = 10` for the
/// explicit pairs, 100 for the second-order TR-BDF2, whose global error sums more local
/// errors (its steps grow only as `rtol^(-1/3)`).
#[test]
fn the_global_error_falls_with_the_tolerance() {
    let osc = Oscillator::UNIT;
    for &name in ADAPTIVE {
        let rtols: &[Real] = if name == "trbdf2" {
            &[1e-3, 1e-5, 1e-7]
        } else {
            &[1e-4, 1e-6, 1e-8, 1e-10]
        };
        let mut last = Real::INFINITY;
        for &rtol in rtols {
            let options = AdaptiveOptions::new(rtol, rtol * 1e-3);
            let mut sim = Simulation::with_boxed(osc.scene(), make(name, options));
            let stats = sim.step(5.0).unwrap();
            let error = (sim.state().positions()[1].x - osc.l - osc.displacement(5.0)).abs();
            println!(
                "{name} rtol {rtol:e}: error {error:.3e}, {} steps",
                stats.accepted_steps
            );
            let bound = factor(name) * rtol * (osc.l + osc.x0);
            assert!(error < bound, "{name}: error {error:e} at rtol {rtol:e}");
            assert!(
                error < last / 10.0,
                "{name}: error {error:e} after {last:e}"
            );
            last = error;
        }
    }
}

/// Sampled runs: an adaptive method records 201 samples of the oscillator by dense output
/// in far fewer steps, each within `C rtol` of the exact solution (relative to the position,
/// about 1.1 m; `C` as above); a fixed-step method
/// refuses samples off its steps before stepping.
#[test]
fn sampled_runs_use_the_dense_output() {
    let osc = Oscillator::UNIT;
    let times: Vec<Real> = (0..=200).map(|k| k as Real * 0.025).collect();
    for &name in ADAPTIVE {
        let rtol = match name {
            "trbdf2" => 1e-5,
            "kencarp4" => 1e-7,
            _ => 1e-9,
        };
        let options = AdaptiveOptions::new(rtol, rtol * 1e-3);
        let mut sim = Simulation::with_boxed(osc.scene(), make(name, options));
        let run = sim.run_sampled(5.0, None, &times, || true).unwrap();
        assert_eq!(run.times, times);
        let worst = times
            .iter()
            .enumerate()
            .map(|(k, &t)| (run.positions[2 * k + 1].x - osc.l - osc.displacement(t)).abs())
            .fold(0.0, Real::max);
        println!(
            "{name}: {} steps for 201 samples, worst {worst:.3e}",
            run.stats.accepted_steps
        );
        let bound = factor(name) * rtol * (osc.l + osc.x0);
        assert!(worst < bound, "{name}: sample error {worst:e}");
        assert!(
            run.stats.accepted_steps < 100,
            "{name}: {} steps",
            run.stats.accepted_steps
        );
        assert_eq!(sim.state().time(), 5.0);
    }
    let mut fixed = Simulation::new(osc.scene(), mote::Rk4::new());
    let err = fixed
        .run_sampled(1.0, Some(0.1), &[0.0, 0.25], || true)
        .unwrap_err();
    assert!(
        matches!(err.error, StepError::InvalidSampleTime { index: 1, .. }),
        "{err}"
    );
    assert_eq!(fixed.state().step(), 0);
    let run = fixed
        .run_sampled(1.0, Some(0.1), &[0.0, 0.3, 1.0], || true)
        .unwrap();
    assert_eq!(run.times.len(), 3);
    assert!((run.times[1] - 0.3).abs() < 1e-15);
}

/// A run saved with its controller's memory resumes bit for bit; without it, it differs.
#[test]
fn a_resumed_run_continues_bit_for_bit() {
    let scene = || mote::problems::chain(6, 1e3, 0.1, 0.01, 0.1).unwrap();
    for &name in ADAPTIVE {
        let options = AdaptiveOptions::new(1e-7, 1e-10);
        let mut whole = Simulation::with_boxed(scene(), make(name, options));
        whole.advance(0.013, 6).unwrap();
        let mut first = Simulation::with_boxed(scene(), make(name, options));
        first.advance(0.013, 3).unwrap();
        let mut resumed = Simulation::with_boxed(scene(), make(name, options));
        resumed.set_state(first.state().clone()).unwrap();
        resumed.set_controller(first.controller().unwrap());
        resumed.advance(0.013, 3).unwrap();
        let (a, b) = (resumed.state(), whole.state());
        assert_eq!(a.time(), b.time(), "{name}");
        assert_eq!(a.positions(), b.positions(), "{name}");
        assert_eq!(a.velocities(), b.velocities(), "{name}");
        let mut fresh = Simulation::with_boxed(scene(), make(name, options));
        fresh.set_state(first.state().clone()).unwrap();
        fresh.advance(0.013, 3).unwrap();
        assert_ne!(
            fresh.state().positions(),
            whole.state().positions(),
            "{name}"
        );
    }
}

/// A step the energy guard refuses leaves no trace in the controller either: a run that
/// meets one (a 10 s step in which a free particle falls far) ends, bit for bit, where a run
/// without it ends.
#[test]
fn an_energy_guard_refusal_leaves_the_controller_as_it_was() {
    let scene = || {
        let mut scene = Oscillator::UNIT.scene();
        scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
        scene
            .add_particle(mote::Particle::new(Vec3::new(0.0, 1.0, 0.0)))
            .unwrap();
        scene
    };
    for &name in ADAPTIVE {
        let run = |refuse: bool| {
            let options = AdaptiveOptions::new(1e-8, 1e-11);
            let mut sim = Simulation::with_boxed(scene(), make(name, options));
            sim.set_energy_guard(Some(1e3));
            sim.advance(0.1, 2).unwrap();
            if refuse {
                let before = sim.controller();
                let err = sim.step(10.0).unwrap_err();
                assert!(
                    matches!(err, StepError::EnergyGrowth { .. }),
                    "{name}: {err}"
                );
                assert_eq!(sim.controller(), before, "{name}");
            }
            sim.advance(0.1, 2).unwrap();
            sim.state().positions().to_vec()
        };
        assert_eq!(run(true), run(false), "{name}");
    }
}

/// An explicit adaptive method on a scene too stiff for it stops at `max_steps` with a typed
/// error and the state unchanged, instead of crawling on.
#[test]
fn a_stiff_scene_ends_at_the_step_limit() {
    let scene = mote::problems::chain(10, 1e9, 0.0, 0.01, 0.1).unwrap();
    let options = AdaptiveOptions {
        max_steps: 1000,
        ..AdaptiveOptions::default()
    };
    let mut sim = Simulation::new(scene, Tsit5::new(options));
    let before = sim.state().clone();
    let err = sim.step(1.0).unwrap_err();
    assert!(
        matches!(
            err,
            StepError::TooManyAdaptiveSteps {
                step: 1,
                steps: 1000,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(sim.state().positions(), before.positions());
    assert_eq!(sim.state().velocities(), before.velocities());
}

#[cfg(feature = "collision")]
mod events {
    use super::*;
    use mote::{Collider, Material, Particle, Scene, Shape};

    const G: Real = 9.8;

    fn ball(e: Real) -> Scene {
        let mut scene = Scene::new();
        scene.set_gravity(Vec3::new(0.0, -G, 0.0)).unwrap();
        scene
            .add_particle(Particle::new(Vec3::new(0.0, 1.0, 0.0)))
            .unwrap();
        let ground = Shape::half_space(Vec3::y(), 0.0).unwrap();
        scene
            .add_collider(Collider::new(ground).with_material(Material::restitution(e)))
            .unwrap();
        scene
    }

    /// Bounce times of a ball dropped from 1 m with restitution 0.8, read from each frame
    /// after a bounce by ballistic extrapolation (exact in free flight), against the closed
    /// form `t1 = sqrt(2/g)`, then `2 e^k v1 / g` between bounces. The events are located to
    /// 1e-11 m along the path and the response leaves the ball a skin (1e-9 m) above the
    /// ground: at the bounce speeds here (above 2.8 m/s) that moves the extrapolated times by
    /// under 1e-9 s, so 1e-8 s is the bound.
    #[test]
    fn bounce_times_are_exact_to_the_tolerance() {
        let t1 = (2.0 / G).sqrt();
        let mut exact = vec![t1];
        for k in 1..3 {
            exact.push(exact[k - 1] + 2.0 * 0.8f64.powi(k as i32) * G * t1 / G);
        }
        for &name in ADAPTIVE {
            let options = AdaptiveOptions::new(1e-10, 1e-12);
            let mut sim = Simulation::with_boxed(ball(0.8), make(name, options));
            let mut found = Vec::new();
            let mut contacts = 0;
            for _ in 0..200 {
                let before = sim.state().velocities()[0].y;
                contacts += sim.step(0.01).unwrap().contacts;
                let (y, vy) = (sim.state().positions()[0].y, sim.state().velocities()[0].y);
                if before < 0.0 && vy > 0.0 {
                    let vb = (vy * vy + 2.0 * G * y).sqrt();
                    found.push(sim.state().time() - (vb - vy) / G);
                }
            }
            assert_eq!(found.len(), 3, "{name}: bounces {found:?}");
            assert_eq!(contacts, 3, "{name}");
            for (t, t_exact) in found.iter().zip(&exact) {
                assert!(
                    (t - t_exact).abs() < 1e-8,
                    "{name}: bounce at {t} s, exact {t_exact} s"
                );
            }
        }
    }

    /// A ball coming to rest on the ground (inelastic) does not make the controller crawl:
    /// resting contact is left to the contact response, and a second at rest takes a handful
    /// of steps.
    #[test]
    fn resting_contact_does_not_stall_the_controller() {
        for &name in ADAPTIVE {
            let mut sim = Simulation::with_boxed(ball(0.0), make(name, AdaptiveOptions::default()));
            sim.step(1.0).unwrap();
            let resting = sim.step(1.0).unwrap();
            let y = sim.state().positions()[0].y;
            println!(
                "{name}: {} steps at rest, y = {y:e}",
                resting.accepted_steps
            );
            assert!(
                resting.accepted_steps <= 20,
                "{name}: {} steps",
                resting.accepted_steps
            );
            assert!((0.0..1e-6).contains(&y), "{name}: y = {y}");
        }
    }
}

/// TR-BDF2's and KenCarp4's stages share one factorisation per attempt: on cloth-8 at
/// k = 1e2 and 1e4 (rtol 1e-3, 0.2 s from rest) every stage is solved by simplified Newton
/// on it, so the attempts (accepted and rejected) and the factorisations are as many, and no
/// full Newton iteration is taken. The trajectory keeps the tolerance: every particle within
/// rtol times the cloth's size (1 m) of KenCarp4 at rtol 1e-8 (measured: 1e-5 to 1.6e-4 m).
#[cfg(feature = "implicit")]
#[test]
fn the_implicit_stages_share_one_factorisation_per_attempt() {
    for k in [1e2, 1e4] {
        let cloth = || mote::problems::cloth(8, k).unwrap();
        let mut reference =
            Simulation::with_boxed(cloth(), make("kencarp4", AdaptiveOptions::new(1e-8, 1e-11)));
        reference.step(0.2).unwrap();
        for name in ["trbdf2", "kencarp4"] {
            let rtol = 1e-3;
            let options = AdaptiveOptions::new(rtol, 1e-3 * rtol);
            let mut sim = Simulation::with_boxed(cloth(), make(name, options));
            let stats = sim.step(0.2).unwrap();
            let attempts = stats.accepted_steps + stats.rejected_steps;
            let error = (sim.state().positions().iter())
                .zip(reference.state().positions())
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, Real::max);
            println!(
                "{name} k = {k:e}: {attempts} attempts, {} factorisations, {} simplified \
                 iterations, error {error:.2e} m",
                stats.factorizations, stats.simplified_iterations
            );
            assert_eq!(stats.factorizations, attempts, "{name} k = {k:e}");
            assert_eq!(stats.newton_iterations, 0, "{name} k = {k:e}");
            assert!(error < rtol * 1.0, "{name} k = {k:e}: error {error:e} m");
        }
    }
}

/// A scene in units far from its tolerances: a particle falling at 1e150 m/s^2. Hairer's
/// starting step squared `a / atol` (1e156) and took its overflow for an infinite derivative:
/// the step size "fell to 0 s". Every method lands on the free fall (exact for the polynomial,
/// to rounding).
#[test]
fn the_starting_step_survives_values_whose_squares_overflow() {
    let g = -1e150;
    let mut scene = mote::Scene::new();
    scene.set_gravity(Vec3::new(0.0, g, 0.0)).unwrap();
    scene
        .add_particle(mote::Particle::new(Vec3::zeros()))
        .unwrap();
    for integrator in [
        Box::new(Tsit5::default()) as Box<dyn Integrator>,
        Box::new(Dop853::default()),
    ] {
        let mut sim = Simulation::with_boxed(scene.clone(), integrator);
        sim.advance(1e-3, 2).unwrap();
        let y = sim.state().positions()[0].y;
        // Rounding of a few thousand operations on numbers of this size.
        assert!((y - 0.5 * g * 4e-6).abs() <= 1e-12 * y.abs(), "{y}");
    }
}

//! The stable-step estimate against the measured blow-up of the explicit methods: on the
//! harmonic oscillator (exact: w dt = 2 for symplectic Euler and velocity Verlet, 2 sqrt(2)
//! for RK4) and on cloth-32 (where w_max is estimated by power iteration).
// The lean build (`--no-default-features`) leaves out the tests that need the implicit or
// collision features, and some helpers with them.
#![cfg_attr(not(all(feature = "implicit", feature = "collision")), allow(unused))]

mod common;
use common::Oscillator;
#[cfg(feature = "implicit")]
use mote::BackwardEuler;
use mote::{
    ForwardEuler, Integrator, Real, Rk4, Scene, Simulation, SymplecticEuler, VelocityVerlet,
    problems,
};

/// Whether `steps` steps of `dt` stay bounded: the energy never exceeds `growth` times its
/// start and no step diverges.
fn bounded(
    scene: &Scene,
    integrator: Box<dyn Integrator>,
    dt: Real,
    steps: u64,
    growth: Real,
) -> bool {
    let mut sim = Simulation::with_boxed(scene.clone(), integrator);
    let e0 = sim.energy().total().abs().max(1e-300);
    for _ in 0..steps {
        if sim.step(dt).is_err() {
            return false;
        }
        let e = sim.energy().total().abs();
        if e.is_nan() || e > growth * e0 {
            return false;
        }
    }
    true
}

/// A named way to make an integrator.
type Maker = (&'static str, fn() -> Box<dyn Integrator>);

fn explicit_methods() -> Vec<Maker> {
    vec![
        ("symplectic Euler", || Box::new(SymplecticEuler::new())),
        ("velocity Verlet", || Box::new(VelocityVerlet::new())),
        ("RK4", || Box::new(Rk4::new())),
    ]
}

#[cfg(feature = "implicit")]
/// On the oscillator the estimate is exact: stable 2% below it, unstable 2% above.
#[test]
fn oscillator_blows_up_at_the_estimated_step() {
    let osc = Oscillator::UNIT;
    let scene = osc.scene();
    let w = mote::stability::frequency_estimate(&scene, &scene.initial_state());
    // One spring: power iteration is exact from its first product, to the rounding of a few
    // flops (1e-12 leaves 4500 ulps).
    approx::assert_relative_eq!(w.omega_max, osc.omega(), max_relative = 1e-12);
    for (name, make) in explicit_methods() {
        let dt = mote::stability::stable_dt(&scene, make().as_ref());
        assert!(
            bounded(&scene, make(), 0.98 * dt, 5000, 100.0),
            "{name} unstable below {dt}"
        );
        assert!(
            !bounded(&scene, make(), 1.02 * dt, 5000, 100.0),
            "{name} stable above {dt}"
        );
    }
    assert_eq!(
        mote::stability::stable_dt(&scene, &ForwardEuler::new()),
        0.0
    );
    assert!(mote::stability::stable_dt(&scene, &BackwardEuler::default()).is_infinite());
}

/// On cloth-32 (k = 1e3) the estimate is within 10% of the measured limit: stable at 0.9 of
/// it (energy bounded over 2000 steps), unstable at 1.1.
#[test]
fn cloth_32_blows_up_near_the_estimated_step() {
    let scene = problems::cloth(32, 1e3).unwrap();
    for (name, make) in explicit_methods() {
        let dt = mote::stability::stable_dt(&scene, make().as_ref());
        println!("{name}: estimated stable dt {dt:.3e} s");
        assert!(
            bounded(&scene, make(), 0.9 * dt, 2000, 10.0),
            "{name} unstable at 0.9 x {dt}"
        );
        assert!(
            !bounded(&scene, make(), 1.1 * dt, 2000, 10.0),
            "{name} stable at 1.1 x {dt}"
        );
    }
}

#[cfg(feature = "implicit")]
/// A simulation asked to refuse unstable steps refuses an explicit step above the estimate
/// (naming it), takes one below it, and lets implicit integrators take any step; the energy
/// guard stops a blow-up as a typed error with the state kept.
#[test]
fn unstable_steps_are_refused_and_blow_ups_stopped() {
    use mote::{StabilityCheck, StepError};
    let scene = problems::cloth(10, 1e3).unwrap();
    let mut sim = Simulation::new(scene.clone(), SymplecticEuler::new());
    sim.set_stability_check(StabilityCheck::Refuse);
    let stable = sim.stable_dt();
    match sim.step(2.0 * stable) {
        Err(StepError::UnstableStep { dt, stable_dt, .. }) => {
            assert_eq!((dt, stable_dt), (2.0 * stable, stable));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(sim.state().step(), 0);
    sim.step(0.5 * stable).unwrap();
    let mut implicit = Simulation::new(scene.clone(), BackwardEuler::default());
    implicit.set_stability_check(StabilityCheck::Refuse);
    implicit.step(1.0 / 60.0).unwrap();

    let mut guarded = Simulation::new(scene, SymplecticEuler::new());
    guarded.set_stability_check(StabilityCheck::Ignore);
    guarded.set_energy_guard(Some(10.0));
    let err = guarded.advance(3.0 * stable, 10_000).unwrap_err();
    let StepError::EnergyGrowth { step, ratio, .. } = err else {
        panic!("{err:?}")
    };
    assert!(ratio > 10.0 && guarded.state().step() == step - 1);
    assert!(guarded.state().first_non_finite().is_none());
}

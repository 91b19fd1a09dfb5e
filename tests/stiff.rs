//! Stiff springs at a large step: a 20-particle chain with k = 1e8 N at dt = 1/60 s
//! (w dt ~ 1e4). Backward Euler and implicit midpoint stay finite and bounded; forward Euler
//! returns a typed `Diverged` error and leaves the last good state in place. A hanging stiff
//! chain at rest starts Newton at round-off level and must still converge (round-off floor).

#![cfg(feature = "implicit")]

use mote::{BackwardEuler, ImplicitMidpoint};
use mote::{ForwardEuler, Integrator, Simulation, StepError, problems};

const N: usize = 20;
const K: f64 = 1e8;
const MASS: f64 = 0.01;
const SPACING: f64 = 0.05;
const DT: f64 = 1.0 / 60.0;

fn chain() -> mote::Scene {
    problems::chain(N, K, 0.0, MASS, SPACING).unwrap()
}

fn stays_bounded(integrator: impl Integrator + 'static) {
    let name = integrator.name();
    let mut sim = Simulation::new(chain(), integrator);
    let e0 = sim.energy().total();
    let length = N as f64 * SPACING;
    for _ in 0..120 {
        // An unconverged Newton step is an error with the default options.
        sim.step(DT).unwrap_or_else(|e| panic!("{name}: {e}"));
        for x in sim.state().positions() {
            // Bounded: no particle further from the anchor than the stretched chain could
            // reach (the static stretch is ~1e-7 of its length).
            assert!(x.norm() <= 1.01 * length, "{name}: particle at {x:?}");
        }
        // No energy is created (backward Euler dissipates, midpoint conserves; both within
        // a round-off allowance of 1e-6 J on ~0.5 J).
        assert!(sim.energy().total() <= e0 + 1e-6, "{name}: energy grew");
    }
}

#[test]
fn backward_euler_is_stable_on_a_very_stiff_chain() {
    stays_bounded(BackwardEuler::default());
}

#[test]
fn implicit_midpoint_is_stable_on_a_very_stiff_chain() {
    stays_bounded(ImplicitMidpoint::default());
}

#[test]
fn forward_euler_reports_divergence_and_keeps_the_last_good_state() {
    let mut sim = Simulation::new(chain(), ForwardEuler::new());
    let error = loop {
        let before = sim.state().clone();
        match sim.step(DT) {
            Ok(_) => assert!(sim.state().step() < 1000, "forward Euler should diverge"),
            Err(e) => {
                assert_eq!(sim.state(), &before, "state changed by a failed step");
                break e;
            }
        }
    };
    match error {
        StepError::Diverged { step, particle, .. } => {
            assert!(
                step > 1 && particle <= N,
                "step {step}, particle {particle}"
            );
            assert_eq!(step, sim.state().step() + 1);
        }
        other => panic!("expected Diverged, got {other}"),
    }
    assert!(sim.state().first_non_finite().is_none());
}

#[test]
fn hanging_stiff_chain_at_rest_converges_at_the_round_off_floor() {
    let mut scene = chain();
    let mut sim_state = scene.initial_state();
    sim_state
        .positions_mut()
        .copy_from_slice(&problems::chain_equilibrium(N, K, MASS, SPACING));
    scene = scene.clone();
    for integrator in [
        Box::new(BackwardEuler::default()) as Box<dyn Integrator>,
        Box::new(ImplicitMidpoint::default()),
    ] {
        let mut sim = Simulation::with_boxed(scene.clone(), integrator);
        sim.set_state(sim_state.clone()).unwrap();
        let stats = sim.advance(DT, 60).unwrap();
        // At equilibrium the first residual is already round-off: at most a couple of
        // iterations per step.
        assert!(
            stats.newton_iterations <= 2 * 60,
            "{} iterations",
            stats.newton_iterations
        );
        let drift = sim
            .state()
            .positions()
            .iter()
            .zip(sim_state.positions())
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        // Round-off of k = 1e8 strains on 5 cm springs: far below a micrometre.
        assert!(drift < 1e-6, "equilibrium drifted by {drift:e} m");
    }
}

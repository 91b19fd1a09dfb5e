//! Energy behaviour on the undamped harmonic oscillator (w = 1): forward Euler gains a factor
//! 1 + w^2 dt^2 per step, backward Euler loses energy every step, implicit midpoint conserves
//! it to the Newton tolerance, symplectic Euler stays bounded for dt < 2/w and blows up above.

mod common;
use common::Oscillator;
#[cfg(feature = "implicit")]
use mote::{BackwardEuler, ImplicitMidpoint, NewtonOptions};
use mote::{ForwardEuler, Simulation, SymplecticEuler};

fn energies(sim: &mut Simulation, dt: f64, steps: usize) -> Vec<f64> {
    let mut e = vec![sim.energy().total()];
    for _ in 0..steps {
        sim.step(dt).unwrap();
        e.push(sim.energy().total());
    }
    e
}

#[test]
fn forward_euler_grows_by_one_plus_w2_dt2_per_step() {
    let osc = Oscillator::UNIT;
    let dt = 0.05;
    let mut sim = Simulation::new(osc.scene(), ForwardEuler::new());
    let e = energies(&mut sim, dt, 100);
    // For a linear oscillator the growth is exactly 1 + w^2 dt^2 per step.
    let expected = 1.0 + osc.omega().powi(2) * dt * dt;
    // Each energy is a few flops on O(1) J: its rounding is ulps, and 1e-12 is 4500 of them.
    for pair in e.windows(2) {
        approx::assert_relative_eq!(pair[1] / pair[0], expected, max_relative = 1e-12);
    }
}

#[cfg(feature = "implicit")]
#[test]
fn backward_euler_strictly_decreases_the_energy() {
    let osc = Oscillator::UNIT;
    let options = NewtonOptions {
        position_tolerance: 0.0,
        tolerance: 1e-12,
        ..Default::default()
    };
    let mut sim = Simulation::new(osc.scene(), BackwardEuler::new(options));
    let e = energies(&mut sim, 0.1, 200);
    for (n, pair) in e.windows(2).enumerate() {
        assert!(
            pair[1] < pair[0],
            "step {n}: energy {} -> {}",
            pair[0],
            pair[1]
        );
    }
    assert!(
        e[200] < 0.5 * e[0],
        "backward Euler at w dt = 0.1 damps visibly in 20 s"
    );
}

#[cfg(feature = "implicit")]
#[test]
fn implicit_midpoint_conserves_the_energy() {
    let osc = Oscillator::UNIT;
    let mut sim = Simulation::new(osc.scene(), ImplicitMidpoint::default());
    // A large step (w dt = 0.5): the method is still energy-conserving on a linear spring.
    let e = energies(&mut sim, 0.5, 400);
    // The spring is linear along the axis, so Newton converges to round-off in one step;
    // what remains is round-off accumulating over 400 steps.
    let drift = e
        .iter()
        .map(|ei| (ei / e[0] - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-12, "relative energy drift {drift:e}");
}

#[test]
fn symplectic_euler_is_bounded_below_two_over_w_and_blows_up_above() {
    let osc = Oscillator::UNIT;
    let w = osc.omega();
    let mut stable = Simulation::new(osc.scene(), SymplecticEuler::new());
    let e = energies(&mut stable, 1.9 / w, 2000);
    // It conserves the modified energy (w x)^2 + v^2 - w^2 dt x v exactly; on its level set
    // the true energy varies by at most the factor (1 + a)/(1 - a), a = w dt/2 (39 here).
    let a = 0.5 * w * (1.9 / w);
    let worst = e.iter().map(|ei| ei / e[0]).fold(0.0, f64::max);
    assert!(
        worst <= (1.0 + a) / (1.0 - a) * (1.0 + 1e-9),
        "bounded: max ratio {worst}"
    );

    let mut unstable = Simulation::new(osc.scene(), SymplecticEuler::new());
    let e = energies(&mut unstable, 2.1 / w, 200);
    assert!(
        e[200] > 1e10 * e[0],
        "unstable above 2/w: ratio {}",
        e[200] / e[0]
    );
}

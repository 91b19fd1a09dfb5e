//! `LinearSolver::MixedPrecisionCholesky`: backward Euler with its factorisations in single
//! precision and its solves refined in double still meets the accuracy bound in every step, on
//! the scenes issue 12 names for any new solver option (the stiff chain at k = 1e8, cloth on a
//! sphere with its colliders, cloth from k = 1e3 to 1e9), and its linearised step is the
//! double-precision one to the refinement's tolerance.

#![cfg(feature = "implicit")]

mod common;

use mote::problems;
use mote::{BackwardEuler, LinearSolver, NewtonOptions, Particle, Scene, Simulation, Spring};

const DT: f64 = 1.0 / 60.0;

fn mixed(options: NewtonOptions) -> BackwardEuler {
    BackwardEuler::new(NewtonOptions {
        linear_solver: LinearSolver::MixedPrecisionCholesky,
        ..options
    })
}

fn measured() -> NewtonOptions {
    NewtonOptions {
        estimate_error: true,
        ..Default::default()
    }
}

#[test]
fn every_step_meets_the_position_bound_on_cloth_from_k_1e3_to_1e9() {
    // cloth-20: rest length 1/19 m; the bound is 1e-6 of it (the default tolerance).
    let bound = 1e-6 / 19.0;
    for k in [1e3, 1e7, 1e9] {
        let mut sim = Simulation::new(problems::cloth(20, k).unwrap(), mixed(measured()));
        for step in 1..=10 {
            let stats = sim.step(DT).unwrap();
            let error = stats.error_estimate.expect("asked for");
            assert!(
                stats.converged && error <= bound,
                "k = {k:e}, step {step}: error {error:e} m"
            );
        }
    }
}

#[test]
fn it_converges_on_the_stiff_chain_and_on_cloth_on_a_sphere() {
    let options = NewtonOptions {
        linear_solver: LinearSolver::MixedPrecisionCholesky,
        ..measured()
    };
    common::converges_on_the_stiff_chain_and_cloth_on_a_sphere(options);
}

#[test]
fn a_linearised_step_is_the_double_precision_one_to_the_refinement() {
    // An undamped cloth, so that the linearised step is the factorised solve itself (no
    // Newton-CG after it): the two differ by what the refinement leaves, at most a third of
    // 1e-6 of the velocity change's largest component (`linsolve::REFINED`); over the steps
    // that compounds with the steps' sensitivity, so the bound is the position change's
    // 1e-6, a thousand times the round-off of double precision's own solve.
    let cloth = problems::cloth(24, 1e4).unwrap();
    let mut scene = Scene::new();
    scene.set_gravity(cloth.gravity()).unwrap();
    let x0 = cloth.initial_state().positions().to_vec();
    scene
        .add_particles(x0.iter().enumerate().map(|(i, &x)| {
            let p = Particle::new(x).with_mass(cloth.masses()[i]);
            if cloth.is_pinned(i) { p.pinned() } else { p }
        }))
        .unwrap();
    scene
        .add_springs(cloth.springs().map(|s| Spring { damping: 0.0, ..s }))
        .unwrap();
    let start = scene.initial_state().positions().to_vec();
    let run = |options: BackwardEuler| {
        let mut sim = Simulation::new(scene.clone(), options);
        sim.advance(DT, 5).unwrap();
        sim.state().positions().to_vec()
    };
    let double = run(BackwardEuler::new(NewtonOptions::linearized()));
    let single = run(mixed(NewtonOptions::linearized()));
    let moved = double
        .iter()
        .zip(&start)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    let apart = double
        .iter()
        .zip(&single)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    println!("moved {moved:e} m, apart {apart:e} m");
    assert!(moved > 1e-3, "the cloth fell {moved} m");
    assert!(apart > 0.0, "the same bits: single precision was not used");
    assert!(
        apart <= 1e-6 * moved,
        "{apart:e} m apart after moving {moved} m"
    );
}

//! `LinearSolver::MixedPrecisionCholesky`: backward Euler with its factorisations in single
//! precision and its solves refined in double still meets the accuracy bound in every step, on
//! the scenes issue 12 names for any new solver option (the stiff chain at k = 1e8, cloth on a
//! sphere with its colliders, cloth from k = 1e3 to 1e9), and its linearised step is the
//! double-precision one to the refinement's tolerance.

#![cfg(feature = "implicit")]

mod common;

use mote::problems;
use mote::{
    BackwardEuler, LinearSolver, NewtonOptions, Particle, Scene, Simulation, Spring, StepError,
};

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

/// A chain swinging sideways under gravity from its rest state, its masses, stiffnesses and
/// dampings all `scale` times those of a 10 g chain of 1e3 N springs: the backward Euler
/// simulation (with `solver`), started.
fn swinging_chain(scale: f64, solver: LinearSolver) -> Simulation {
    let scene = problems::chain(12, 1e3 * scale, 0.5 * scale, 0.01 * scale, 0.05).unwrap();
    let mut state = scene.initial_state();
    for (i, v) in state.velocities_mut().iter_mut().enumerate() {
        v.x = 0.2 * i as f64;
    }
    let options = NewtonOptions {
        linear_solver: solver,
        ..Default::default()
    };
    let mut sim = Simulation::new(scene, BackwardEuler::new(options));
    sim.set_state(state).unwrap();
    sim
}

#[test]
fn a_scene_scaled_in_mass_beyond_single_precision_moves_as_the_unscaled_one() {
    // Scaling every mass, stiffness and damping by the same factor scales every force and
    // every Newton matrix by it and changes no motion. By a power of two the scaling is exact
    // in floating point, so the motion is the same bits. 2^-130 (7e-40) and 2^130 (1e39) lie
    // beyond single precision's range (1e-38 to 3e38): its factorisation must be made on a
    // scaled matrix (before, it underflowed to a zero solution, "converged" without moving,
    // or overflowed to a divergence the scene does not have).
    for solver in [LinearSolver::Cholesky, LinearSolver::MixedPrecisionCholesky] {
        let run = |scale: f64| {
            let mut sim = swinging_chain(scale, solver);
            sim.advance(DT, 10).unwrap();
            sim.state().positions().to_vec()
        };
        let unit = run(1.0);
        let start = swinging_chain(1.0, solver).state().positions().to_vec();
        let moved = unit
            .iter()
            .zip(&start)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(moved > 0.1, "{solver:?}: the chain swung {moved} m");
        for scale in [2f64.powi(-130), 2f64.powi(130)] {
            assert_eq!(run(scale), unit, "{solver:?}, masses times {scale:e}");
        }
    }
}

#[test]
fn a_newton_matrix_beyond_double_precision_is_reported_as_such() {
    // Particles of 1e-30 kg on springs of 1 N per unit strain, 5 cm long: h^2 k / (l m) is
    // 2e27 at dt = 1/60 s, beyond double precision. The matrix is positive definite, but no
    // factorisation resolves it. Before, the step blamed a user force the scene does not have.
    let scene = problems::chain(6, 1.0, 0.0, 1e-30, 0.05).unwrap();
    for solver in [LinearSolver::Cholesky, LinearSolver::MixedPrecisionCholesky] {
        let mut state = scene.initial_state();
        state.velocities_mut()[6].x = 1.0;
        let mut sim = Simulation::new(
            scene.clone(),
            BackwardEuler::new(NewtonOptions {
                linear_solver: solver,
                ..Default::default()
            }),
        );
        sim.set_state(state.clone()).unwrap();
        match sim.step(DT) {
            Err(e @ StepError::SingularNewtonMatrix { step: 1 }) => {
                assert!(e.to_string().contains("smaller dt"), "{e}");
            }
            other => panic!("{solver:?}: expected SingularNewtonMatrix, got {other:?}"),
        }
        assert_eq!(sim.state(), &state, "{solver:?}: the state is unchanged");
    }
}

#[test]
fn a_run_resumed_from_its_state_steps_as_the_uninterrupted_one_bit_for_bit() {
    // Cloth-12 at k = 1e9: single precision stalls on some of its matrices. The solver once
    // kept double precision for good after a stall, so a run resumed from a saved state (a
    // new solver, as unpickling makes) took single precision again where the uninterrupted
    // one did not: 1e-10 to 2e-8 m apart after steps 6 to 8. Each Newton solve now starts in
    // single precision, and a factor kept from an earlier step is used only where its
    // precision owes nothing to the steps before.
    let scene = problems::cloth(12, 1e9).unwrap();
    let mut run = Simulation::new(scene.clone(), mixed(Default::default()));
    for step in 1..=8 {
        let mut resumed = Simulation::new(scene.clone(), mixed(Default::default()));
        resumed.set_state(run.state().clone()).unwrap();
        run.step(DT).unwrap();
        resumed.step(DT).unwrap();
        assert!(
            run.state().positions() == resumed.state().positions(),
            "step {step}: the resumed run differs"
        );
    }
}

//! Work counters: a scene does only the work it needs. Explicit methods assemble no Jacobian
//! and factorise nothing; backward Euler on a spring-free scene solves a block-diagonal
//! system without faer (0 factorisations); springs bring the sparse Cholesky in.
// The lean build (`--no-default-features`) leaves out the tests that need the implicit or
// collision features, and some helpers with them.
#![cfg_attr(not(all(feature = "implicit", feature = "collision")), allow(unused))]

mod common;
use common::{Oscillator, integrator};
#[cfg(feature = "implicit")]
use mote::{BackwardEuler, ImplicitMidpoint, LinearSolver, NewtonOptions};
use mote::{Particle, Scene, Simulation, Spring, StepStats, Vec3, problems};

fn first_two_steps(scene: Scene, name: &str) -> (StepStats, StepStats) {
    let mut sim = Simulation::with_boxed(scene, integrator(name));
    (sim.step(0.01).unwrap(), sim.step(0.01).unwrap())
}

#[test]
fn explicit_methods_evaluate_forces_only() {
    for (name, first, later) in [
        ("forward_euler", 1, 1),
        ("symplectic_euler", 1, 1),
        // Velocity Verlet reuses the end-of-step force of the previous step.
        ("velocity_verlet", 2, 1),
        ("rk4", 4, 4),
    ] {
        let (a, b) = first_two_steps(Oscillator::UNIT.scene(), name);
        for (stats, evaluations) in [(a, first), (b, later)] {
            assert_eq!(stats.force_evaluations, evaluations, "{name}");
            assert_eq!(
                (
                    stats.jacobian_assemblies,
                    stats.factorizations,
                    stats.newton_iterations,
                    stats.time_of_impact_queries,
                ),
                (0, 0, 0, 0),
                "{name}"
            );
            assert!(stats.converged);
        }
    }
}

#[test]
fn velocity_verlet_recomputes_the_force_after_the_state_is_edited() {
    let mut sim = Simulation::with_boxed(Oscillator::UNIT.scene(), integrator("velocity_verlet"));
    sim.step(0.01).unwrap();
    let mut state = sim.state().clone();
    state.positions_mut()[1].x += 0.01;
    sim.set_state(state).unwrap();
    assert_eq!(sim.step(0.01).unwrap().force_evaluations, 2);
}

#[cfg(feature = "implicit")]
#[test]
fn implicit_step_without_springs_needs_no_factorisation() {
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    scene.set_drag(0.1).unwrap();
    scene
        .add_particles((0..10).map(|i| Particle::new(Vec3::new(i as f64, 0.0, 0.0))))
        .unwrap();
    for name in ["backward_euler", "implicit_midpoint"] {
        let (stats, _) = first_two_steps(scene.clone(), name);
        // Gravity and drag are linear in w: one Newton iteration solves the step exactly.
        assert_eq!(stats.newton_iterations, 1, "{name}");
        // The stopping rule measures the error it leaves: one more (block-diagonal) assembly.
        assert_eq!(stats.error_estimates, 1, "{name}");
        assert_eq!(stats.jacobian_assemblies, 2, "{name}");
        assert_eq!(stats.factorizations, 0, "{name}");
        assert_eq!(stats.linear_iterations, 0, "{name}");
    }
}

#[cfg(feature = "implicit")]
#[test]
fn implicit_step_with_springs_factorises_once_per_newton_iteration() {
    let scene = problems::cloth(8, 1e3).unwrap();
    // Backward Euler's first step first tries simplified Newton on the matrix at its start,
    // one assembly and factorisation, which gives up at this step; implicit midpoint goes
    // straight to the full iteration.
    for (stats, simplified_start) in [
        (
            Simulation::new(scene.clone(), BackwardEuler::default())
                .step(1.0 / 60.0)
                .unwrap(),
            1,
        ),
        (
            Simulation::new(scene.clone(), ImplicitMidpoint::default())
                .step(1.0 / 60.0)
                .unwrap(),
            0,
        ),
    ] {
        assert!(stats.newton_iterations >= 1);
        assert_eq!(stats.simplified_iterations > 0, simplified_start > 0);
        // One successful factorisation per iteration; an indefinite exact matrix costs one
        // more assembly (projected) in that iteration; each measurement of the error the
        // stopping rule makes costs one more assembly and factorisation.
        assert!(stats.error_estimates >= 1);
        assert_eq!(
            stats.factorizations,
            stats.newton_iterations + stats.error_estimates + simplified_start
        );
        assert_eq!(
            stats.jacobian_assemblies,
            stats.newton_iterations
                + stats.projection_fallbacks
                + stats.error_estimates
                + simplified_start
        );
        // The cloth has dampers, so each iteration refines the factorised step by truncated
        // CG on the Newton operator, at most 10 inner iterations.
        assert!(stats.linear_iterations <= 10 * stats.newton_iterations);
    }
    let cg = NewtonOptions {
        linear_solver: LinearSolver::ConjugateGradient {
            tolerance: 1e-10,
            max_iterations: 1000,
        },
        ..Default::default()
    };
    let stats = Simulation::new(scene, BackwardEuler::new(cg))
        .step(1.0 / 60.0)
        .unwrap();
    assert_eq!(stats.factorizations, 0);
    assert!(stats.linear_iterations > 0);
}

#[cfg(feature = "implicit")]
#[test]
fn conjugate_gradients_and_cholesky_give_the_same_step() {
    let scene = problems::cloth(8, 1e3).unwrap();
    let tight = NewtonOptions {
        position_tolerance: 0.0,
        tolerance: 1e-12,
        ..Default::default()
    };
    let cg = NewtonOptions {
        linear_solver: LinearSolver::ConjugateGradient {
            tolerance: 1e-12,
            max_iterations: 2000,
        },
        ..tight
    };
    let mut direct = Simulation::new(scene.clone(), BackwardEuler::new(tight));
    let mut iterative = Simulation::new(scene, BackwardEuler::new(cg));
    direct.advance(1.0 / 60.0, 10).unwrap();
    iterative.advance(1.0 / 60.0, 10).unwrap();
    let difference = direct
        .state()
        .positions()
        .iter()
        .zip(iterative.state().positions())
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    // Both solve the same nonlinear system to 1e-12 relative: they agree far below a micron.
    assert!(difference < 1e-9, "{difference:e} m apart");
}

#[cfg(all(feature = "implicit", feature = "collision"))]
/// A scene without colliders makes no collision query; nor does one with a static ground
/// plane nothing reaches (a particle on its outer side at both ends of the step is skipped
/// by one plane test); with a moving floor, every free particle makes one query per step
/// while nothing is hit (pinned particles none).
#[test]
fn collision_queries_only_with_colliders() {
    let scene = problems::cloth(10, 1e3).unwrap();
    let free = 100 - 2;
    let floor = || mote::Collider::new(mote::Shape::half_space(Vec3::y(), -1.0).unwrap());
    for name in ["symplectic_euler", "backward_euler"] {
        let (a, _) = first_two_steps(scene.clone(), name);
        assert_eq!((a.time_of_impact_queries, a.contacts), (0, 0), "{name}");
        let mut with_floor = scene.clone();
        with_floor.add_collider(floor()).unwrap();
        let (b, _) = first_two_steps(with_floor, name);
        assert_eq!((b.time_of_impact_queries, b.contacts), (0, 0), "{name}");
        let mut with_moving_floor = scene.clone();
        let sinking = floor().moving(Vec3::new(0.0, -1.0, 0.0), Vec3::zeros());
        with_moving_floor.add_collider(sinking).unwrap();
        let (c, _) = first_two_steps(with_moving_floor, name);
        assert_eq!((c.time_of_impact_queries, c.contacts), (free, 0), "{name}");
    }
}

/// Where the symbolic factorisation shows a dense fill (3000 particles joined by 9000 random
/// springs: a factor of about 4e7 entries, 400 times the matrix's), Cholesky is not made and
/// conjugate gradients solve instead: no factorisation, and the step still converges.
#[cfg(feature = "implicit")]
#[test]
fn a_dense_fill_is_solved_by_conjugate_gradients() {
    let n = 3000;
    let mut seed: u64 = 12345;
    let mut next = move || {
        // A 64-bit linear congruential generator (Knuth's MMIX constants).
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        seed >> 11
    };
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    scene
        .add_particles((0..n).map(|_| {
            let mut c = || (next() % 1000) as f64 / 1000.0;
            Particle::new(Vec3::new(c(), c(), c())).with_mass(1e-3)
        }))
        .unwrap();
    scene
        .add_springs((0..3 * n).map(|_| {
            let a = (next() % n as u64) as usize;
            let b = (a + 1 + (next() % (n as u64 - 1)) as usize) % n;
            Spring::new(a, b, 10.0).with_rest_length(0.5)
        }))
        .unwrap();
    let stats = Simulation::new(scene, BackwardEuler::default())
        .step(1.0 / 60.0)
        .unwrap();
    assert!(stats.converged);
    assert_eq!(stats.factorizations, 0);
    assert!(stats.linear_iterations > 0);
}

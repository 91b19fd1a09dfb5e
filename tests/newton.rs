//! Newton's method: quadratic convergence on a smooth nonlinear problem (an elastic pendulum
//! at a large step, where the spring rotates), visible in the residual sequence; and cloth-N
//! at dt = 1/60 s converging in every step for k from 1e3 to 1e9 with the default options.

#![cfg(feature = "implicit")]

mod common;

use mote::{BackwardEuler, Hessian, ImplicitMidpoint, NewtonOptions};
use mote::{Integrator, Particle, Scene, Simulation, Spring, Vec3, problems};

fn pendulum() -> Scene {
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    scene
        .add_particle(Particle::new(Vec3::zeros()).pinned())
        .unwrap();
    scene
        .add_particle(
            Particle::new(Vec3::new(1.2, 0.3, 0.1)).with_velocity(Vec3::new(0.0, 0.0, 2.0)),
        )
        .unwrap();
    scene
        .add_spring(Spring::new(0, 1, 100.0).with_rest_length(1.0))
        .unwrap();
    scene
}

/// The residual after exactly `iterations` Newton iterations of one step of 0.1 s.
fn residual_after(iterations: usize) -> f64 {
    let scene = pendulum();
    let options = NewtonOptions {
        max_iterations: iterations,
        position_tolerance: 0.0,
        tolerance: 0.0,
        accept_unconverged: true,
        ..Default::default()
    };
    let state = scene.initial_state();
    let mut next = state.clone();
    let stats = BackwardEuler::new(options)
        .step(&scene, &state, &mut next, 0.1)
        .unwrap();
    stats.residual
}

#[test]
fn newton_converges_quadratically_on_a_smooth_problem() {
    let r: Vec<f64> = (0..=6).map(residual_after).collect();
    println!("residuals: {r:?}");
    // Quadratic convergence: r_{k+1} <= C r_k^2 with one constant C. Here C is 0.009 to 0.03
    // s/m; the bound 0.1 leaves margin, while linear convergence would make r_{k+1}/r_k^2
    // grow like 1/r_k (past 1e3 by the third iterate). Checked while r_{k+1} is above the
    // round-off level (1e-13 m/s).
    for k in 0..r.len() - 1 {
        if r[k + 1] > 1e-13 {
            let c = r[k + 1] / (r[k] * r[k]);
            assert!(
                c < 0.1,
                "iteration {}: r = {:e} after {:e} (C = {c})",
                k + 1,
                r[k + 1],
                r[k]
            );
        }
    }
    assert!(
        r[4] < 1e-13,
        "not at round-off after 4 iterations: {:e}",
        r[4]
    );
}

#[test]
fn cloth_converges_in_every_step_for_k_from_1e3_to_1e9() {
    for k in [1e3, 1e5, 1e7, 1e9] {
        let mut sim = Simulation::new(problems::cloth(10, k).unwrap(), BackwardEuler::default());
        // With the default options an unconverged step is an error: the unwrap is the test.
        let stats = sim
            .advance(1.0 / 60.0, 30)
            .unwrap_or_else(|e| panic!("k = {k:e}: {e}"));
        println!(
            "k = {k:e}: {:.1} Newton iterations per step",
            stats.newton_iterations as f64 / 30.0
        );
    }
}

/// A damped bob settling on its spring under gravity: near rest the predicted decrease of the
/// incremental potential falls below its rounding, where a line search can only stall (before
/// the fix this stopped at step 45 with the residual stuck 100 times above its round-off
/// floor). Both implicit methods must converge in every one of 1000 steps.
#[test]
fn a_damped_spring_settling_to_rest_converges_in_every_step() {
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    scene
        .add_particle(Particle::new(Vec3::zeros()).pinned())
        .unwrap();
    scene
        .add_particle(Particle::new(Vec3::new(0.0, -1.0, 0.0)).with_mass(0.1))
        .unwrap();
    scene
        .add_spring(Spring::new(0, 1, 1e3).with_damping(0.5))
        .unwrap();
    let integrators: [Box<dyn Integrator>; 2] = [
        Box::new(BackwardEuler::default()),
        Box::new(ImplicitMidpoint::default()),
    ];
    for integrator in integrators {
        let name = integrator.name();
        let mut sim = Simulation::with_boxed(scene.clone(), integrator);
        // An unconverged step is an error with the default options.
        sim.advance(1e-2, 1000)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// Newton iterations over 30 steps of `scene` at dt = 1/60 s with `hessian`, and the
/// statistics of the run (every step must converge).
fn iterations(scene: &Scene, hessian: Hessian) -> mote::StepStats {
    let options = NewtonOptions {
        hessian,
        ..Default::default()
    };
    let mut sim = Simulation::new(scene.clone(), BackwardEuler::new(options));
    sim.advance(1.0 / 60.0, 30).unwrap()
}

/// The default Newton (`exact`, its statistics on `scene`) takes at most two thirds of the
/// iterations of the projected quasi-Newton matrix on the same run.
fn at_most_two_thirds_of_projected(scene: &Scene, exact: &mote::StepStats) {
    let projected = iterations(scene, Hessian::Projected);
    assert!(
        3 * exact.newton_iterations <= 2 * projected.newton_iterations,
        "{} against {} Newton iterations",
        exact.newton_iterations,
        projected.newton_iterations
    );
}

/// cloth-32 at k = 1e3 buckles as it falls: the exact Newton matrix is indefinite, and the
/// projected one's factor preconditions Newton–CG on it. Every step converges, and the
/// Newton–CG directions take far fewer iterations than the projected (quasi-Newton) matrix
/// alone: measured 9.5 against 24.9 per step. Two thirds fails if the inner iteration stops
/// helping, and leaves room for the rounding-level changes of the path through this
/// nonconvex problem that a different build makes.
#[test]
fn buckling_cloth_32_converges_in_every_step() {
    let scene = problems::cloth(32, 1e3).unwrap();
    let exact = iterations(&scene, Hessian::ExactWithFallback);
    assert!(exact.projection_fallbacks > 0 && exact.linear_iterations > 0);
    at_most_two_thirds_of_projected(&scene, &exact);
}

/// Strong dampers next to light masses (cloth-20, c = 1 N s/m, so `dt c / m` = 67): the
/// dampers' directions turn with the positions, which the incremental potential holds fixed.
/// The Newton operator includes that derivative (without it, 5 of these 30 steps ran past 200
/// iterations); the projected quasi-Newton matrix does not. Measured 6.1 against 11.6
/// iterations per step; two thirds fails if the derivative is dropped.
#[test]
fn strongly_damped_cloth_converges_in_every_step() {
    let scene = problems::damped_cloth(20, 1e3, 1.0).unwrap();
    let exact = iterations(&scene, Hessian::ExactWithFallback);
    at_most_two_thirds_of_projected(&scene, &exact);
}

/// Far from the origin a very stiff spring's round-off floor (64 eps times the size of the
/// residual's terms, here 0.47 m/s) exceeds the whole residual of gravity (h g = 0.163 m/s).
/// Newton must still take its step: a pendulum released level drops by h^2 g in its first
/// backward Euler step, less the rod's geometric correction of relative size
/// (h^2 g / l)^2 / 2 = 3.7e-6, instead of hanging in the air as it did when the floor stopped
/// the iteration before it began (0 iterations, no drop).
#[test]
fn a_stiff_pendulum_far_from_the_origin_falls() {
    let far = 1e6;
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    let anchor = Particle::new(Vec3::new(far, 0.0, 0.0)).pinned();
    scene.add_particle(anchor).unwrap();
    let bob = Particle::new(Vec3::new(far + 1.0, 0.0, 0.0));
    scene.add_particle(bob).unwrap();
    scene.add_spring(Spring::new(0, 1, 1e9)).unwrap();
    let dt = 1.0 / 60.0;
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let stats = sim.step(dt).unwrap();
    let drop = -sim.state().positions()[1].y;
    let free_fall = dt * dt * 9.8;
    assert!(stats.newton_iterations >= 1);
    // Measured 3.7e-6 below free fall: the rod's correction; 1e-5 bounds it.
    assert!(
        (drop - free_fall).abs() <= 1e-5 * free_fall,
        "drop {drop:e}"
    );
}

/// The hanging stiff chain (k = 1e5, m = 0.01) settling at a small step, 1e-4 s: near rest the
/// energy changes are at the rounding of the spring energies (|f| eps |y|), which the line
/// search must recognise; before it did, step 917 ran out of iterations.
#[test]
fn stiff_chain_settling_at_a_small_step_converges_in_every_step() {
    let scene = problems::chain(20, 1e5, 0.01, 0.01, 0.05).unwrap();
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    // An unconverged step is an error with the default options.
    sim.advance(1e-4, 10_000).unwrap();
}

/// A net of structural springs alone (20 x 20 particles of 1/400 kg, k = 1e9, pinned at two
/// corners like cloth-N, no shear or bend springs) at dt = 1/60 s. With each spring's
/// transverse stiffness taken at the tension its length gives, Newton took 315, 239 and 245
/// iterations in the first three steps (the lengths an iterate overshoots to make that
/// stiffness far too large); at the tension the linearisation predicts, 143, 6 and 7
/// (measured). So the later steps take under a tenth of the first one's iterations, which
/// fails with the former (a ratio of 0.76). The net must also barely stretch, and fall, held
/// only at its corners.
#[test]
fn a_stiff_structural_net_converges_in_every_step() {
    let n = 20;
    let k = 1e9;
    let spacing = 1.0 / (n - 1) as f64;
    let mut scene = Scene::new();
    scene.set_gravity(problems::GRAVITY).unwrap();
    for i in 0..n {
        for j in 0..n {
            let position = Vec3::new(i as f64 * spacing, 1.0, j as f64 * spacing);
            let mut particle = Particle::new(position).with_mass(1.0 / (n * n) as f64);
            if j == 0 && (i == 0 || i == n - 1) {
                particle = particle.pinned();
            }
            scene.add_particle(particle).unwrap();
        }
    }
    for i in 0..n {
        for j in 0..n {
            if i + 1 < n {
                scene
                    .add_spring(Spring::new(i * n + j, (i + 1) * n + j, k))
                    .unwrap();
            }
            if j + 1 < n {
                scene
                    .add_spring(Spring::new(i * n + j, i * n + j + 1, k))
                    .unwrap();
            }
        }
    }
    let steps = 3;
    let dt = 1.0 / 60.0;
    let mut sim = Simulation::new(scene.clone(), BackwardEuler::default());
    let counts: Vec<u64> = (0..steps)
        .map(|_| {
            sim.step(dt)
                .unwrap_or_else(|e| panic!("{e}"))
                .newton_iterations
        })
        .collect();
    println!("Newton iterations per step: {counts:?}");
    assert!(
        counts[1..].iter().all(|&c| 10 * c < counts[0]),
        "{counts:?}"
    );
    let x = sim.state().positions();
    let strain = scene
        .springs()
        .map(|s| ((x[s.a] - x[s.b]).norm() * (n - 1) as f64 - 1.0).abs())
        .fold(0.0, f64::max);
    let drop = 1.0 - x.iter().map(|p| p.y).sum::<f64>() / x.len() as f64;
    println!("largest strain {strain:e}, centre of mass dropped {drop:e} m");
    // Measured 6.2e-7: the springs at the pins hold their neighbours' weight at a small angle,
    // so their tension is many times that weight; 1e-5 still means inextensible.
    assert!(strain < 1e-5, "largest strain {strain:e}");
    // Backward Euler's free fall over 3 steps is 6 g dt^2 = 0.0163 m (measured 0.0153): the
    // pins can only hold the net back, and two corners cannot hold back half of it.
    let free_fall = 6.0 * 9.8 * dt * dt;
    assert!(drop > 0.5 * free_fall && drop < free_fall, "drop {drop:e}");
}

/// The accuracy bound of a default step: the position correction one more projected Newton
/// iteration would make (`StepStats::error_estimate`) is at most 1e-6 of the smallest rest
/// length, in every step of cloth-20 from soft to very stiff springs; the default stopping
/// rule measures that bound before it stops, so no step may exceed it.
#[test]
fn every_default_step_meets_the_position_bound() {
    for k in [1e3, 1e7, 1e9] {
        measured_steps(20, k, 1.0 / 60.0, 30);
    }
}

/// Cells of the stability report where backward Euler's Newton gave up in its first step
/// (2000 iterations): a flat stiff cloth at a long step, which must fall half a metre while
/// its springs barely stretch. The first two converge since the tensions are taken from the
/// lengths after a line search that cut the step below a tenth (see
/// `integrate/newton/tensions.rs`), or after 1000 iterations by continuation in stiffness;
/// the stiffest ones only by continuation (`integrate/newton/continuation.rs`).
#[test]
fn a_stiff_cloth_at_a_long_step_converges() {
    for (k, dt) in [
        (1e8, 1.0),
        (1e10, 0.1),
        (1e10, 1.0),
        (1e12, 0.1),
        (1e12, 1.0),
    ] {
        let scene = problems::cloth(8, k).unwrap();
        let mut sim = Simulation::new(scene, BackwardEuler::default());
        let stats = sim
            .step(dt)
            .unwrap_or_else(|e| panic!("k = {k:e}, dt = {dt}: {e}"));
        assert!(stats.converged);
        // It fell, by less than free fall: backward Euler from rest moves a free particle by
        // g dt^2, and the springs hanging from the pins only hold the cloth up.
        let positions = sim.state().positions();
        let drop = positions.iter().map(|p| 1.0 - p.y).sum::<f64>() / positions.len() as f64;
        let free_fall = 9.8 * dt * dt;
        assert!(
            drop > 0.1 * free_fall.min(1.0) && drop < free_fall,
            "k = {k:e}, dt = {dt}: mean drop {drop} m"
        );
    }
}

/// The stiffest cloth cells, step by step, through continuation in stiffness: each step meets
/// the position bound (read through the exposed estimate), the springs keep their rest
/// lengths, and backward Euler's energy does not grow.
#[test]
fn the_stiffest_cloth_converges_by_continuation_in_stiffness() {
    let options = NewtonOptions {
        estimate_error: true,
        ..Default::default()
    };
    for (k, dt) in [(1e10, 1.0), (1e12, 0.1)] {
        let scene = problems::cloth(8, k).unwrap();
        let rest: Vec<(usize, usize, f64)> = scene
            .springs()
            .map(|s| (s.a, s.b, s.rest_length.unwrap()))
            .collect();
        let l_min = rest.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
        let mut sim = Simulation::new(scene, BackwardEuler::new(options));
        for step in 1..=2 {
            let before = sim.energy().total();
            let stats = sim
                .step(dt)
                .unwrap_or_else(|e| panic!("k = {k:e}, dt = {dt}, step {step}: {e}"));
            assert!(
                stats.converged && stats.continuation_stages > 0,
                "{stats:?}"
            );
            // The bound of the default stopping rule: 1e-6 of the smallest rest length.
            let error = stats.error_estimate.unwrap();
            assert!(
                error <= 1e-6 * l_min,
                "k = {k:e}, step {step}: error {error:e} m"
            );
            // Measured: strains of 5e-9 to 2e-8 (tensions of 100 N at k = 1e10). The position
            // error the rule allows, 1e-6 l_min at each end, could add 2e-6; a spring
            // stretched by 1e-5 would hold 1e5 N, a wrong step.
            let x = sim.state().positions();
            let strain = rest
                .iter()
                .map(|&(a, b, l)| ((x[a] - x[b]).norm() / l - 1.0).abs())
                .fold(0.0, f64::max);
            assert!(strain < 1e-5, "k = {k:e}, step {step}: strain {strain:e}");
            // Backward Euler dissipates: the total energy falls (to its rounding: the spring
            // energy of strains near 1e-10 at these stiffnesses is below 1e-6 J).
            let after = sim.energy().total();
            assert!(
                after <= before + 1e-6,
                "k = {k:e}, step {step}: {before} -> {after} J"
            );
        }
    }
}

/// At small steps backward Euler's step is solved by simplified Newton on the matrix the last
/// step's error measurement factorised, and measured before it is taken: cloth-8 at
/// dt = 1 ms, 100 steps from rest, one factorisation per step (the measurement's) and one
/// at the start, every step within the position bound of 1e-6 of the smallest rest length.
#[test]
fn small_backward_euler_steps_take_one_factorisation_each() {
    let steps = measured_steps(8, 1e3, 1e-3, 100);
    let factorizations: u64 = steps.iter().map(|s| s.factorizations).sum();
    assert_eq!(factorizations, 101);
}

/// `steps` default backward Euler steps of `dt` on cloth-`n` at stiffness `k`, from rest, each
/// asserted converged and within the position bound of 1e-6 of the smallest rest length
/// (read through `StepStats::error_estimate`, asked for); their statistics.
fn measured_steps(n: usize, k: f64, dt: f64, steps: usize) -> Vec<mote::StepStats> {
    measured_run(n, k, dt, steps, false)
}

/// [`measured_steps`] with `NewtonOptions::reuse_factor` set to `reuse_factor`.
fn measured_run(
    n: usize,
    k: f64,
    dt: f64,
    steps: usize,
    reuse_factor: bool,
) -> Vec<mote::StepStats> {
    let smallest_rest_length = 1.0 / (n - 1) as f64;
    let options = NewtonOptions {
        estimate_error: true,
        reuse_factor,
        ..Default::default()
    };
    let scene = problems::cloth(n, k).unwrap();
    let mut sim = Simulation::new(scene, BackwardEuler::new(options));
    (1..=steps)
        .map(|step| {
            let stats = sim.step(dt).unwrap();
            let error = stats.error_estimate.expect("asked for");
            assert!(
                stats.converged && error <= 1e-6 * smallest_rest_length,
                "cloth-{n}, k = {k:e}, dt = {dt}, step {step}: error {error:e} m"
            );
            stats
        })
        .collect()
}

/// A simplified solve stops only once its last correction is itself within the position
/// bound, not on the rate of its first two corrections alone (the first holds the step's
/// whole motion, and the rate it gives is no guide to the next ones): cloth-20 at dt = 3 ms,
/// 12 steps from rest. Stopped on the rate alone, the measurement refused 6 of the 12 steps
/// and each paid the full iteration (30 factorisations in all); now at most 2 are refused,
/// and every step is within the bound.
#[test]
fn a_simplified_solve_stops_on_its_last_correction() {
    let steps = measured_steps(20, 1e3, 3e-3, 12);
    let simplified = steps.iter().filter(|s| s.newton_iterations == 0).count();
    assert!(simplified >= 10, "{simplified} of 12 steps");
}

/// The simplified solve's first matrix is the same whether the last step's measurement left
/// it factorised or a resumed run factorises it anew: a run resumed from its state after 10
/// steps (a new simulation, no factor held) ends where the uninterrupted run does, bit for
/// bit, at a small step (where the simplified solves converge) and at the bench's (where the
/// full iteration solves most steps).
#[test]
fn a_resumed_backward_euler_run_continues_bit_for_bit() {
    for (k, dt) in [(1e3, 1e-3), (1e5, 1e-3), (1e3, 1.0 / 60.0)] {
        let make = || Simulation::new(problems::cloth(8, k).unwrap(), BackwardEuler::default());
        let mut whole = make();
        whole.advance(dt, 20).unwrap();
        let mut first = make();
        first.advance(dt, 10).unwrap();
        let mut resumed = make();
        resumed.set_state(first.state().clone()).unwrap();
        resumed.advance(dt, 10).unwrap();
        let (a, b) = (resumed.state(), whole.state());
        assert_eq!(a.positions(), b.positions(), "k = {k:e}, dt = {dt}");
        assert_eq!(a.velocities(), b.velocities(), "k = {k:e}, dt = {dt}");
    }
}

/// The factor a step's measurement leaves is of the matrix `M - h D - h^2 K` at that step's
/// `h`: a step of another size factorises its own at its start. cloth-8 at dt = 1 ms for 10
/// steps, then steps of 2 ms and 0.5 ms: each of those takes two factorisations (its start's
/// and its measurement's, against one in a step of unchanged size) and lands where a new
/// simulation started from the same state (no factor held) does, bit for bit; a held factor
/// of the old `h` would have led the simplified iteration elsewhere.
#[test]
fn a_held_factor_is_refactorised_when_dt_changes() {
    let make = || Simulation::new(problems::cloth(8, 1e3).unwrap(), BackwardEuler::default());
    refactorised_when_dt_changes(make, 1e-3, (1, 2));
}

/// Runs `make()` for 10 steps of `dt`, then one more, which takes `factorizations.0`; then
/// steps of `2 dt` and `dt / 2`, each of which takes `factorizations.1` and lands where a new
/// simulation from `make` started from the same state does, bit for bit.
fn refactorised_when_dt_changes(
    make: impl Fn() -> Simulation,
    dt: f64,
    factorizations: (u64, u64),
) {
    let mut run = make();
    run.advance(dt, 10).unwrap();
    assert_eq!(
        run.step(dt).unwrap().factorizations,
        factorizations.0,
        "unchanged dt"
    );
    for dt in [2.0 * dt, 0.5 * dt] {
        let mut fresh = make();
        fresh.set_state(run.state().clone()).unwrap();
        let expected = fresh.step(dt).unwrap();
        let stats = run.step(dt).unwrap();
        assert_eq!(stats.factorizations, factorizations.1, "dt = {dt}");
        assert_eq!(stats.factorizations, expected.factorizations, "dt = {dt}");
        assert_eq!(
            run.state().positions(),
            fresh.state().positions(),
            "dt = {dt}"
        );
        assert_eq!(
            run.state().velocities(),
            fresh.state().velocities(),
            "dt = {dt}"
        );
    }
}

/// Factor reuse (`NewtonOptions::reuse_factor`) on the scene it is for: a soft block hanging
/// from its top face (`problems::hanging_block`, 216 particles, a jelly at k = 10), released
/// at rest, 30 steps of 1/60 s. With reuse the whole run takes one factorisation (the first
/// step's start), against one per step and one more without (31: each step's measurement
/// factorises the matrix at its end); every step is measured within the position bound of
/// 1e-6 of the smallest rest length; and the two runs end within that bound, summed over the
/// steps and both runs, of each other (measured: 1.5e-9 m, against 1.7e-6 m).
#[test]
fn a_reused_factor_serves_a_hanging_block_for_many_steps() {
    let n = 6;
    let bound = 1e-6 * problems::BLOCK_SIDE / (n - 1) as f64;
    let steps = 30;
    let run = |reuse_factor: bool| {
        let options = NewtonOptions {
            estimate_error: true,
            reuse_factor,
            ..Default::default()
        };
        let scene = problems::hanging_block(n, 10.0).unwrap();
        let mut sim = Simulation::new(scene, BackwardEuler::new(options));
        let mut factorizations = 0;
        for step in 1..=steps {
            let stats = sim.step(1.0 / 60.0).unwrap();
            let error = stats.error_estimate.expect("asked for");
            assert!(
                stats.converged && error <= bound,
                "reuse {reuse_factor}, step {step}: error {error:e} m"
            );
            factorizations += stats.factorizations;
        }
        (factorizations, sim.state().positions().to_vec())
    };
    let (without, plain) = run(false);
    let (with, reused) = run(true);
    assert_eq!((without, with), (steps as u64 + 1, 1));
    let apart = plain
        .iter()
        .zip(&reused)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(apart <= 2.0 * steps as f64 * bound, "{apart:e} m apart");
    // The block moved: its bottom sagged by millimetres, 1e4 times the bound.
    let low = reused.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    assert!(low < 1.0 - 1e-3, "lowest particle at {low} m");
}

/// A factor held under reuse is of the matrix at one `h`: a step of another size factorises
/// its own at its start (one factorisation, which its measurement then reuses) and lands
/// where a new simulation started from the same state does, bit for bit; the held factor of
/// the old `h` would have led the iteration elsewhere.
#[test]
fn a_reused_factor_is_refactorised_when_dt_changes() {
    let options = NewtonOptions {
        reuse_factor: true,
        ..Default::default()
    };
    let make = || {
        Simulation::new(
            problems::hanging_block(5, 10.0).unwrap(),
            BackwardEuler::new(options),
        )
    };
    refactorised_when_dt_changes(make, 1e-2, (0, 1));
}

/// Factor reuse converges where the other solver options must: on the stiff chain (k = 1e8,
/// 20 links of 5 cm, dt = 1/60 s, 60 steps from rest length), which ends at its static
/// equilibrium, each spring stretched by the weight below it (to 1e-9 m, the steps' bound
/// being 5e-8 m: 1e-16 measured, on one factorisation in all); and on cloth-12 falling onto
/// the sphere with its colliders (40 steps), where the contacts change the matrix from step to
/// step and the held factor is given up (240 factorisations, measured). Every step converged
/// within the position bound, measured.
#[test]
fn a_reused_factor_converges_on_the_stiff_chain_and_on_cloth_on_a_sphere() {
    let options = NewtonOptions {
        estimate_error: true,
        reuse_factor: true,
        ..Default::default()
    };
    let (chain, cloth) = common::converges_on_the_stiff_chain_and_cloth_on_a_sphere(options);
    println!("{chain} factorisations on the chain, {cloth} on the cloth on the sphere");
}

/// Where a factor kept from earlier steps no longer serves, the step tries the matrix at its
/// own start before the full iteration, as without reuse: cloth-32 at dt = 1 ms, 20 steps
/// from rest, never needs the full iteration (before that retry, 4 steps took it, with 7
/// factorisations in all) and takes 4 factorisations against 21 without reuse (measured),
/// every step within the position bound.
#[test]
fn a_stale_factor_gives_way_to_the_steps_own_before_the_full_iteration() {
    let mut total = mote::StepStats::default();
    for stats in measured_run(32, 1e3, 1e-3, 20, true) {
        total += stats;
    }
    assert_eq!(total.newton_iterations, 0, "{total:?}");
    assert!(
        total.factorizations <= 5,
        "{} factorisations",
        total.factorizations
    );
}

/// Where kept factors keep failing, reuse pauses (twice as long after each failure) instead
/// of paying a failed try in every step: cloth-20 at dt = 3 ms, 40 steps from rest, where a
/// factor rarely outlives its step. With reuse the run takes no more factorisations than
/// without and at most 20 more simplified iterations (measured: 105 against 106, and 164
/// against 152; without the pause, 189).
#[test]
fn reuse_pauses_where_kept_factors_fail() {
    let run = |reuse_factor: bool| {
        let mut total = mote::StepStats::default();
        for stats in measured_run(20, 1e3, 3e-3, 40, reuse_factor) {
            total += stats;
        }
        total
    };
    let (without, with) = (run(false), run(true));
    assert!(
        with.factorizations <= without.factorizations,
        "{} against {}",
        with.factorizations,
        without.factorizations
    );
    assert!(
        with.simplified_iterations <= without.simplified_iterations + 20,
        "{} against {}",
        with.simplified_iterations,
        without.simplified_iterations
    );
}

//! cloth-N (`shared/scenes/cloth.md`): explicit stepping in ns per particle-step, implicit
//! stepping in ms per step (Newton to 1e-8 and the one-iteration linearised variant, with
//! sparse Cholesky and with conjugate gradients). After the timings, one 30-step run per
//! implicit variant prints Newton iterations per step and the assembly / factorisation /
//! solve split from `StepStats`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mote::{
    BackwardEuler, ForwardEuler, Integrator, LinearSolver, NewtonOptions, State, SymplecticEuler,
    problems,
};

const IMPLICIT_DT: f64 = 1.0 / 60.0;
const EXPLICIT_DT: f64 = 1e-5;

/// Steps per explicit run (`shared/scenes/cloth.md`): each timed iteration is one run from the
/// initial state, so forward Euler (unstable on undamped modes) stays finite.
const EXPLICIT_STEPS: u64 = 200;

fn explicit(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth/explicit");
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    for n in [100, 316] {
        let scene = problems::cloth(n, 1e3).unwrap();
        // Throughput in particle-steps: 1 / (elements per second) is ns per particle-step.
        group.throughput(Throughput::Elements(
            scene.particle_count() as u64 * EXPLICIT_STEPS,
        ));
        for (name, mut method) in [
            (
                "symplectic_euler",
                Box::new(SymplecticEuler::new()) as Box<dyn Integrator>,
            ),
            ("forward_euler", Box::new(ForwardEuler::new())),
        ] {
            method.prepare(&scene);
            let initial = scene.initial_state();
            let (mut state, mut next) = (initial.clone(), initial.clone());
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| {
                    state.clone_from(&initial);
                    for _ in 0..EXPLICIT_STEPS {
                        method.step(&scene, &state, &mut next, EXPLICIT_DT).unwrap();
                        std::mem::swap(&mut state, &mut next);
                    }
                })
            });
        }
    }
    group.finish();
}

fn implicit_variants() -> [(&'static str, NewtonOptions); 3] {
    let cg = LinearSolver::ConjugateGradient {
        tolerance: 1e-6,
        max_iterations: 500,
    };
    [
        ("newton_cholesky", NewtonOptions::default()),
        (
            "newton_cg",
            NewtonOptions {
                linear_solver: cg,
                ..Default::default()
            },
        ),
        ("linearized_cholesky", NewtonOptions::linearized()),
    ]
}

/// The states of a 30-step run from rest, so each timed step starts from a realistic state.
fn trajectory(scene: &mote::Scene) -> Vec<State> {
    let mut method = BackwardEuler::default();
    let mut states = vec![scene.initial_state()];
    for _ in 0..30 {
        let mut next = states[0].clone();
        method
            .step(scene, states.last().unwrap(), &mut next, IMPLICIT_DT)
            .unwrap();
        states.push(next);
    }
    states
}

fn implicit(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth/backward_euler");
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    for n in [32, 100] {
        let scene = problems::cloth(n, 1e3).unwrap();
        let states = trajectory(&scene);
        for (name, options) in implicit_variants() {
            let mut method = BackwardEuler::new(options);
            method.prepare(&scene);
            let mut next = scene.initial_state();
            let mut k = 0;
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| {
                    k = (k + 1) % 30;
                    black_box(
                        method
                            .step(&scene, &states[k], &mut next, IMPLICIT_DT)
                            .unwrap(),
                    );
                })
            });
        }
    }
    group.finish();
    // The split of one 30-step run per variant.
    for n in [32, 100] {
        let scene = problems::cloth(n, 1e3).unwrap();
        for (name, options) in implicit_variants() {
            let mut method = BackwardEuler::new(options);
            method.prepare(&scene);
            let (mut state, mut next) = (scene.initial_state(), scene.initial_state());
            let mut total = mote::StepStats::default();
            for _ in 0..30 {
                total += method.step(&scene, &state, &mut next, IMPLICIT_DT).unwrap();
                std::mem::swap(&mut state, &mut next);
            }
            let per_step = |d: Duration| d.as_secs_f64() * 1e3 / 30.0;
            println!(
                "cloth-{n} {name}: {:.2} Newton iterations/step, {:.1} CG iterations/step; ms/step: assembly {:.3}, factorisation {:.3}, solve {:.3}",
                total.newton_iterations as f64 / 30.0,
                total.linear_iterations as f64 / 30.0,
                per_step(total.assembly_time),
                per_step(total.factorization_time),
                per_step(total.solve_time),
            );
        }
    }
}

criterion_group!(benches, explicit, implicit);
criterion_main!(benches);

//! cloth-N (`shared/scenes/cloth.md`): explicit stepping in ns per particle-step, implicit
//! stepping in ms per step (Newton to 1e-8 and the one-iteration linearised variant, with
//! sparse Cholesky and with conjugate gradients). Before each implicit timing, one 30-step
//! run prints Newton iterations per step and the assembly / factorisation / solve split from
//! `StepStats`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mote::{
    BackwardEuler, ForwardEuler, Integrator, LinearSolver, NewtonOptions, State, SymplecticEuler,
    problems,
};

const IMPLICIT_DT: f64 = 1.0 / 60.0;
/// The explicit step of `shared/scenes/cloth.md`, 1e-5 s, capped at half the stability limit
/// `2/w_max`, `w_max ~ sqrt(17.7 k (N-1) N^2)`: at N = 316 the limit is about 5e-6 s and
/// symplectic Euler at 1e-5 s diverges (mote reports it). The cost of a step does not depend
/// on dt.
fn explicit_dt(n: usize, k: f64) -> f64 {
    let n = n as f64;
    let omega_max = (17.7 * k * (n - 1.0) * n * n).sqrt();
    (1e-5f64).min(1.0 / omega_max)
}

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
        let dt = explicit_dt(n, 1e3);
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
                        method.step(&scene, &state, &mut next, dt).unwrap();
                        std::mem::swap(&mut state, &mut next);
                    }
                })
            });
        }
    }
    group.finish();
}

/// The implicit variants. Unconverged steps are accepted (and counted in the printed split):
/// Newton with Cholesky converges in every step of cloth-32 and cloth-100, but CG's inexact
/// solves need not, and the benchmark must still time them.
fn implicit_variants() -> [(&'static str, NewtonOptions); 3] {
    let cg = LinearSolver::ConjugateGradient {
        tolerance: 1e-6,
        max_iterations: 500,
    };
    [
        (
            "newton_cholesky",
            NewtonOptions {
                accept_unconverged: true,
                ..Default::default()
            },
        ),
        (
            "newton_cg",
            NewtonOptions {
                linear_solver: cg,
                accept_unconverged: true,
                ..Default::default()
            },
        ),
        ("linearized_cholesky", NewtonOptions::linearized()),
    ]
}

/// The states of a 30-step run from rest, so each timed step starts from a realistic state.
fn trajectory(scene: &mote::Scene) -> Vec<State> {
    let mut method = BackwardEuler::new(implicit_variants()[0].1);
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

/// Newton iterations per step and the assembly / factorisation / solve split of one 30-step
/// run from rest.
fn print_split(scene: &mote::Scene, n: usize, name: &str, options: NewtonOptions) {
    let mut method = BackwardEuler::new(options);
    method.prepare(scene);
    let (mut state, mut next) = (scene.initial_state(), scene.initial_state());
    let mut total = mote::StepStats::default();
    let mut unconverged = 0;
    for _ in 0..30 {
        let stats = method.step(scene, &state, &mut next, IMPLICIT_DT).unwrap();
        unconverged += u32::from(!stats.converged);
        total += stats;
        std::mem::swap(&mut state, &mut next);
    }
    let per_step = |d: Duration| d.as_secs_f64() * 1e3 / 30.0;
    println!(
        "cloth-{n} {name}: {:.2} Newton iterations/step ({unconverged} of 30 steps unconverged), {:.1} CG iterations/step; ms/step: assembly {:.3}, factorisation {:.3}, solve {:.3}",
        total.newton_iterations as f64 / 30.0,
        total.linear_iterations as f64 / 30.0,
        per_step(total.assembly_time),
        per_step(total.factorization_time),
        per_step(total.solve_time),
    );
}

/// Implicit steps at N = 32 and 100. The trajectory the steps start from, and the printed
/// split, are computed only for the benchmarks a filter selects. Newton with CG is left out at
/// N = 100: a step takes about 30 s there (measured), against about 9 s with Cholesky.
fn implicit(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth/backward_euler");
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    for n in [32, 100] {
        let scene = problems::cloth(n, 1e3).unwrap();
        let states = std::cell::OnceCell::new();
        for (name, options) in implicit_variants() {
            if n > 32 && name == "newton_cg" {
                continue;
            }
            let mut method = BackwardEuler::new(options);
            method.prepare(&scene);
            let mut next = scene.initial_state();
            let mut k = 0;
            let mut split_printed = false;
            group.bench_function(BenchmarkId::new(name, n), |b| {
                if !split_printed {
                    print_split(&scene, n, name, options);
                    split_printed = true;
                }
                let states = states.get_or_init(|| trajectory(&scene));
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
}

criterion_group!(benches, explicit, implicit);
criterion_main!(benches);

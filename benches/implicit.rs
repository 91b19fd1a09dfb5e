//! Implicit steps at scale (issue 12): backward Euler on cloth-N (`shared/scenes/cloth.md`)
//! at dt = 1/60 s, for each N, k and Newton variant one run of `MOTE_BENCH_STEPS` steps (30)
//! from rest, printed as a Markdown table: the median and mean wall time per step, and per
//! step the Newton iterations, factorisations (each also one solve), CG iterations (each one
//! more solve with the factor), the worst position error the steps left relative to the
//! smallest rest length (`StepStats::error_estimate`), how many steps converged, and the
//! mean time per step in assembly, factorisation (failed attempts included) and solves
//! (`StepStats::assembly_time`, `factorization_time`, `solve_time`): the split
//! `shared/scenes/cloth.md` asks for.
//!
//! `MOTE_BENCH_SCENE` (`cloth`, the default, or `block`: `problems::hanging_block`, a soft
//! lattice block hanging from its top face, for factor reuse), `MOTE_BENCH_N` (default
//! `32,100`: the cloth's or the block's side in particles), `MOTE_BENCH_K` (default
//! `1e3,1e5,1e7,1e9`) and `MOTE_BENCH_VARIANTS` (default `default,residual,linearized`)
//! choose the cells. The variants:
//! - `default`: `NewtonOptions::default()`, the position rule (1e-6 of the smallest rest
//!   length, measured before the step stops);
//! - `residual`: the stopping rule before issue 12, a relative residual of 1e-8 with no
//!   position rule (its error is measured after each step: one more assembly, factorisation
//!   and solve, inside the time);
//! - `linearized`: one iteration (Baraff–Witkin), error measured after the step;
//! - `linearized_unmeasured`: `NewtonOptions::linearized()` as a user gets it, with no error
//!   measurement (one factorisation fewer per step): the time a linearised step costs;
//! - `linearized_mixed`: `linearized_unmeasured` with `LinearSolver::MixedPrecisionCholesky`
//!   (the factorisation in single precision, solves refined in double);
//! - `mixed`: `default` with `LinearSolver::MixedPrecisionCholesky`;
//! - `reuse`: `default` with `NewtonOptions::reuse_factor` (the factor held across steps, each
//!   step's error measured by conjugate gradients on it);
//! - `midpoint`: implicit midpoint with `default`'s options (the bench scene's second implicit
//!   method; its Newton solves for the midpoint velocity, and the error is that solve's).
//!
//! Criterion is not used here: a step takes from milliseconds to many seconds, and the
//! counters matter as much as the time.

mod common;

use common::list;
use std::time::Instant;

use mote::{BackwardEuler, ImplicitMidpoint, Integrator, LinearSolver, NewtonOptions, problems};

const DT: f64 = 1.0 / 60.0;

fn variant(name: &str) -> NewtonOptions {
    let measured = NewtonOptions {
        accept_unconverged: true,
        estimate_error: true,
        ..Default::default()
    };
    match name {
        "default" => measured,
        "residual" => NewtonOptions {
            position_tolerance: 0.0,
            tolerance: 1e-8,
            ..measured
        },
        "linearized" => NewtonOptions {
            estimate_error: true,
            ..NewtonOptions::linearized()
        },
        "linearized_unmeasured" => NewtonOptions::linearized(),
        "linearized_mixed" => NewtonOptions {
            linear_solver: LinearSolver::MixedPrecisionCholesky,
            ..NewtonOptions::linearized()
        },
        "mixed" => NewtonOptions {
            linear_solver: LinearSolver::MixedPrecisionCholesky,
            ..measured
        },
        "reuse" => NewtonOptions {
            reuse_factor: true,
            ..measured
        },
        "midpoint" => measured,
        other => panic!("MOTE_BENCH_VARIANTS: unknown variant {other:?}"),
    }
}

/// The method a variant runs: implicit midpoint for `midpoint`, backward Euler otherwise.
fn method(name: &str) -> Box<dyn Integrator> {
    let options = variant(name);
    if name == "midpoint" {
        Box::new(ImplicitMidpoint::new(options))
    } else {
        Box::new(BackwardEuler::new(options))
    }
}

fn main() {
    let block = match std::env::var("MOTE_BENCH_SCENE").as_deref() {
        Err(_) | Ok("cloth") => false,
        Ok("block") => true,
        Ok(other) => panic!("MOTE_BENCH_SCENE: unknown scene {other:?} (cloth or block)"),
    };
    let sizes: Vec<usize> = list("MOTE_BENCH_N", "32,100");
    let stiffnesses: Vec<f64> = list("MOTE_BENCH_K", "1e3,1e5,1e7,1e9");
    let variants: Vec<String> = list("MOTE_BENCH_VARIANTS", "default,residual,linearized");
    let steps: usize = list("MOTE_BENCH_STEPS", "30")[0];
    println!(
        "| scene | k [N] | variant | ms/step median | ms/step mean | Newton its/step | factorisations/step | CG its/step | worst error / l_min | converged | assembly / factorisation / solve, ms/step |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let (label, side) = if block {
            (format!("block-{n}"), problems::BLOCK_SIDE)
        } else {
            (format!("cloth-{n}"), 1.0)
        };
        let smallest_rest_length = side / (n - 1) as f64;
        for &k in &stiffnesses {
            let scene = if block {
                problems::hanging_block(n, k).expect("a valid block")
            } else {
                problems::cloth(n, k).expect("a valid cloth")
            };
            for name in &variants {
                let mut method = method(name);
                method.prepare(&scene);
                let (mut state, mut next) = (scene.initial_state(), scene.initial_state());
                let mut times = Vec::with_capacity(steps);
                let mut total = mote::StepStats::default();
                let mut converged = 0;
                let mut failed = None;
                for step in 1..=steps {
                    let started = Instant::now();
                    match method.step(&scene, &state, &mut next, DT) {
                        Ok(stats) => {
                            times.push(started.elapsed().as_secs_f64() * 1e3);
                            converged += usize::from(stats.converged);
                            total += stats;
                            std::mem::swap(&mut state, &mut next);
                        }
                        Err(e) => {
                            failed = Some(format!("step {step}: {e}"));
                            break;
                        }
                    }
                }
                let taken = times.len().max(1) as f64;
                let mean = times.iter().sum::<f64>() / taken;
                times.sort_by(f64::total_cmp);
                let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
                let per = |c: u64| c as f64 / taken;
                let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3 / taken;
                let worst = match total.error_estimate {
                    Some(e) => format!("{:.1e}", e / smallest_rest_length),
                    None => "not measured".to_string(),
                };
                println!(
                    "| {label} | {k:.0e} | {name} | {median:.1} | {mean:.1} | {:.2} | {:.2} | {:.1} | {worst} | {converged} of {steps}{} | {:.1} / {:.1} / {:.1} |",
                    per(total.newton_iterations),
                    per(total.factorizations),
                    per(total.linear_iterations),
                    failed.map(|f| format!(" ({f})")).unwrap_or_default(),
                    ms(total.assembly_time),
                    ms(total.factorization_time),
                    ms(total.solve_time),
                );
            }
        }
    }
}

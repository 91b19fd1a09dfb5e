//! A soft block hanging from its top face (`problems::hanging_block`), stepped with backward
//! Euler at 60 Hz twice: with the defaults, and with the factor held across steps
//! (`NewtonOptions::reuse_factor`). Prints what each run cost and how far apart they end;
//! exits with an error if a step missed its error bound or the runs differ by more than the
//! bounds allow.
//!
//! `cargo run --release --example hanging_block -- [N] [k] [seconds]`

use std::time::Instant;

use mote::{BackwardEuler, NewtonOptions, Simulation, StepStats, Vec3, problems};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(12), |a| a.parse())?;
    let k: f64 = args.next().map_or(Ok(10.0), |a| a.parse())?;
    let seconds: f64 = args.next().map_or(Ok(0.5), |a| a.parse())?;
    let scene = problems::hanging_block(n, k)?;
    println!(
        "block-{n}: {} particles, {} springs, k = {k:e} N, backward Euler at dt = 1/60 s",
        scene.particle_count(),
        scene.spring_count()
    );
    let dt = 1.0 / 60.0;
    let steps = (seconds / dt).round().max(1.0) as u64;
    // The default stopping rule's bound: 1e-6 of the smallest rest length.
    let bound = 1e-6 * problems::BLOCK_SIDE / (n - 1) as f64;
    let mut ends: Vec<Vec<Vec3>> = Vec::new();
    for reuse_factor in [false, true] {
        let options = NewtonOptions {
            estimate_error: true,
            reuse_factor,
            ..Default::default()
        };
        let mut sim = Simulation::new(scene.clone(), BackwardEuler::new(options));
        let started = Instant::now();
        let mut total = StepStats::default();
        for _ in 0..steps {
            let stats = sim.step(dt)?;
            let error = stats.error_estimate.unwrap_or(f64::INFINITY);
            if !(stats.converged && error <= bound) {
                return Err(format!("step {}: error {error:e} m", sim.state().step()).into());
            }
            total += stats;
        }
        let seconds = started.elapsed().as_secs_f64();
        let lowest = sim
            .state()
            .positions()
            .iter()
            .map(|x| x.y)
            .fold(f64::INFINITY, f64::min);
        println!(
            "reuse_factor = {reuse_factor}: {:.1} ms per step; factorisations {}; iterations: \
             Newton {}, simplified {}, CG {}; worst error {:.1e} m; lowest point y = \
             {lowest:.5} m",
            1e3 * seconds / steps as f64,
            total.factorizations,
            total.newton_iterations,
            total.simplified_iterations,
            total.linear_iterations,
            total.error_estimate.unwrap_or(0.0),
        );
        ends.push(sim.state().positions().to_vec());
    }
    let apart = ends[0]
        .iter()
        .zip(&ends[1])
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    // Each run leaves at most `bound` per step: their ends lie within twice the sum.
    let allowed = 2.0 * steps as f64 * bound;
    println!("the two runs end {apart:.1e} m apart (the bounds allow {allowed:.1e} m)");
    if apart > allowed {
        return Err("the runs differ by more than their error bounds allow".into());
    }
    Ok(())
}

//! A cloth hanging from two corners (cloth-N), stepped with backward Euler at 60 Hz.
//!
//! `cargo run --release --example hanging_cloth -- [N] [k] [seconds]`

use mote::{BackwardEuler, Simulation, problems};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(20), |a| a.parse())?;
    let k: f64 = args.next().map_or(Ok(1e3), |a| a.parse())?;
    let seconds: f64 = args.next().map_or(Ok(2.0), |a| a.parse())?;
    let scene = problems::cloth(n, k)?;
    println!(
        "cloth-{n}: {} particles, {} springs, k = {k:e} N, backward Euler at dt = 1/60 s",
        scene.particle_count(),
        scene.spring_count()
    );
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let dt = 1.0 / 60.0;
    let steps = (seconds / dt).round() as u64;
    let mut worst = 0;
    let mut total = mote::StepStats::default();
    for _ in 0..steps {
        let stats = sim.step(dt)?;
        worst = worst.max(stats.newton_iterations);
        total += stats;
    }
    let lowest = sim
        .state()
        .positions()
        .iter()
        .map(|x| x.y)
        .fold(f64::INFINITY, f64::min);
    let e = sim.energy();
    println!(
        "t = {:.2} s: lowest point y = {lowest:.4} m, energy {:.5} J",
        sim.state().time(),
        e.total()
    );
    println!(
        "Newton: {:.2} iterations/step on average, {worst} at most, {} projection fallbacks, {} backtracks",
        total.newton_iterations as f64 / steps as f64,
        total.projection_fallbacks,
        total.line_search_backtracks
    );
    Ok(())
}

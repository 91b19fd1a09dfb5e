//! A cloth (cloth-N without its pins) dropped on a sphere that stands on the ground, stepped
//! with backward Euler at 60 Hz; the collision pass runs after every Newton solve.
//!
//! `cargo run --release --example cloth_on_sphere -- [N] [k] [seconds]`
//!
//! Exits with an error if a particle ends inside the sphere or below the ground.

use mote::{BackwardEuler, Simulation, StepStats, problems};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(20), |a| a.parse())?;
    let k: f64 = args.next().map_or(Ok(1e3), |a| a.parse())?;
    let seconds: f64 = args.next().map_or(Ok(3.0), |a| a.parse())?;
    let scene = problems::cloth_on_sphere(n, k)?;
    let sphere = scene.colliders()[0].clone();
    println!(
        "cloth-{n} on a sphere: {} particles, {} springs, k = {k:e} N, backward Euler at dt = 1/60 s",
        scene.particle_count(),
        scene.spring_count()
    );
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let dt = 1.0 / 60.0;
    let steps = (seconds / dt).round() as u64;
    let mut total = StepStats::default();
    for step in 1..=steps {
        total += sim.step(dt)?;
        if step % 30 == 0 || step == steps {
            let x = sim.state().positions();
            let lowest = x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
            let on_ground = x.iter().filter(|p| p.y < 1e-6).count();
            println!(
                "t = {:.2} s: lowest y = {lowest:.4} m, {on_ground} particles on the ground",
                sim.state().time()
            );
        }
    }
    let t = sim.state().time();
    let deepest = sim
        .state()
        .positions()
        .iter()
        .map(|p| sphere.signed_distance(p, t))
        .fold(f64::INFINITY, f64::min);
    println!(
        "closest to the sphere: {deepest:.3e} m; {:.2} Newton iterations/step; {} contacts, {} time-of-impact queries, collision pass {:.3} ms/step",
        total.newton_iterations as f64 / steps as f64,
        total.contacts,
        total.time_of_impact_queries,
        total.collision_time.as_secs_f64() * 1e3 / steps as f64
    );
    if deepest < 0.0 || sim.state().positions().iter().any(|p| p.y < 0.0) {
        return Err("a particle ended inside a collider".into());
    }
    Ok(())
}

//! A chain of 20 particles hanging from a pinned anchor, released at rest length: it stretches,
//! oscillates, and the dampers settle it at the static sag `m g l / k` per spring.
//!
//! `cargo run --release --example hanging_chain`

use mote::{BackwardEuler, Simulation, problems};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (n, k, c, m, l) = (20, 1e4, 0.5, 0.01, 0.05);
    let scene = problems::chain(n, k, c, m, l)?;
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let e0 = sim.energy().total();
    let stats = sim.advance(1e-3, 5000)?;
    let bottom = sim.state().positions()[n].y;
    let expected = problems::chain_equilibrium(n, k, m, l)[n].y;
    println!(
        "chain of {n}, k = {k:e} N, after {:.1} s:",
        sim.state().time()
    );
    println!("  bottom at y = {bottom:.6} m (static equilibrium {expected:.6} m)");
    println!(
        "  energy {e0:.5} J -> {:.5} J, {:.2} Newton iterations per step",
        sim.energy().total(),
        stats.newton_iterations as f64 / stats.steps as f64
    );
    if (bottom - expected).abs() > 1e-4 {
        return Err(format!("chain did not settle: {bottom} vs {expected}").into());
    }
    Ok(())
}

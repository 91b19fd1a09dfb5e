//! A stiff spring (k = 1e8 N per unit strain) at a large step (dt = 1/60 s, w dt ~ 1e3):
//! explicit methods blow up (and say so); backward Euler damps the oscillation away; implicit
//! midpoint keeps it, and at this step (w dt ~ 500) its velocity jumps carry the particle past
//! the anchor now and then, where the 3-D spring is no longer linear and its energy is only
//! roughly kept (a factor of a few, printed below).
//!
//! `cargo run --release --example stiff_spring`

use mote::{
    BackwardEuler, ForwardEuler, ImplicitMidpoint, Integrator, Particle, Rk4, Scene, Simulation,
    Spring, SymplecticEuler, Vec3, VelocityVerlet,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scene = Scene::new();
    let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
    let bob = scene.add_particle(Particle::new(Vec3::new(1.01, 0.0, 0.0)).with_mass(0.1))?;
    scene.add_spring(Spring::new(anchor, bob, 1e8).with_rest_length(1.0))?;
    let dt = 1.0 / 60.0;
    let methods: Vec<Box<dyn Integrator>> = vec![
        Box::new(ForwardEuler::new()),
        Box::new(SymplecticEuler::new()),
        Box::new(VelocityVerlet::new()),
        Box::new(Rk4::new()),
        Box::new(BackwardEuler::default()),
        Box::new(ImplicitMidpoint::default()),
    ];
    println!(
        "k = 1e8 N, m = 0.1 kg, w = {:.0} rad/s, dt = 1/60 s",
        (1e8f64 / 0.1).sqrt()
    );
    for method in methods {
        let name = method.name();
        let mut sim = Simulation::with_boxed(scene.clone(), method);
        let e0 = sim.energy().total();
        match sim.advance(dt, 120) {
            Ok(stats) => {
                let e = sim.energy().total();
                println!(
                    "  {name:>18}: stable, E(2 s)/E(0) = {:.3e}, {} Newton iterations",
                    e / e0,
                    stats.newton_iterations
                );
                if name == "backward Euler" && e > e0 {
                    return Err(format!("{name} gained energy").into());
                }
            }
            Err(error) => println!("  {name:>18}: {error}"),
        }
    }
    Ok(())
}

//! Units: scaling every mass, stiffness and damping of a scene by one factor scales every
//! force by it and changes no motion (`m a = f`: both sides scale). By a power of two the
//! scaling is exact in floating point, so every integrator must give the same bits, contacts
//! with friction included: nothing in a step may hide an absolute scale of mass, force or
//! energy (a tolerance in newtons, a floor in joules, a single-precision rounding). The
//! factors 2^-130 (7e-40) and 2^130 (1e39) lie beyond single precision's range.

#![cfg(all(feature = "collision", feature = "implicit"))]

use mote::integrate::INTEGRATORS;
use mote::{Particle, Scene, Simulation, Spring, StabilityCheck, Vec3, problems};

/// `scene` with every mass, stiffness and damping times `factor`.
fn scaled(scene: &Scene, factor: f64) -> Scene {
    let mut out = Scene::new();
    out.set_gravity(scene.gravity()).unwrap();
    let start = scene.initial_state();
    out.add_particles((0..scene.particle_count()).map(|i| {
        let p = Particle::new(start.positions()[i])
            .with_velocity(start.velocities()[i])
            .with_mass(scene.masses()[i] * factor);
        if scene.is_pinned(i) { p.pinned() } else { p }
    }))
    .unwrap();
    out.add_springs(scene.springs().map(|s| Spring {
        stiffness: s.stiffness * factor,
        damping: s.damping * factor,
        ..s
    }))
    .unwrap();
    out.add_colliders(scene.colliders().iter().cloned())
        .unwrap();
    out
}

/// The positions after `steps` steps of `dt` of the integrator called `name` on `scene`.
fn run(scene: Scene, name: &str, dt: f64, steps: u64) -> Vec<Vec3> {
    let mut sim = Simulation::with_boxed(scene, mote::integrate::by_name(name).unwrap());
    sim.set_stability_check(StabilityCheck::Ignore);
    sim.advance(dt, steps).unwrap();
    sim.state().positions().to_vec()
}

/// Asserts that every integrator moves `scene` scaled by 2^-130 and 2^130 as `scene` itself,
/// bit for bit, and that it moves (by at least `moves` m). `adaptive` says whether the
/// adaptive methods run too.
fn same_motion_at_every_scale(scene: &Scene, (dt, steps): (f64, u64), moves: f64, adaptive: bool) {
    for info in INTEGRATORS.iter().filter(|i| adaptive || !i.adaptive) {
        // An explicit method's stable step on these scenes is about 1e-3 s.
        let (dt, steps) = if info.implicit || info.adaptive {
            (dt, steps)
        } else {
            (5e-4, (dt * steps as f64 / 5e-4).round() as u64)
        };
        let unit = run(scene.clone(), info.name, dt, steps);
        let start = scene.initial_state();
        let moved = unit
            .iter()
            .zip(start.positions())
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(moved > moves, "{}: moved {moved} m", info.name);
        for factor in [2f64.powi(-130), 2f64.powi(130)] {
            let other = run(scaled(scene, factor), info.name, dt, steps);
            assert!(other == unit, "{}: masses times {factor:e}", info.name);
        }
    }
}

#[test]
fn a_cloth_falling_onto_a_sphere_moves_the_same_in_any_unit_of_mass() {
    // Cloth-8 reaches the sphere after 0.35 s: 0.45 s of it has 12 to 750 contacts with
    // friction, by the integrator. (The adaptive methods take thousands of internal steps
    // through the contacts: they run on the chain below.)
    let scene = problems::cloth_on_sphere(8, 1e3).unwrap();
    same_motion_at_every_scale(&scene, (0.45 / 27.0, 27), 0.5, false);
}

#[test]
fn a_swinging_chain_moves_the_same_in_any_unit_of_mass() {
    let base = problems::chain(12, 1e3, 0.5, 0.01, 0.05).unwrap();
    // Set swinging sideways: each particle's velocity 0.2 m/s times its index.
    let mut scene = Scene::new();
    scene.set_gravity(base.gravity()).unwrap();
    let start = base.initial_state();
    scene
        .add_particles((0..base.particle_count()).map(|i| {
            let p = Particle::new(start.positions()[i])
                .with_velocity(Vec3::new(0.2 * i as f64, 0.0, 0.0))
                .with_mass(base.masses()[i]);
            if base.is_pinned(i) { p.pinned() } else { p }
        }))
        .unwrap();
    scene.add_springs(base.springs()).unwrap();
    same_motion_at_every_scale(&scene, (1.0 / 60.0, 10), 0.1, true);
}

//! Newton's third law: in a free spring network (nothing pinned, no gravity) every integrator
//! conserves total linear momentum to round-off, because each spring and damper adds equal and
//! opposite forces. A violation would be of the order of the momentum itself.

mod common;
use common::{all, integrator};
use mote::{Particle, Scene, Simulation, Spring, Vec3};

fn free_network() -> Scene {
    let mut scene = Scene::new();
    // A tetrahedron plus a tail, with different masses and initial velocities.
    let points = [
        (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.5), 1.0),
        (Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, -2.0, 0.0), 2.0),
        (Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.3, 0.3, 0.0), 0.5),
        (Vec3::new(0.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, 2.0), 1.5),
        (Vec3::new(-1.0, -1.0, 0.5), Vec3::new(0.0, 0.0, -3.0), 0.25),
    ];
    for (x, v, m) in points {
        scene
            .add_particle(Particle::new(x).with_velocity(v).with_mass(m))
            .unwrap();
    }
    for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3), (3, 4)] {
        // Rest lengths off the initial distances so the springs start loaded.
        let l =
            (scene.initial_state().positions()[a] - scene.initial_state().positions()[b]).norm();
        scene
            .add_spring(
                Spring::new(a, b, 50.0)
                    .with_damping(0.3)
                    .with_rest_length(0.8 * l),
            )
            .unwrap();
    }
    scene
}

#[test]
fn every_integrator_conserves_linear_momentum() {
    for name in all() {
        let scene = free_network();
        let p0 = mote::diagnostics::momentum(&scene, &scene.initial_state());
        let mut sim = Simulation::with_boxed(scene, integrator(name));
        sim.advance(0.01, 500).unwrap();
        let drift = (sim.momentum() - p0).norm();
        // Round-off: each step adds O(eps |f| dt) per spring; 500 steps.
        let tolerance = 1e4 * f64::EPSILON * p0.norm().max(1.0);
        assert!(drift < tolerance, "{name}: momentum drift {drift:e}");
    }
}

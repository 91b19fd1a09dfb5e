//! Threads (issue 13): a step gives the same bits on any number of threads, and the fused
//! force sweep the explicit methods use gives the bits of the plain force loops.

#![cfg(feature = "collision")]

use mote::integrate::INTEGRATORS;
use mote::{Collider, Force, ForceError, Real, Scene, Shape, Simulation, StabilityCheck, Vec3};

/// A user force that adds nothing: a scene with it takes the plain loops (a sweep cannot
/// call user forces), with the same forces.
#[derive(Debug)]
struct Nothing;

impl Force for Nothing {
    fn add_forces(
        &self,
        _: Real,
        _: &[Vec3],
        _: &[Vec3],
        _: &mut [Vec3],
    ) -> Result<(), ForceError> {
        Ok(())
    }
}

/// cloth-150 (22,500 particles: enough for the sweep to run on several threads), falling
/// onto a ground plane just below it and a ball, with springs of its user order shuffled so
/// that the simulation must sort them.
fn scene() -> Scene {
    let cloth = mote::problems::cloth(150, 1e3).unwrap();
    let mut scene = Scene::new();
    scene.set_gravity(cloth.gravity()).unwrap();
    let state = cloth.initial_state();
    scene
        .add_particles((0..cloth.particle_count()).map(|i| {
            let p = mote::Particle::new(state.positions()[i]).with_mass(cloth.masses()[i]);
            if cloth.is_pinned(i) { p.pinned() } else { p }
        }))
        .unwrap();
    let mut springs: Vec<_> = cloth.springs().collect();
    springs.reverse();
    for s in springs.iter_mut().step_by(3) {
        std::mem::swap(&mut s.a, &mut s.b);
    }
    scene.add_springs(springs).unwrap();
    let ground = Shape::half_space(Vec3::y(), 1.0 - 2e-8).unwrap();
    let ball = Shape::sphere(0.1).unwrap();
    scene.add_collider(Collider::new(ground)).unwrap();
    scene
        .add_collider(Collider::new(ball).at(Vec3::new(0.5, 0.9, 0.5)))
        .unwrap();
    scene
}

/// 20 steps of 5e-6 s (below the stable step) of `integrator` on `threads` threads.
fn run(scene: Scene, integrator: usize, threads: usize) -> Simulation {
    let mut sim = Simulation::with_boxed(scene, (INTEGRATORS[integrator].make)());
    sim.set_stability_check(StabilityCheck::Ignore);
    sim.set_threads(Some(threads)).unwrap();
    let stats = sim.advance(5e-6, 20).unwrap();
    assert!(stats.contacts > 0, "the cloth reaches the ground");
    sim
}

fn bits(sim: &Simulation) -> Vec<u64> {
    let s = sim.state();
    s.positions()
        .iter()
        .chain(s.velocities())
        .flat_map(|p| p.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
        .collect()
}

#[test]
fn every_integrator_gives_the_same_bits_on_one_two_and_three_threads() {
    for (i, info) in INTEGRATORS.iter().enumerate().filter(|(_, i)| !i.implicit) {
        let one = bits(&run(scene(), i, 1));
        for threads in [2, 3] {
            assert!(
                one == bits(&run(scene(), i, threads)),
                "{} on {threads} threads",
                info.name
            );
        }
    }
}

#[test]
fn the_sweep_gives_the_bits_of_the_plain_loops() {
    for (i, info) in INTEGRATORS.iter().enumerate().filter(|(_, i)| !i.implicit) {
        let mut plain = scene();
        plain.add_force(Nothing).unwrap();
        assert!(
            bits(&run(scene(), i, 2)) == bits(&run(plain, i, 1)),
            "{}",
            info.name
        );
    }
}

/// Small cloths on either side of the size from which a stencil scene takes the stencil
/// sweep (cloth-14: 196 particles, plain loops; cloth-15: 225, the stencil sweep), stepped
/// on a pool of their own, which a scene this small leaves for the calling thread: the bits
/// of the plain loops on the global pool.
#[test]
fn small_cloths_give_the_bits_of_the_plain_loops_on_any_pool() {
    for n in [14, 15] {
        for (i, info) in INTEGRATORS.iter().enumerate().filter(|(_, i)| !i.implicit) {
            let step = |scene: Scene, threads: Option<usize>| {
                let mut sim = Simulation::with_boxed(scene, (INTEGRATORS[i].make)());
                sim.set_stability_check(StabilityCheck::Ignore);
                sim.set_threads(threads).unwrap();
                sim.advance(5e-6, 20).unwrap();
                bits(&sim)
            };
            let cloth = || mote::problems::cloth(n, 1e3).unwrap();
            let mut plain = cloth();
            plain.add_force(Nothing).unwrap();
            let reference = step(plain, None);
            for threads in [Some(1), Some(2)] {
                assert!(
                    step(cloth(), threads) == reference,
                    "cloth-{n}, {}, {threads:?}",
                    info.name
                );
            }
        }
    }
}

/// A swept cloth (cloth-15: the stencil sweep) whose only collider is a ground plane: its
/// sink tests every particle it moves against the plane, and the collision pass runs only
/// when one comes near. Just above the plane (some particles cross it in the first steps)
/// and far above it (none does), every explicit method gives the bits of the plain loops
/// followed by the whole collision pass.
#[test]
fn the_ground_plane_test_in_the_sweep_gives_the_bits_of_the_whole_pass() {
    for (height, touches) in [(1.0 - 2e-8, true), (0.0, false)] {
        for (i, info) in INTEGRATORS.iter().enumerate().filter(|(_, i)| !i.implicit) {
            let step = |with_nothing: bool| {
                let mut scene = mote::problems::cloth(15, 1e3).unwrap();
                let ground = Shape::half_space(Vec3::y(), height).unwrap();
                scene.add_collider(Collider::new(ground)).unwrap();
                if with_nothing {
                    scene.add_force(Nothing).unwrap();
                }
                let mut sim = Simulation::with_boxed(scene, (INTEGRATORS[i].make)());
                sim.set_stability_check(StabilityCheck::Ignore);
                let stats = sim.advance(5e-6, 20).unwrap();
                (bits(&sim), stats.contacts > 0)
            };
            let (swept, contact) = step(false);
            assert_eq!(
                contact, touches,
                "{}: contacts at height {height}",
                info.name
            );
            assert!(
                swept == step(true).0,
                "{} at height {height}: not the bits of the plain loops and the whole pass",
                info.name
            );
        }
    }
}

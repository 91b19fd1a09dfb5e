//! The collision pass: cost per particle-step with 0, 1 and 100 colliders.
//!
//! 10^4 free particles (no springs, so the integrator's share is small) fall at 1 m/s through
//! a 10 m x 10 m slab of air 0.2 m thick just above the colliders, symplectic Euler at
//! dt = 0.01 s; each timed iteration is one step from the same state, in which about 5% of
//! the particles hit something. Colliders: none; the ground (a half-space); 100 static spheres
//! of radius 0.4 m on a 10 x 10 grid (found through parry's bounding-volume hierarchy).
//! After the timings, the pass's own time per particle-step from `StepStats::collision_time`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mote::{Collider, Integrator, Particle, Scene, Shape, StepStats, SymplecticEuler, Vec3};

const PARTICLES: usize = 10_000;
const DT: f64 = 0.01;

fn scene(colliders: usize) -> Scene {
    let mut scene = Scene::new();
    scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
    // A fixed low-discrepancy cloud (golden-ratio sequences) over [0,10] x [0.4,0.6] x [0,10].
    let frac = |x: f64| x - x.floor();
    scene
        .add_particles((0..PARTICLES).map(|i| {
            let i = i as f64;
            let p = Vec3::new(
                10.0 * frac(i * 0.618_033_988_75),
                0.4 + 1e-3 + 0.2 * frac(i * 0.754_877_666_25),
                10.0 * frac(i * 0.569_840_290_99),
            );
            Particle::new(p).with_velocity(Vec3::new(0.0, -1.0, 0.0))
        }))
        .unwrap();
    match colliders {
        0 => {}
        1 => {
            scene
                .add_collider(Collider::new(Shape::half_space(Vec3::y(), 0.4).unwrap()))
                .unwrap();
        }
        _ => {
            let sphere = Shape::sphere(0.4).unwrap();
            scene
                .add_colliders((0..colliders).map(|k| {
                    let (i, j) = ((k / 10) as f64, (k % 10) as f64);
                    Collider::new(sphere.clone()).at(Vec3::new(i + 0.5, 0.0, j + 0.5))
                }))
                .unwrap();
        }
    }
    scene
}

fn collisions(c: &mut Criterion) {
    let mut group = c.benchmark_group("collisions");
    group
        .measurement_time(Duration::from_secs(5))
        .sample_size(20)
        .throughput(Throughput::Elements(PARTICLES as u64));
    let mut split = Vec::new();
    for colliders in [0, 1, 100] {
        let scene = scene(colliders);
        let mut method = SymplecticEuler::new();
        method.prepare(&scene);
        let state = scene.initial_state();
        let mut next = state.clone();
        group.bench_function(BenchmarkId::new("symplectic_euler_step", colliders), |b| {
            b.iter(|| black_box(method.step(&scene, &state, &mut next, DT).unwrap()))
        });
        let mut total = StepStats::default();
        for _ in 0..200 {
            total += method.step(&scene, &state, &mut next, DT).unwrap();
        }
        split.push((colliders, total));
    }
    group.finish();
    for (colliders, total) in split {
        let particle_steps = (total.steps * PARTICLES as u64) as f64;
        println!(
            "{colliders:3} colliders: collision pass {:.1} ns per particle-step; {:.2} queries and {:.3} contacts per particle-step",
            total.collision_time.as_secs_f64() * 1e9 / particle_steps,
            total.time_of_impact_queries as f64 / particle_steps,
            total.contacts as f64 / particle_steps,
        );
    }
}

criterion_group!(benches, collisions);
criterion_main!(benches);

//! Explicit steps against the memory-bandwidth bound (issue 13), printed as Markdown tables.
//!
//! For each cloth-N (`shared/scenes/cloth.md`; `MOTE_BENCH_N`, default `32,100,316,1000`) and
//! each thread count (`MOTE_BENCH_THREADS`, default `1,2`), in one process:
//! - **the bound**: a STREAM triad `a = b + s c` over three arrays each the size of the
//!   scene's positions and velocities, on the same threads, gives the bandwidth `B` (24 bytes
//!   moved per element). A step must read and write x and v and read the inverse mass, 104
//!   bytes per particle, and read each spring's endpoints and constants, 32 bytes per spring
//!   (u32 endpoints, k/l, l, c), once per force evaluation; the bound is those bytes over `B`;
//! - **each explicit integrator** through `Simulation::step` (stability check off): ns per
//!   particle-step, the fastest of runs of 200 steps from the initial state (20 at N = 1000),
//!   `MOTE_BENCH_REPEATS` (5) of them or more, to time at least 2e7 particle-steps (the
//!   fastest, not the median: the machine is shared, and other work only ever slows a run),
//!   and its ratio to the bound times its force evaluations (`MOTE_BENCH_METHODS` picks
//!   methods);
//! - **the collision pass** against a static ground plane the cloth never reaches: symplectic
//!   Euler with the plane minus symplectic Euler without it, in ns per particle-step.
//!
//! Then **particle order**: symplectic Euler on the cloth in row order and on the same cloth
//! with its particles numbered at random (a seeded shuffle), which the simulation steps
//! renumbered (reverse Cuthill–McKee) from 10,000 particles; the time `Simulation::new`
//! takes for each (the renumbering's cost), and the largest distance between a spring's
//! endpoint numbers in row order, shuffled, and renumbered.
//!
//! Then **memory**: the bytes a stepped cloth-N `Simulation` holds (counted by this bench's
//! allocator: the scene, the simulation, one step), against x, v, inverse mass and springs.

mod common;

use common::list;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};
use std::time::Instant;

use mote::{
    Collider, Particle, Scene, Shape, Simulation, Spring, StabilityCheck, Vec3, integrate, problems,
};
use rayon::prelude::*;

/// The system allocator, counting the bytes live.
struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(
            new_size as isize - layout.size() as isize,
            Ordering::Relaxed,
        );
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const K: f64 = 1e3;

/// A stable step for every explicit method at this N (the cost does not depend on dt).
fn dt(n: usize) -> f64 {
    let n = n as f64;
    let omega_max = (17.7 * K * (n - 1.0) * n * n).sqrt();
    (1e-5f64).min(1.0 / omega_max)
}

/// Bytes one force evaluation of a step must move: x, v read and written, inverse mass read,
/// and 32 bytes per spring.
fn bytes_per_evaluation(scene: &Scene) -> f64 {
    104.0 * scene.particle_count() as f64 + 32.0 * scene.spring_count() as f64
}

/// Bandwidth \[bytes/s\] of a triad over three arrays of `len` f64, best of 10, on the current
/// rayon pool.
fn triad(len: usize) -> f64 {
    let b = vec![1.0f64; len];
    let c = vec![2.0f64; len];
    let mut a = vec![0.0f64; len];
    let chunk = len.div_ceil(rayon::current_num_threads()).max(1);
    let mut best = f64::INFINITY;
    for round in 0..10 {
        let s = 1.0 + round as f64;
        let started = Instant::now();
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks(chunk).zip(c.par_chunks(chunk)))
            .for_each(|(a, (b, c))| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + s * c;
                }
            });
        best = best.min(started.elapsed().as_secs_f64());
        std::hint::black_box(&a);
    }
    24.0 * len as f64 / best
}

/// The fastest ns per particle-step of runs of `steps` steps of `integrator` on `scene`, each from
/// the initial state (forward Euler is unstable on undamped modes): `repeats` runs, or more
/// for small scenes, to time at least 2e7 particle-steps.
fn time(scene: &Scene, integrator: &str, steps: usize, repeats: usize) -> f64 {
    let mut sim = Simulation::with_boxed(
        scene.clone(),
        integrate::by_name(integrator).expect("a known integrator"),
    );
    sim.set_stability_check(StabilityCheck::Ignore);
    let initial = sim.state().clone();
    let particles = scene.particle_count();
    let n = (particles as f64).sqrt().round() as usize;
    let dt = dt(n);
    sim.step(dt).expect("a stable step"); // warm-up: buffers, caches
    let runs = repeats.max((2e7 / (steps * particles) as f64) as usize);
    let times: Vec<f64> = (0..runs)
        .map(|_| {
            sim.set_state(initial.clone()).expect("the initial state");
            let started = Instant::now();
            for _ in 0..steps {
                sim.step(dt).expect("a stable step");
            }
            started.elapsed().as_secs_f64() * 1e9 / (steps * particles) as f64
        })
        .collect();
    times.into_iter().fold(f64::INFINITY, f64::min)
}

/// `scene` with its particles numbered by a seeded shuffle (Fisher–Yates on a 64-bit LCG),
/// its springs listed in the same order.
fn shuffled(scene: &Scene) -> Scene {
    let n = scene.particle_count();
    let mut label: Vec<usize> = (0..n).collect();
    let mut s: u64 = 7;
    for i in (1..n).rev() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        label.swap(i, (s >> 33) as usize % (i + 1));
    }
    let state = scene.initial_state();
    let mut particles = vec![Particle::new(Vec3::zeros()); n];
    for (i, &l) in label.iter().enumerate() {
        let p = Particle::new(state.positions()[i]).with_mass(scene.masses()[i]);
        particles[l] = if scene.is_pinned(i) { p.pinned() } else { p };
    }
    let mut out = Scene::new();
    out.set_gravity(scene.gravity()).expect("a finite gravity");
    out.add_particles(particles).expect("valid particles");
    out.add_springs(scene.springs().map(|s| Spring {
        a: label[s.a],
        b: label[s.b],
        ..s
    }))
    .expect("valid springs");
    out
}

/// The largest distance between a spring's endpoint numbers.
fn span(scene: &Scene) -> usize {
    scene
        .springs()
        .map(|s| s.a.abs_diff(s.b))
        .max()
        .unwrap_or(0)
}

const METHODS: [(&str, f64); 4] = [
    ("symplectic_euler", 1.0),
    ("forward_euler", 1.0),
    // cloth has dampers: velocity Verlet evaluates the force twice per step.
    ("velocity_verlet", 2.0),
    ("rk4", 4.0),
];

fn main() {
    let sizes: Vec<usize> = list("MOTE_BENCH_N", "32,100,316,1000");
    let threads: Vec<usize> = list("MOTE_BENCH_THREADS", "1,2");
    let repeats: usize = list("MOTE_BENCH_REPEATS", "5")[0];
    let all = METHODS.map(|(m, _)| m).join(",");
    let methods: Vec<String> = list("MOTE_BENCH_METHODS", &all);
    println!(
        "| N | threads | triad GB/s | bytes per step | bound ns | method | ns per particle-step | ratio to bound |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut collisions = Vec::new();
    for &n in &sizes {
        let scene = problems::cloth(n, K).expect("a valid cloth");
        let mut grounded = scene.clone();
        grounded
            .add_collider(Collider::new(
                Shape::half_space(Vec3::y(), 0.0).expect("a unit normal"),
            ))
            .expect("a valid collider");
        let particles = scene.particle_count() as f64;
        let steps = ((2e7 / particles) as usize).clamp(20, 200);
        let bytes = bytes_per_evaluation(&scene);
        for &t in &threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .expect("a thread pool");
            pool.install(|| {
                let bandwidth = triad(6 * scene.particle_count());
                let bound = bytes / bandwidth * 1e9 / particles;
                for (method, evaluations) in METHODS
                    .into_iter()
                    .filter(|(m, _)| methods.contains(&m.to_string()))
                {
                    let ns = time(&scene, method, steps, repeats);
                    println!(
                        "| {n} | {t} | {:.1} | {:.0} | {bound:.1} | {method} | {ns:.1} | {:.2} |",
                        bandwidth / 1e9,
                        bytes / particles * evaluations,
                        ns / (bound * evaluations)
                    );
                }
                let with = time(&grounded, "symplectic_euler", steps, repeats);
                let without = time(&scene, "symplectic_euler", steps, repeats);
                collisions.push((n, t, without, with));
            });
        }
    }
    println!();
    println!(
        "| N | threads | symplectic Euler ns | with a ground plane ns | collision pass ns per particle-step |"
    );
    println!("|---|---|---|---|---|");
    for (n, t, without, with) in collisions {
        println!(
            "| {n} | {t} | {without:.1} | {with:.1} | {:.1} |",
            with - without
        );
    }
    println!();
    println!(
        "| N | threads | row order ns | shuffled ns | row order setup ms | shuffled setup ms | span row / shuffled / renumbered |"
    );
    println!("|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let rows = problems::cloth(n, K).expect("a valid cloth");
        let random = shuffled(&rows);
        let (local, _) = random.renumbered().expect("no user forces");
        let particles = rows.particle_count() as f64;
        let steps = ((2e7 / particles) as usize).clamp(20, 200);
        let setup = |scene: &Scene| {
            (0..3)
                .map(|_| {
                    let scene = scene.clone();
                    let started = Instant::now();
                    let sim = Simulation::with_boxed(
                        scene,
                        integrate::by_name("symplectic_euler").expect("a known integrator"),
                    );
                    let ms = started.elapsed().as_secs_f64() * 1e3;
                    drop(sim);
                    ms
                })
                .fold(f64::INFINITY, f64::min)
        };
        let (setup_rows, setup_random) = (setup(&rows), setup(&random));
        for &t in &threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .expect("a thread pool");
            let [a, b] = [&rows, &random]
                .map(|scene| pool.install(|| time(scene, "symplectic_euler", steps, repeats)));
            println!(
                "| {n} | {t} | {a:.1} | {b:.1} | {setup_rows:.1} | {setup_random:.1} | {} / {} / {} |",
                span(&rows),
                span(&random),
                span(&local)
            );
        }
    }
    println!();
    println!(
        "| N | particles | springs | state and springs MB | scene MB | stepped simulation MB | ratio |"
    );
    println!("|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let base = LIVE.load(Ordering::Relaxed);
        let scene = problems::cloth(n, K).expect("a valid cloth");
        let after_scene = LIVE.load(Ordering::Relaxed);
        let needed = 56.0 * scene.particle_count() as f64 + 32.0 * scene.spring_count() as f64;
        let (particles, springs) = (scene.particle_count(), scene.spring_count());
        let mut sim = Simulation::with_boxed(
            scene,
            integrate::by_name("symplectic_euler").expect("a known integrator"),
        );
        sim.set_stability_check(StabilityCheck::Ignore);
        sim.step(dt(n)).expect("a stable step");
        let stepped = LIVE.load(Ordering::Relaxed);
        let mb = |b: isize| b as f64 / 1e6;
        println!(
            "| {n} | {particles} | {springs} | {:.1} | {:.1} | {:.1} | {:.2} |",
            needed / 1e6,
            mb(after_scene - base),
            mb(stepped - base),
            (stepped - base) as f64 / needed
        );
        drop(sim);
    }
}

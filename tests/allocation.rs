//! No allocation per step: after the first steps have sized every buffer, a step of each
//! integrator on a scene that uses every part of it (springs with dampers, pinned particles,
//! Newton with its fallbacks, Newton–CG, the error measurement, colliders) allocates nothing.
//! A counting global allocator counts the allocations of the test's own thread.

#![cfg(all(feature = "implicit", feature = "collision"))]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mote::{
    BackwardEuler, ForwardEuler, ImplicitMidpoint, Integrator, LinearSolver, NewtonOptions, Rk4,
    Scene, State, StepStats, SymplecticEuler, VelocityVerlet, problems,
};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static LIVE_BYTES: Cell<i64> = const { Cell::new(0) };
}

fn live(change: i64) {
    LIVE_BYTES.with(|b| b.set(b.get() + change));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        live(layout.size() as i64);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        live(-(layout.size() as i64));
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        live(new_size as i64 - layout.size() as i64);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Allocations in steps 11 to 30 of `method` on cloth-on-sphere (12 x 12, k = 1e3: it
/// drapes over the sphere, so Newton falls back to the projected matrix and backtracks, and
/// the collision pass finds contacts), after ten steps that size every buffer.
/// Steps before counting, and steps counted.
const WARM_UP: usize = 10;
const COUNTED: usize = 20;

/// Returns the allocations and the work of those steps.
fn allocations_per_step(method: Box<dyn Integrator>, dt: f64) -> (u64, StepStats) {
    allocations_on(&problems::cloth_on_sphere(12, 1e3).unwrap(), method, dt)
}

/// [`allocations_per_step`] on `scene`.
fn allocations_on(scene: &Scene, mut method: Box<dyn Integrator>, dt: f64) -> (u64, StepStats) {
    let (mut state, mut next): (State, State) = (scene.initial_state(), scene.initial_state());
    let mut step = |method: &mut Box<dyn Integrator>| {
        let stats = method.step(scene, &state, &mut next, dt).unwrap();
        std::mem::swap(&mut state, &mut next);
        stats
    };
    for _ in 0..WARM_UP {
        step(&mut method);
    }
    let before = allocations();
    let mut total = StepStats::default();
    for _ in 0..COUNTED {
        total += step(&mut method);
    }
    (allocations() - before, total)
}

/// The counter counts: a vector of one element is one allocation.
#[test]
fn the_counter_counts() {
    let before = allocations();
    let v = std::hint::black_box(vec![1.0f64]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}

#[test]
fn no_step_allocates() {
    let cg = LinearSolver::ConjugateGradient {
        tolerance: 1e-8,
        max_iterations: 500,
    };
    let measured = NewtonOptions {
        estimate_error: true,
        ..Default::default()
    };
    let implicit: [(&str, Box<dyn Integrator>); 6] = [
        ("backward Euler", Box::new(BackwardEuler::default())),
        (
            "backward Euler, error measured",
            Box::new(BackwardEuler::new(measured)),
        ),
        (
            "backward Euler, CG",
            Box::new(BackwardEuler::new(NewtonOptions {
                linear_solver: cg,
                ..Default::default()
            })),
        ),
        (
            "linearised backward Euler",
            Box::new(BackwardEuler::new(NewtonOptions::linearized())),
        ),
        ("implicit midpoint", Box::new(ImplicitMidpoint::default())),
        (
            "backward Euler, mixed precision",
            Box::new(BackwardEuler::new(NewtonOptions {
                linear_solver: LinearSolver::MixedPrecisionCholesky,
                ..Default::default()
            })),
        ),
    ];
    let mut work = StepStats::default();
    for (name, method) in implicit {
        let (count, stats) = allocations_per_step(method, 1.0 / 60.0);
        assert_eq!(count, 0, "{name}");
        work += stats;
    }
    // The steps went through every path: fallbacks, backtracks, CG, the error measurement,
    // contacts.
    assert!(work.projection_fallbacks > 0 && work.line_search_backtracks > 0);
    assert!(work.linear_iterations > 0 && work.error_estimates > 0 && work.contacts > 0);
    // Factor reuse, on the scene it serves: the counted steps take no factorisation, and
    // measure their error by conjugate gradients on the held factor.
    let reused = NewtonOptions {
        reuse_factor: true,
        ..measured
    };
    let block = problems::hanging_block(6, 10.0).unwrap();
    let (count, stats) = allocations_on(&block, Box::new(BackwardEuler::new(reused)), 1.0 / 60.0);
    assert_eq!(count, 0, "backward Euler, factor reused");
    assert!(
        stats.factorizations == 0 && stats.linear_iterations > 0,
        "{stats:?}"
    );
    let explicit: [(&str, Box<dyn Integrator>); 4] = [
        ("forward Euler", Box::new(ForwardEuler::new())),
        ("symplectic Euler", Box::new(SymplecticEuler::new())),
        ("velocity Verlet", Box::new(VelocityVerlet::new())),
        ("RK4", Box::new(Rk4::new())),
    ];
    for (name, method) in explicit {
        let (count, stats) = allocations_per_step(method, 1e-4);
        assert_eq!(count, 0, "{name}");
        assert_eq!(stats.factorizations, 0, "{name}");
    }
}

/// A simulation that steps a scene under numbers of its own (cloth-150 numbered at random:
/// 22,500 particles, so the sweep and the copy back into the scene's numbers run on rayon's
/// threads) allocates no buffer per `step` or `advance` either. What the calling thread does
/// allocate is rayon's: each hand-over of work to the pool from outside it takes a slot of the
/// pool's injector queue (crossbeam-deque's `Injector`), which allocates a block of 63 slots
/// when one fills; a step hands over at most two jobs (the sweep and the copy), so at most
/// one allocation per 31 steps, against one or more per step for a buffer of mote's.
#[test]
fn a_renumbered_simulation_allocates_nothing_per_step() {
    let cloth = problems::cloth(150, 1e3).unwrap();
    let scene = common::relabelled(&cloth, &common::shuffle(cloth.particle_count(), 5));
    let mut sim = mote::Simulation::new(scene, SymplecticEuler::new());
    sim.advance(1e-5, WARM_UP as u64).unwrap();
    let steps = 126;
    let before = allocations();
    for _ in 0..steps / 2 {
        sim.step(1e-5).unwrap();
    }
    sim.advance(1e-5, steps / 2).unwrap();
    let count = allocations() - before;
    assert!(
        count <= 2 * steps / 63 + 1,
        "{count} allocations in {steps} steps"
    );
    assert_eq!(sim.state().step(), WARM_UP as u64 + steps);
}

/// A simulation made from (a clone of) a scene shares the scene's particle and spring arrays:
/// it adds its two states, 2 x 48 bytes per particle, and buffers of a few kilobytes, not the
/// scene's 64 bytes per particle and 32 per spring again (cloth-100: 0.96 MB against 3.9 MB).
#[test]
fn a_simulation_shares_its_scenes_arrays() {
    let scene = mote::problems::cloth(100, 1e3).unwrap();
    let before = LIVE_BYTES.with(Cell::get);
    let sim = mote::Simulation::new(scene.clone(), mote::SymplecticEuler::new());
    let added = LIVE_BYTES.with(Cell::get) - before;
    let states = 2 * 48 * scene.particle_count() as i64;
    assert!(
        added <= states + 65_536,
        "{added} bytes for {states} bytes of states"
    );
    drop(sim);
}

//! A ball dropped on the ground from 1 m: bounce times and apex heights against the closed
//! form, for restitution 0, 0.5, 0.8 and 1, with mote's time-of-impact handling and with a
//! naive "clamp to the ground and reflect" for comparison.
//!
//! Closed form (g = 9.8): the first impact at `t_1 = sqrt(2 h / g)` with speed `v_1 = g t_1`;
//! after impact k the ball leaves with `e^k v_1`, reaches `e^{2k} h` and lands again
//! `2 e^k v_1 / g` later.
//!
//! Velocity Verlet is exact for a constant force at the steps, so every error measured here
//! is the collision handling's. Apex heights and bounce times are read from the state just
//! after each bounce, extrapolated ballistically (exact in free flight): `y + v_y^2/(2g)`,
//! and `t - (v_b - v_y)/g` with `v_b = sqrt(v_y^2 + 2 g y)`.

#![cfg(feature = "collision")]

use mote::{Collider, Material, Shape};
use mote::{Particle, Real, Scene, Simulation, State, Vec3, VelocityVerlet};

const G: Real = 9.8;
const H: Real = 1.0;
const DT: Real = 1e-3;
const T_END: Real = 2.0;

fn scene(e: Real) -> Scene {
    let mut scene = Scene::new();
    scene.set_gravity(Vec3::new(0.0, -G, 0.0)).unwrap();
    scene
        .add_particle(Particle::new(Vec3::new(0.0, H, 0.0)))
        .unwrap();
    scene
        .add_collider(
            Collider::new(Shape::half_space(Vec3::y(), 0.0).unwrap())
                .with_material(Material::restitution(e)),
        )
        .unwrap();
    scene
}

/// The bounces (time, apex height) a run records, from the states right after each one.
fn bounces(mut step: impl FnMut(&mut State), steps: usize) -> Vec<(Real, Real)> {
    let mut state = scene(0.0).initial_state();
    let mut found = Vec::new();
    for _ in 0..steps {
        let before = state.velocities()[0].y;
        step(&mut state);
        let (y, vy) = (state.positions()[0].y, state.velocities()[0].y);
        if before < 0.0 && vy > 0.0 {
            let vb = (vy * vy + 2.0 * G * y).sqrt();
            found.push((state.time() - (vb - vy) / G, y + vy * vy / (2.0 * G)));
        }
    }
    found
}

/// The closed-form bounces before `T_END`, while the flight before the next bounce lasts at
/// least 50 steps (with e < 1 the bounces accumulate: for e = 0.5 infinitely many before
/// 1.36 s, which no fixed step resolves).
fn exact(e: Real) -> Vec<(Real, Real)> {
    let t1 = (2.0 * H / G).sqrt();
    let v1 = G * t1;
    let mut t = t1;
    let mut out = Vec::new();
    for k in 1.. {
        let flight = 2.0 * e.powi(k) * v1 / G;
        if t > T_END || flight < 50.0 * DT {
            break;
        }
        out.push((t, e.powi(2 * k) * H));
        t += flight;
    }
    out
}

/// Largest bounce-time and apex-height errors of the first bounces `measured` against
/// `exact`.
fn errors(measured: &[(Real, Real)], exact: &[(Real, Real)]) -> (Real, Real) {
    assert!(
        measured.len() >= exact.len(),
        "bounces: {measured:?}, expected {exact:?}"
    );
    measured
        .iter()
        .zip(exact)
        .fold((0.0, 0.0), |(dt, dh), (m, x)| {
            (
                Real::max(dt, (m.0 - x.0).abs()),
                Real::max(dh, (m.1 - x.1).abs()),
            )
        })
}

fn mote_bounces(e: Real) -> Vec<(Real, Real)> {
    let mut sim = Simulation::new(scene(e), VelocityVerlet::new());
    bounces(
        |state| {
            sim.step(DT).unwrap();
            state.clone_from(sim.state());
        },
        (T_END / DT) as usize,
    )
}

/// The naive treatment: step, then if below the ground put it on the ground and reflect.
fn naive_bounces(e: Real) -> Vec<(Real, Real)> {
    let mut free = Scene::new();
    free.set_gravity(Vec3::new(0.0, -G, 0.0)).unwrap();
    free.add_particle(Particle::new(Vec3::new(0.0, H, 0.0)))
        .unwrap();
    let mut sim = Simulation::new(free, VelocityVerlet::new());
    bounces(
        |state| {
            sim.step(DT).unwrap();
            let mut next = sim.state().clone();
            if next.positions()[0].y < 0.0 {
                next.positions_mut()[0].y = 0.0;
                next.velocities_mut()[0].y *= -e;
            }
            sim.set_state(next.clone()).unwrap();
            state.clone_from(&next);
        },
        (T_END / DT) as usize,
    )
}

/// With time of impact the bounce times and apex heights are within 1e-5 of the closed form
/// at dt = 1e-3 (the hit is found on the step's chord, not the parabola: an O(dt^2) error,
/// measured 4e-7 to 6e-6), and at least 20 times closer than the naive clamp, whose errors
/// are O(dt) (measured 6e-4 to 4e-3).
#[test]
fn bounce_times_and_heights_match_the_closed_form() {
    println!("   e | mote: time err, apex err | naive: time err, apex err");
    for e in [0.5, 0.8, 1.0] {
        let exact = exact(e);
        let (mt, mh) = errors(&mote_bounces(e), &exact);
        let naive = naive_bounces(e);
        let (nt, nh) = errors(&naive, &exact);
        println!("{e:4} | {mt:9.2e} {mh:9.2e} | {nt:9.2e} {nh:9.2e}");
        assert!(mt < 1e-5 && mh < 1e-5, "e = {e}: errors {mt:e} s, {mh:e} m");
        assert!(
            mt.max(mh) * 20.0 < nt.max(nh),
            "e = {e}: not far below the naive errors"
        );
    }
}

/// e = 0: the ball stops at the first impact and then rests on the ground without sinking
/// or bouncing.
#[test]
fn inelastic_ball_comes_to_rest_on_the_ground() {
    let mut sim = Simulation::new(scene(0.0), VelocityVerlet::new());
    sim.advance(DT, (T_END / DT) as u64).unwrap();
    let (y, vy) = (sim.state().positions()[0].y, sim.state().velocities()[0].y);
    assert!((0.0..1e-8).contains(&y), "y = {y:e}");
    // At rest: what is left is the speed gravity gives in one step, removed at the next.
    assert!(vy.abs() <= G * DT, "v_y = {vy:e}");
}

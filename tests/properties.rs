//! Property tests (issue 15): random small scenes (particles, pins, springs with dampers, a
//! collider of any solid shape at a random pose and motion), every integrator, steps from
//! 1e-9 to 10 s. A step never panics, and either succeeds with a finite state or fails with
//! a typed error that leaves the state as it was. `MOTE_FUZZ_CASES` sets the number of cases
//! (64 here; `make fuzz` runs 1e5).

#![cfg(all(feature = "collision", feature = "implicit"))]

use mote::integrate::INTEGRATORS;
use mote::{Collider, Particle, Real, Scene, Shape, Simulation, Spring, StabilityCheck, Vec3};
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("MOTE_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
}

fn vec3(range: Real) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// A number `10^e` for `e` uniform in `[lo, hi]`.
fn log_uniform(lo: Real, hi: Real) -> impl Strategy<Value = Real> {
    (lo..hi).prop_map(|e| (10.0 as Real).powf(e))
}

#[derive(Debug, Clone)]
struct Case {
    particles: Vec<(Vec3, Vec3, Real, bool, Real)>,
    springs: Vec<(usize, usize, Real, Real)>,
    collider: Option<(u8, Real, Vec3, Vec3, Vec3)>,
    gravity: bool,
    integrator: usize,
    dt: Real,
    steps: usize,
}

fn case() -> impl Strategy<Value = Case> {
    let particle = (
        vec3(2.0),
        vec3(5.0),
        log_uniform(-3.0, 1.0),
        proptest::bool::weighted(0.2),
        prop_oneof![Just(0.0), 0.0..0.2],
    );
    (
        proptest::collection::vec(particle, 1..10),
        proptest::collection::vec(
            (0usize..10, 0usize..10, log_uniform(0.0, 9.0), 0.0..1.0),
            0..20,
        ),
        proptest::option::of((
            0u8..5,
            log_uniform(-2.0, 1.0),
            vec3(2.0),
            vec3(3.0),
            vec3(3.0),
        )),
        any::<bool>(),
        0..INTEGRATORS.len(),
        log_uniform(-9.0, 1.0),
        1usize..5,
    )
        .prop_map(
            |(particles, springs, collider, gravity, integrator, dt, steps)| Case {
                particles,
                springs,
                collider,
                gravity,
                integrator,
                dt,
                steps,
            },
        )
}

fn shape(kind: u8, size: Real) -> Shape {
    match kind {
        0 => Shape::sphere(size),
        1 => Shape::cuboid(Vec3::new(size, 0.5 * size, 2.0 * size)),
        2 => Shape::capsule(-Vec3::x() * size, Vec3::x() * size, 0.3 * size),
        3 => Shape::cylinder(size, 0.5 * size),
        _ => Shape::half_space(Vec3::new(0.1, 1.0, 0.2), -size),
    }
    .expect("valid shape parameters")
}

/// The scene of `case`, or None where the engine refuses it (a refusal is typed, and tested
/// elsewhere).
fn scene(case: &Case) -> Option<Scene> {
    let mut scene = Scene::new();
    if case.gravity {
        scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).ok()?;
    }
    for &(x, v, m, pinned, radius) in &case.particles {
        let p = Particle::new(x)
            .with_velocity(v)
            .with_mass(m)
            .with_radius(radius);
        scene
            .add_particle(if pinned { p.pinned() } else { p })
            .ok()?;
    }
    let n = case.particles.len();
    for &(a, b, k, c) in &case.springs {
        let (a, b) = (a % n, b % n);
        if a != b {
            let spring = Spring::new(a, b, k).with_damping(c).with_rest_length(0.3);
            scene.add_spring(spring).ok()?;
        }
    }
    if let Some((kind, size, at, velocity, spin)) = case.collider {
        let collider = Collider::new(shape(kind, size))
            .at(at)
            .moving(velocity, spin);
        scene.add_collider(collider).ok()?;
    }
    Some(scene)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// A step never panics; it either succeeds with a finite state, or fails typed with the
    /// state as it was.
    #[test]
    fn a_step_is_finite_or_refused(case in case()) {
        let Some(scene) = scene(&case) else { return Ok(()) };
        let mut sim = Simulation::with_boxed(scene, (INTEGRATORS[case.integrator].make)());
        sim.set_stability_check(StabilityCheck::Ignore);
        for _ in 0..case.steps {
            let before = sim.state().clone();
            match sim.step(case.dt) {
                Ok(_) => prop_assert!(
                    sim.state().first_non_finite().is_none(),
                    "{:?}", sim.state()
                ),
                Err(e) => {
                    prop_assert_eq!(sim.state(), &before, "{}", e);
                    break;
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// A free spring network (no gravity, pins, colliders or drag; dampers allowed) has only
    /// internal forces, equal and opposite, so every explicit step conserves its momentum to
    /// round-off: within 64 eps of the momenta and impulses the step adds up, `sum m (|v| +
    /// |v'|)` plus, for each of the (at most 4) force evaluations, `dt` times twice the spring
    /// and damper forces (taken at both ends of the step: a stiff spring overshooting its rest
    /// length flips its force within a step, so the stages' impulses can cancel far below
    /// their size, as in a case this test found at k = 6e8).
    #[test]
    fn free_networks_conserve_momentum_under_explicit_steps(case in case()) {
        let case = Case {
            particles: case.particles.iter().map(|&(x, v, m, _, r)| (x, v, m, false, r)).collect(),
            collider: None,
            gravity: false,
            integrator: case.integrator % 4,
            dt: case.dt.min(1e-4),
            ..case
        };
        let Some(scene) = scene(&case) else { return Ok(()) };
        prop_assume!(!INTEGRATORS[case.integrator].implicit);
        let masses = scene.masses().to_vec();
        let links: Vec<(usize, usize, Real, Real)> = scene
            .springs()
            .map(|s| (s.a, s.b, s.stiffness, s.damping))
            .collect();
        let force_sizes = |x: &[Vec3], v: &[Vec3]| -> Real {
            links
                .iter()
                .map(|&(a, b, k, c)| {
                    let d = x[a] - x[b];
                    k * (d.norm() / 0.3 - 1.0).abs() + c * (v[a] - v[b]).norm()
                })
                .sum()
        };
        let mut sim = Simulation::with_boxed(scene, (INTEGRATORS[case.integrator].make)());
        sim.set_stability_check(StabilityCheck::Ignore);
        for _ in 0..case.steps {
            let (p0, v0) = (sim.momentum(), sim.state().velocities().to_vec());
            let f0 = force_sizes(sim.state().positions(), &v0);
            if sim.step(case.dt).is_err() {
                break;
            }
            let v1 = sim.state().velocities();
            let f1 = force_sizes(sim.state().positions(), v1);
            let momenta: Real = masses
                .iter()
                .zip(v0.iter().zip(v1))
                .map(|(m, (a, b))| m * (a.norm() + b.norm()))
                .sum();
            let scale = momenta + 4.0 * case.dt * 2.0 * (f0 + f1);
            let drift = (sim.momentum() - p0).norm();
            prop_assert!(drift <= 64.0 * Real::EPSILON * scale, "drift {drift:e}, scale {scale:e}");
        }
    }
}

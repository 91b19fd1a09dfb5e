//! Property tests (issue 15): random small scenes (particles, pins, springs with dampers, a
//! collider of any solid shape at a random pose and motion), every integrator, steps from
//! 1e-9 to 10 s. A step never panics, and either succeeds with a finite state or fails with
//! a typed error that leaves the state as it was. `MOTE_FUZZ_CASES` sets the number of cases
//! (64 here; `make fuzz` runs 1e5).

#![cfg(all(feature = "collision", feature = "implicit"))]

use mote::collision::SKIN;
use mote::integrate::INTEGRATORS;
use mote::{
    AdaptiveOptions, Collider, Dop853, Integrator, KenCarp4, Particle, Real, Scene, Shape,
    Simulation, Spring, StabilityCheck, State, TrBdf2, Tsit5, Vec3,
};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// `MOTE_FUZZ_CASES` cases (64 by default), failures kept in `properties.proptest-regressions`
/// beside this file and re-run first.
fn config() -> ProptestConfig {
    let cases = std::env::var("MOTE_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

/// The internal steps an adaptive method may take per step here: a random stiff scene at a
/// 10 s step would otherwise take up to 100,000 (Newton solves, for the implicit ones) before
/// its typed refusal, and the properties are the same at any limit.
const ADAPTIVE_MAX_STEPS: u64 = 2000;

/// Integrator `index` of the registry, the adaptive ones limited to
/// [`ADAPTIVE_MAX_STEPS`].
fn integrator(index: usize) -> Box<dyn Integrator> {
    let options = AdaptiveOptions {
        max_steps: ADAPTIVE_MAX_STEPS,
        ..AdaptiveOptions::default()
    };
    match INTEGRATORS[index].name {
        "tsit5" => Box::new(Tsit5::new(options)),
        "dop853" => Box::new(Dop853::new(options)),
        "trbdf2" => Box::new(TrBdf2::new(options)),
        "kencarp4" => Box::new(KenCarp4::new(options)),
        _ => (INTEGRATORS[index].make)(),
    }
}

fn vec3(range: Real) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// A number `10^e` for `e` uniform in `[lo, hi]`.
fn log_uniform(lo: Real, hi: Real) -> impl Strategy<Value = Real> {
    (lo..hi).prop_map(|e| (10.0 as Real).powf(e))
}

/// A collider: shape kind, size \[m\], position \[m\], velocity \[m/s\], angular velocity \[1/s\].
type ColliderCase = (u8, Real, Vec3, Vec3, Vec3);

fn collider() -> impl Strategy<Value = ColliderCase> {
    (
        0u8..5,
        log_uniform(-2.0, 1.0),
        vec3(2.0),
        vec3(3.0),
        vec3(3.0),
    )
}

#[derive(Debug, Clone)]
struct Case {
    particles: Vec<(Vec3, Vec3, Real, bool, Real)>,
    springs: Vec<(usize, usize, Real, Real)>,
    collider: Option<ColliderCase>,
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
        proptest::option::of(collider()),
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
    #![proptest_config(config())]

    /// A step never panics; it either succeeds with a finite state, or fails typed with the
    /// state as it was.
    #[test]
    fn a_step_is_finite_or_refused(case in case()) {
        let Some(scene) = scene(&case) else { return Ok(()) };
        let mut sim = Simulation::with_boxed(scene, integrator(case.integrator));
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
    #![proptest_config(config())]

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
        let mut sim = Simulation::with_boxed(scene, integrator(case.integrator));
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

/// Whether two states hold the same time, step count, positions and velocities, bit for bit.
fn same(a: &State, b: &State) -> bool {
    let bits = |x: &[Vec3]| {
        x.iter()
            .flat_map(|p| p.iter().map(|c| c.to_bits()))
            .collect::<Vec<_>>()
    };
    a.time().to_bits() == b.time().to_bits()
        && a.step() == b.step()
        && bits(a.positions()) == bits(b.positions())
        && bits(a.velocities()) == bits(b.velocities())
}

proptest! {
    #![proptest_config(config())]

    /// A refused step leaves no trace: a run that meets refusals (the case's own step, a step
    /// of 10 s, a NaN step) and then takes good steps ends, bit for bit, where a run of the
    /// good steps alone ends.
    #[test]
    fn a_refused_step_leaves_no_trace(case in case()) {
        let (Some(tried), Some(good)) = (scene(&case), scene(&case)) else { return Ok(()) };
        let mut tried = Simulation::with_boxed(tried, integrator(case.integrator));
        let mut good = Simulation::with_boxed(good, integrator(case.integrator));
        tried.set_stability_check(StabilityCheck::Ignore);
        good.set_stability_check(StabilityCheck::Ignore);
        let small = 1e-4;
        let steps = [case.dt, 10.0, Real::NAN, small, case.dt, small];
        for dt in steps.into_iter().cycle().take(2 * case.steps + 2) {
            let before = tried.state().clone();
            match tried.step(dt) {
                Ok(_) => {
                    let again = good.step(dt);
                    prop_assert!(again.is_ok(), "the good run refused dt = {dt:e}: {again:?}");
                    prop_assert!(same(tried.state(), good.state()), "after dt = {dt:e}");
                }
                Err(e) => prop_assert!(same(tried.state(), &before), "{e}"),
            }
        }
    }
}

proptest! {
    #![proptest_config(config())]

    /// Backward Euler does not gain energy on an undamped scene (springs, gravity, pins at
    /// rest; no colliders, dampers or drag). With `M (v1 - v0) = -h grad U(x1) + r` (`r` the
    /// residual the Newton solve leaves, measured here) and `x1 - x0 = h v1`,
    ///
    /// `E1 - E0 = U1 - U0 - grad U(x1) . (x1 - x0) - |v1 - v0|^2_M / 2 + v1 . r`,
    ///
    /// and `U1 - U0 - grad U(x1) . (x1 - x0) <= 0` when `U` is convex along the step. A
    /// spring's energy is not convex under compression, but it equals the convex
    /// `k/(2l) max(|d| - l, 0)^2` wherever it is stretched, which is all the inequality needs
    /// at `x1`. So wherever every spring ends the step stretched,
    /// `E1 - E0 <= v1 . r - |v1 - v0|^2_M / 2`, to round-off: 64 eps of the energies and of
    /// the work terms `|f| (|x0| + |x1|)` (each total sums at most ~30 terms, each rounded).
    #[test]
    fn backward_euler_does_not_gain_energy(case in case()) {
        let case = Case {
            particles: case
                .particles
                .iter()
                .map(|&(x, v, m, pinned, r)| (x, if pinned { Vec3::zeros() } else { v }, m, pinned, r))
                .collect(),
            springs: case.springs.iter().map(|&(a, b, k, _)| (a, b, k, 0.0)).collect(),
            collider: None,
            ..case
        };
        let Some(scene) = scene(&case) else { return Ok(()) };
        let integrator = INTEGRATORS.iter().find(|i| i.name == "backward_euler").unwrap();
        let masses = scene.masses().to_vec();
        let free: Vec<bool> = (0..masses.len()).map(|i| !scene.is_pinned(i)).collect();
        let gravity = scene.gravity();
        let links: Vec<(usize, usize, Real, Real)> = scene
            .springs()
            .map(|s| (s.a, s.b, s.stiffness, s.rest_length.unwrap_or(0.3)))
            .collect();
        let forces = |x: &[Vec3]| -> Vec<Vec3> {
            let mut f: Vec<Vec3> = masses.iter().map(|m| gravity * *m).collect();
            for &(a, b, k, l) in &links {
                let d = x[a] - x[b];
                let fa = d * (-k * (d.norm() / l - 1.0) / d.norm());
                f[a] += fa;
                f[b] -= fa;
            }
            f
        };
        let mut sim = Simulation::with_boxed(scene, (integrator.make)());
        sim.set_stability_check(StabilityCheck::Ignore);
        for _ in 0..case.steps {
            let (e0, x0, v0) = (sim.energy(), sim.state().positions().to_vec(), sim.state().velocities().to_vec());
            if sim.step(case.dt).is_err() {
                break;
            }
            let e1 = sim.energy();
            let (x1, v1) = (sim.state().positions(), sim.state().velocities());
            if links.iter().any(|&(a, b, _, l)| (x1[a] - x1[b]).norm() < l) {
                continue;
            }
            let f1 = forces(x1);
            let (mut gain_bound, mut work) = (0.0, 0.0);
            for i in (0..masses.len()).filter(|&i| free[i]) {
                let dv = v1[i] - v0[i];
                let r = dv * masses[i] - f1[i] * case.dt;
                gain_bound += v1[i].dot(&r) - 0.5 * masses[i] * dv.norm_squared();
                work += f1[i].norm() * (x0[i].norm() + x1[i].norm());
            }
            let scale = e0.scale() + e1.scale() + work;
            let gain = e1.total() - e0.total();
            prop_assert!(
                gain <= gain_bound + 64.0 * Real::EPSILON * scale,
                "gain {gain:e} J, bound {gain_bound:e} J, scale {scale:e} J"
            );
        }
    }
}

proptest! {
    #![proptest_config(config())]

    /// A particle that starts outside the collider never ends a step inside it by more than
    /// the skin the pass keeps (to the rounding of the collider's pose and the particle's
    /// position: 64 eps of their sizes).
    #[test]
    fn colliders_are_not_penetrated(case in case(), collider in collider()) {
        let case = Case { collider: Some(collider), ..case };
        let Some(scene) = scene(&case) else { return Ok(()) };
        let collider = scene.colliders()[0].clone();
        let mut sim = Simulation::with_boxed(scene, integrator(case.integrator));
        sim.set_stability_check(StabilityCheck::Ignore);
        let depth = |sim: &Simulation, i: usize| {
            let (x, t) = (sim.state().positions()[i], sim.state().time());
            sim.scene().radius(i) - collider.signed_distance(&x, t)
        };
        let outside: Vec<usize> = (0..sim.state().particle_count())
            .filter(|&i| !sim.scene().is_pinned(i) && depth(&sim, i) < 0.0)
            .collect();
        for _ in 0..case.steps {
            if sim.step(case.dt).is_err() {
                break;
            }
            let t = sim.state().time();
            for &i in &outside {
                let x = sim.state().positions()[i];
                let rounding = 64.0 * Real::EPSILON * (x.norm() + collider.position_at(t).norm());
                let d = depth(&sim, i);
                prop_assert!(d <= SKIN + rounding, "particle {i} at {x:?} is {d:e} m deep at t = {t}");
            }
        }
    }
}

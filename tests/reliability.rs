//! Reliability: inputs at the edges of what the engine accepts end in a finite state or a
//! typed error, never a NaN reported as success, a swallowed error or a hang (issue 15).

#![cfg(all(feature = "collision", feature = "implicit"))]

mod common;

use mote::{
    BackwardEuler, Collider, Force, ForceError, ForceFault, Integrator, Mat3, Particle, Real,
    Scene, SceneError, Shape, Simulation, Spring, StepError, Vec3, VelocityVerlet,
};

/// A point particle at the exact centre of a sphere, moving: the projection out of the sphere
/// has no direction there. The step must end with the particle outside (or fail typed), not
/// with NaN reported as success.
#[test]
fn a_particle_at_the_centre_of_a_sphere_is_pushed_out_finitely() {
    for integrator in [
        Box::new(VelocityVerlet::new()) as Box<dyn Integrator>,
        Box::new(BackwardEuler::default()),
    ] {
        let mut scene = Scene::new();
        scene
            .add_particle(Particle::new(Vec3::zeros()).with_velocity(Vec3::new(1.0, 0.0, 0.0)))
            .unwrap();
        let ball = Collider::new(Shape::sphere(0.5).unwrap());
        scene.add_collider(ball.clone()).unwrap();
        let mut sim = Simulation::with_boxed(scene, integrator);
        sim.step(0.01).unwrap();
        let x = sim.state().positions()[0];
        assert!(x.iter().all(|c| c.is_finite()), "{x:?}");
        assert!(
            ball.signed_distance(&x, 0.01) >= 0.0,
            "still inside at {x:?}"
        );
    }
}

/// Colliders at the edges of the numbers (radius 1e100, the largest a shape may have, or
/// 1e-300 about a particle at the centre, a box spinning at 1e308 rad/s): every step ends in
/// a finite state or a typed divergence error that leaves the state as it was, never NaN
/// reported as success.
#[test]
fn extreme_colliders_end_in_a_finite_state_or_a_typed_error() {
    let colliders = [
        Collider::new(Shape::sphere(Shape::MAX_EXTENT).unwrap()),
        Collider::new(Shape::sphere(1e-300).unwrap()),
        Collider::new(Shape::cuboid(Vec3::repeat(0.5)).unwrap())
            .moving(Vec3::zeros(), Vec3::new(0.0, 1e308, 0.0)),
    ];
    for collider in colliders {
        let mut scene = Scene::new();
        scene
            .add_particle(Particle::new(Vec3::new(0.1, 0.0, 0.0)).with_velocity(Vec3::x()))
            .unwrap();
        scene.add_collider(collider.clone()).unwrap();
        let mut sim = Simulation::new(scene, VelocityVerlet::new());
        for _ in 0..3 {
            let before = sim.state().clone();
            match sim.step(0.01) {
                Ok(_) => {
                    let s = sim.state();
                    assert!(s.first_non_finite().is_none(), "{collider:?}: {s:?}");
                }
                Err(StepError::Diverged { .. }) => assert_eq!(sim.state(), &before),
                Err(e) => panic!("{collider:?}: {e}"),
            }
        }
    }
}

/// A user force that fails once, on its second evaluation: in an implicit step that is the
/// line search's first trial. The failure is the force's, not a sign of a too-long step: it
/// must come back as `StepError::Force`, not be taken for a reason to backtrack.
#[derive(Debug, Default)]
struct FailsOnce(std::sync::atomic::AtomicUsize);

impl Force for FailsOnce {
    fn add_forces(
        &self,
        _: Real,
        _: &[Vec3],
        _: &[Vec3],
        _: &mut [Vec3],
    ) -> Result<(), ForceError> {
        let calls = self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if calls == 1 {
            Err("interrupted".into())
        } else {
            Ok(())
        }
    }

    /// A constant force: its Jacobian is zero (so Newton evaluates it only at iterates and
    /// trials, not for finite differences).
    fn add_jacobian(
        &self,
        _: Real,
        _: &[Vec3],
        _: &[Vec3],
        _: &mut mote::Jacobian<'_>,
    ) -> Option<Result<(), ForceError>> {
        Some(Ok(()))
    }
}

#[test]
fn a_force_failing_in_a_line_search_trial_is_reported() {
    let mut scene = Scene::new();
    scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
    scene.add_particle(Particle::new(Vec3::zeros())).unwrap();
    scene.add_force(FailsOnce::default()).unwrap();
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let before = sim.state().clone();
    match sim.step(0.01) {
        Err(StepError::Force {
            force: 0, source, ..
        }) => assert_eq!(source.to_string(), "interrupted"),
        other => panic!("expected the force's error, got {other:?}"),
    }
    assert_eq!(sim.state(), &before);
}

/// parry cannot query a composite shape (a triangle mesh, a height field, a compound) inside
/// a compound: such a part is refused when the compound is built, naming the part.
#[test]
fn a_compound_refuses_meshes_and_compounds_as_parts() {
    let (cube, faces) = common::unit_cube();
    let mesh = Shape::trimesh(&cube, &faces).unwrap();
    assert!(mesh.has_interior());
    let ball = || (Vec3::zeros(), Vec3::zeros(), Shape::sphere(0.5).unwrap());
    let inner = Shape::compound(vec![ball()]).unwrap();
    for (part, kind) in [(mesh, "triangle mesh"), (inner, "compound")] {
        let parts = vec![ball(), (Vec3::x(), Vec3::zeros(), part)];
        match Shape::compound(parts) {
            Err(mote::ShapeError::Degenerate {
                shape: "compound",
                reason,
            }) => {
                assert!(
                    reason.starts_with(&format!("parts[1] is a {kind}")),
                    "{reason}"
                );
            }
            other => panic!("{kind} part: {other:?}"),
        }
    }
}

/// A run's counts are checked before it starts: a step count past 2^53 (which saturated, and
/// ran for ever), a duration that is no whole number of steps (which stopped short without a
/// word), frames that cannot fit in memory (which aborted the process); and zero steps are
/// zero unconverged steps.
#[test]
fn runs_are_refused_before_they_start_when_their_counts_are_wrong() {
    let cloth = || mote::problems::cloth(32, 1e3).unwrap();
    let mut sim = Simulation::new(cloth(), VelocityVerlet::new());
    let start = sim.state().clone();
    assert!(matches!(
        sim.run(1e300, 1e-300, 1),
        Err(StepError::TooManySteps { steps }) if steps == 1e300 / 1e-300
    ));
    assert!(matches!(
        sim.run(1.0, 0.3, 1),
        Err(StepError::NotWholeSteps {
            duration: 1.0,
            dt: 0.3
        })
    ));
    // A day at 1e-4 s of cloth-32: 8.6e8 frames of 1024 particles, about 4e13 bytes.
    match sim.run(86_400.0, 1e-4, 1) {
        Err(StepError::OutOfMemory { bytes }) => assert!(bytes > 4e13 as u128, "{bytes}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(sim.state(), &start);
    assert!(sim.advance(1e-4, 0).unwrap().converged);
    // A whole number of steps to rounding runs (3e-4 / 1e-4 = 2.9999999999999996), below the
    // stable step of 1.4e-4 s.
    assert_eq!(3e-4 / 1e-4, 2.9999999999999996);
    assert_eq!(sim.run(3e-4, 1e-4, 1).unwrap().times.len(), 4);
}

/// Numbers whose derived quantities overflow are refused when the scene is built: a mass
/// whose inverse is infinite (1e-320 kg, which never moved under the implicit methods), a
/// spring whose Hooke constant `k/l` is (1e10 N on 1e-300 m); and a half-space normal
/// of 1e308 components, whose norm overflowed (it became an inert plane), is as good as one
/// of 1e-200 components (refused as zero before) or a unit one.
#[test]
fn derived_quantities_that_overflow_are_refused_or_scaled() {
    let mut scene = Scene::new();
    let tiny = Particle::new(Vec3::zeros()).with_mass(1e-320);
    assert!(matches!(
        scene.add_particle(tiny),
        Err(mote::SceneError::InvalidMass { particle: 0, .. })
    ));
    scene
        .add_particles([Particle::new(Vec3::zeros()), Particle::new(Vec3::x())])
        .unwrap();
    let spring = mote::Spring::new(0, 1, 1e10).with_rest_length(1e-300);
    assert!(matches!(
        scene.add_spring(spring),
        Err(mote::SceneError::InvalidStiffness { spring: 0, .. })
    ));
    assert_eq!(scene.spring_count(), 0);
    let below = Vec3::new(0.0, -1.0, 0.0);
    for normal in [Vec3::new(1e308, 1e308, 0.0), Vec3::new(1e-200, 1e-200, 0.0)] {
        let ground = Collider::new(Shape::half_space(normal, 0.0).unwrap());
        let unit = Collider::new(Shape::half_space(Vec3::new(1.0, 1.0, 0.0), 0.0).unwrap());
        // Both a unit normal's plane, to rounding of a few ulps of 1 m.
        approx::assert_abs_diff_eq!(
            ground.signed_distance(&below, 0.0),
            unit.signed_distance(&below, 0.0),
            epsilon = 1e-15
        );
    }
}

/// A force `f = K (x - x0)` on every particle (an anti-spring pushing particles away from
/// `x0`), with its analytic Jacobian `df/dx = K I`, or one returning `value` as its Jacobian.
#[derive(Debug)]
struct Repulsion {
    stiffness: Real,
    jacobian: Option<Real>,
}

impl Force for Repulsion {
    fn add_forces(
        &self,
        _: Real,
        x: &[Vec3],
        _: &[Vec3],
        f: &mut [Vec3],
    ) -> Result<(), ForceError> {
        for (fi, xi) in f.iter_mut().zip(x) {
            *fi += xi * self.stiffness;
        }
        Ok(())
    }

    fn add_jacobian(
        &self,
        _: Real,
        x: &[Vec3],
        _: &[Vec3],
        jacobian: &mut mote::Jacobian<'_>,
    ) -> Option<Result<(), ForceError>> {
        let k = self.jacobian.unwrap_or(self.stiffness);
        for i in 0..x.len() {
            jacobian.add(i, i, Mat3::identity() * k, Mat3::zeros());
        }
        Some(Ok(()))
    }
}

/// A force that returns NaN on particle 1.
#[derive(Debug)]
struct NanOnSecond;

impl Force for NanOnSecond {
    fn add_forces(
        &self,
        _: Real,
        _: &[Vec3],
        _: &[Vec3],
        f: &mut [Vec3],
    ) -> Result<(), ForceError> {
        f[1].y = Real::NAN;
        Ok(())
    }
}

/// Two free particles of 1 kg under gravity (so that Newton has a step to solve).
fn two_free_particles() -> Scene {
    let mut scene = Scene::new();
    scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
    scene
        .add_particles([Particle::new(Vec3::x()), Particle::new(Vec3::y())])
        .unwrap();
    scene
}

/// What is wrong with a user force's output is reported against that force, with the state
/// unchanged: a non-finite force under every integrator, a non-finite Jacobian, and a
/// Jacobian that makes the Newton matrix indefinite (`M - h^2 K I` with `K h^2 = 4 m`: no
/// projection of springs can make it positive definite). The third force is the culprit in
/// both Newton cases, after two harmless ones.
#[test]
fn a_faulty_user_force_is_named() {
    fn fault(sim: &mut Simulation) -> (usize, ForceFault) {
        let before = sim.state().clone();
        let fault = match sim.step(0.1) {
            Err(StepError::Force { force, source, .. }) => (
                force,
                *source.downcast::<ForceFault>().expect("a ForceFault"),
            ),
            other => panic!("expected a force fault, got {other:?}"),
        };
        assert_eq!(sim.state(), &before);
        fault
    }
    let harmless = || Repulsion {
        stiffness: 0.0,
        jacobian: None,
    };
    for integrator in mote::integrate::INTEGRATORS {
        let mut scene = two_free_particles();
        scene.add_force(harmless()).unwrap();
        scene.add_force(NanOnSecond).unwrap();
        let mut sim = Simulation::with_boxed(scene, (integrator.make)());
        assert_eq!(
            fault(&mut sim),
            (1, ForceFault::NonFiniteForce { particle: 1 }),
            "{}",
            integrator.name
        );
    }
    let faulty = [
        (
            Repulsion {
                stiffness: 0.0,
                jacobian: Some(Real::INFINITY),
            },
            ForceFault::NonFiniteJacobian { i: 0, j: 0 },
        ),
        (
            Repulsion {
                stiffness: 400.0,
                jacobian: None,
            },
            ForceFault::IndefiniteJacobian,
        ),
    ];
    for (force, expected) in faulty {
        let mut scene = two_free_particles();
        scene.add_force(harmless()).unwrap();
        scene.add_force(harmless()).unwrap();
        scene.add_force(force).unwrap();
        let mut sim = Simulation::new(scene, BackwardEuler::default());
        assert_eq!(fault(&mut sim), (2, expected));
    }
}

/// A run whose step fails midway keeps the frames recorded before it: forward Euler on a
/// stiff chain at a step past its stability limit, stopped by the energy guard.
#[test]
fn a_run_that_fails_midway_keeps_its_frames() {
    let scene = mote::problems::chain(10, 1e6, 0.0, 0.01, 0.05).unwrap();
    let mut sim = Simulation::new(scene, mote::ForwardEuler::new());
    sim.set_stability_check(mote::StabilityCheck::Ignore);
    sim.set_energy_guard(Some(1e3));
    let failed = sim.run_while(10.0, 1e-3, 1, || true).unwrap_err();
    let step = match failed.error {
        StepError::EnergyGrowth { step, .. } | StepError::Diverged { step, .. } => step,
        other => panic!("expected a blow-up, got {other}"),
    };
    let frames = &failed.trajectory;
    assert!(step > 1);
    assert_eq!(frames.times.len() as u64, step);
    assert_eq!(frames.stats.steps, step - 1);
    assert_eq!(sim.state().step(), step - 1);
    let n = sim.state().particle_count();
    assert_eq!(
        &frames.positions[frames.positions.len() - n..],
        sim.state().positions()
    );
}

/// Shapes larger than the collision queries can square are refused, naming the parameter:
/// parry's contact search indexed out of bounds and panicked in every step on a height field
/// of 1e200 m heights.
#[test]
fn shapes_beyond_the_largest_extent_are_refused() {
    let huge = 1e150;
    let refused = [
        Shape::sphere(huge).unwrap_err(),
        Shape::cuboid(Vec3::new(1.0, huge, 1.0)).unwrap_err(),
        Shape::capsule(Vec3::x() * huge, -Vec3::x() * huge, 0.3).unwrap_err(),
        Shape::height_field(&[vec![1e200, -1e200], vec![0.0, 0.0]], Vec3::repeat(1.0)).unwrap_err(),
        Shape::height_field(&[vec![1e60, 0.0], vec![0.0, 0.0]], Vec3::repeat(1e60)).unwrap_err(),
        Shape::half_space(Vec3::y(), huge).unwrap_err(),
    ];
    let parameters: Vec<String> = refused
        .iter()
        .map(|e| match e {
            mote::ShapeError::TooLarge { parameter, .. } => parameter.clone(),
            other => panic!("expected TooLarge, got {other}"),
        })
        .collect();
    assert_eq!(
        parameters,
        [
            "radius",
            "half_extents.y",
            "a",
            "heights[0][0]",
            "heights[0][0] * scale.y",
            "offset"
        ]
    );
    // A normal is a direction: its size does not matter (see below).
    assert!(Shape::half_space(Vec3::y() * 1e300, 0.0).is_ok());
}

/// A falling particle of 1e-200 kg: backward Euler from rest moves it by exactly the free
/// fall of one step, `v' = g dt` (to rounding), as for any mass; the residual's norm
/// underflowed (its square is 1e-400) and the step "converged" without moving.
#[test]
fn a_tiny_mass_falls_like_any_other() {
    for mass in [1.0, 1e-200, 1e-300] {
        let mut scene = Scene::new();
        scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
        scene
            .add_particle(Particle::new(Vec3::zeros()).with_mass(mass))
            .unwrap();
        let mut sim = Simulation::new(scene, BackwardEuler::default());
        sim.step(0.1).unwrap();
        let v = sim.state().velocities()[0];
        // Gravity is linear: one Newton step is exact to a few ulps of 0.98 m/s.
        assert!(
            (v.y + 0.98).abs() <= 8.0 * Real::EPSILON,
            "m = {mass:e}: v = {v:?}"
        );
    }
}

/// A scene too large to hold is an error, not an abort, and the scene asked to grow is
/// unchanged: `cloth(2^40)` overflowed `n^2` and pushed springs until the machine ran out of
/// memory (killed in 42 s here); a particle count past what a scene holds (32-bit endpoints)
/// or past what memory can hold is refused before anything is built. The sizes are chosen so
/// that the allocations asked for (hundreds of GB to TB) exceed any machine this runs on.
#[test]
fn scenes_too_large_to_hold_are_refused() {
    use mote::problems::{cloth, hanging_block};
    const MAX: usize = u32::MAX as usize;
    assert!(matches!(
        cloth(1 << 40, 1e3),
        Err(SceneError::TooManyParticles {
            count: usize::MAX,
            max: MAX
        })
    ));
    assert!(matches!(
        cloth(70_000, 1e3),
        Err(SceneError::TooManyParticles {
            count: 4_900_000_000,
            max: MAX
        })
    ));
    assert!(matches!(
        hanging_block(1 << 22, 1e3),
        Err(SceneError::TooManyParticles {
            count: usize::MAX,
            max: MAX
        })
    ));
    // 1600^3 = 4.1e9 particles fit 32 bits; their 3.7e10 springs (about 2 TB) do not fit memory.
    match hanging_block(1600, 1e3) {
        Err(SceneError::OutOfMemory {
            what: "springs",
            count,
        }) => {
            assert_eq!(count, 9 * 1600 * 1600 * 1600)
        }
        other => panic!("{other:?}"),
    }
    let mut scene = cloth(4, 1e3).unwrap();
    let before = scene.clone();
    let particle = Particle::new(Vec3::zeros());
    // An endless iterator says so in its size hint.
    assert!(matches!(
        scene.add_particles(std::iter::repeat(particle)),
        Err(SceneError::TooManyParticles { max: MAX, .. })
    ));
    // 4e9 particles of about 80 bytes each, 320 GB.
    let many = 4_000_000_000;
    assert!(matches!(
        scene.add_particles(std::iter::repeat_n(particle, many)),
        Err(SceneError::OutOfMemory { what: "particles", count }) if count == many
    ));
    let spring = Spring::new(0, 1, 1e3);
    assert!(matches!(
        scene.add_springs(std::iter::repeat_n(spring, many)),
        Err(SceneError::OutOfMemory { what: "springs", count }) if count == many
    ));
    assert_eq!(scene.particle_count(), before.particle_count());
    assert_eq!(scene.spring_count(), before.spring_count());
    assert_eq!(scene.initial_state(), before.initial_state());
}

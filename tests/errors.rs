//! Bad input gets a typed error naming the culprit, and leaves the scene or state as it was.
//! Every variant of `SceneError` and `StepError` is reached here.
// The lean build (`--no-default-features`) leaves out the tests that need the implicit or
// collision features, and some helpers with them.
#![cfg_attr(not(all(feature = "implicit", feature = "collision")), allow(unused))]

mod common;
use common::Oscillator;
#[cfg(feature = "implicit")]
use mote::{BackwardEuler, NewtonOptions, TrBdf2};
use mote::{
    Coupling, Force, ForceError, ForwardEuler, Integrator, Particle, Quantity, Real, Scene,
    SceneError, Simulation, Spring, StepError, SymplecticEuler, Vec3, problems,
};

fn two_particles() -> Scene {
    let mut scene = Scene::new();
    scene
        .add_particles([Particle::new(Vec3::zeros()), Particle::new(Vec3::x())])
        .unwrap();
    scene
}

#[test]
fn invalid_particles_are_refused_and_the_scene_is_unchanged() {
    let mut scene = two_particles();
    for (mass, position, velocity, expected) in [
        (
            -1.0,
            Vec3::zeros(),
            Vec3::zeros(),
            SceneError::InvalidMass {
                particle: 3,
                mass: -1.0,
            },
        ),
        (
            0.0,
            Vec3::zeros(),
            Vec3::zeros(),
            SceneError::InvalidMass {
                particle: 3,
                mass: 0.0,
            },
        ),
        (
            1.0,
            Vec3::new(0.0, Real::NAN, 0.0),
            Vec3::zeros(),
            SceneError::NonFiniteParticle {
                particle: 3,
                quantity: Quantity::Position,
            },
        ),
        (
            1.0,
            Vec3::zeros(),
            Vec3::new(Real::INFINITY, 0.0, 0.0),
            SceneError::NonFiniteParticle {
                particle: 3,
                quantity: Quantity::Velocity,
            },
        ),
    ] {
        // The bad particle comes second in the batch: the first (pinned, with a radius of its
        // own) must not be added either, nor leave a trace (particles are appended as they
        // are checked, and taken back).
        let before = (scene.initial_state(), scene.masses().to_vec());
        let batch = [
            Particle::new(Vec3::y()).with_radius(0.5).pinned(),
            Particle::new(position)
                .with_mass(mass)
                .with_velocity(velocity),
        ];
        assert_eq!(scene.add_particles(batch), Err(expected.clone()));
        assert_eq!(scene.particle_count(), 2, "{expected}");
        assert_eq!((scene.initial_state(), scene.masses().to_vec()), before);
        assert_eq!(
            scene.inverse_masses().iter().filter(|&&w| w > 0.0).count(),
            2
        );
        // No particle has a radius of its own: the next one added takes the scene's.
        let next = scene.add_particle(Particle::new(Vec3::x())).unwrap();
        assert_eq!((next, scene.radius(next)), (2, scene.particle_radius()));
        scene = two_particles();
    }
    let nan_mass = scene.add_particle(Particle::new(Vec3::zeros()).with_mass(Real::NAN));
    assert!(matches!(
        nan_mass,
        Err(SceneError::InvalidMass { particle: 2, .. })
    ));
    assert_eq!(
        scene.pin(7),
        Err(SceneError::ParticleOutOfRange {
            particle: 7,
            particle_count: 2
        })
    );
}

#[test]
fn invalid_springs_are_refused_and_the_scene_is_unchanged() {
    let mut scene = two_particles();
    scene.add_particle(Particle::new(Vec3::x())).unwrap(); // coincides with particle 1
    let cases = [
        (
            Spring::new(0, 5, 1.0),
            SceneError::SpringEndpointOutOfRange {
                spring: 1,
                particle: 5,
                particle_count: 3,
            },
        ),
        (
            Spring::new(1, 1, 1.0),
            SceneError::SpringToItself {
                spring: 1,
                particle: 1,
            },
        ),
        (
            Spring::new(0, 1, 1.0).with_rest_length(0.0),
            SceneError::InvalidRestLength {
                spring: 1,
                rest_length: 0.0,
            },
        ),
        // The default rest length is the initial distance, zero for coincident endpoints.
        (
            Spring::new(1, 2, 1.0),
            SceneError::InvalidRestLength {
                spring: 1,
                rest_length: 0.0,
            },
        ),
        (
            Spring::new(0, 1, -3.0),
            SceneError::InvalidStiffness {
                spring: 1,
                stiffness: -3.0,
            },
        ),
        (
            Spring::new(0, 1, 1.0).with_damping(-0.5),
            SceneError::InvalidDamping {
                spring: 1,
                damping: -0.5,
            },
        ),
    ];
    for (bad, expected) in cases {
        assert_eq!(
            scene.add_springs([Spring::new(0, 2, 1.0), bad]),
            Err(expected.clone())
        );
        assert_eq!(scene.spring_count(), 0, "{expected}");
    }
    let nan = scene.add_spring(Spring::new(0, 1, Real::NAN));
    assert!(matches!(
        nan,
        Err(SceneError::InvalidStiffness { spring: 0, .. })
    ));
    let message = scene
        .add_spring(Spring::new(0, 1, 1.0).with_rest_length(0.0))
        .unwrap_err()
        .to_string();
    assert_eq!(
        message,
        "springs[0]: rest length must be finite and > 0, got 0"
    );
}

#[test]
fn invalid_scene_parameters_are_refused() {
    let mut scene = Scene::new();
    assert_eq!(
        scene
            .set_gravity(Vec3::new(0.0, Real::NAN, 0.0))
            .unwrap_err()
            .to_string(),
        "gravity: invalid value NaN"
    );
    assert!(matches!(
        scene.set_drag(-1.0),
        Err(SceneError::InvalidParameter { name: "drag", .. })
    ));
    assert_eq!(scene.gravity(), Vec3::zeros());

    #[derive(Debug)]
    struct Couples(Vec<usize>);
    impl Force for Couples {
        fn add_forces(
            &self,
            _: Real,
            _: &[Vec3],
            _: &[Vec3],
            _: &mut [Vec3],
        ) -> Result<(), ForceError> {
            Ok(())
        }
        fn coupling(&self) -> Coupling {
            Coupling::Dense(self.0.clone())
        }
    }
    let mut scene = two_particles();
    assert_eq!(
        scene.add_force(Couples(vec![0, 4])),
        Err(SceneError::ForceParticleOutOfRange {
            force: 0,
            particle: 4,
            particle_count: 2
        })
    );
    assert_eq!(scene.force_count(), 0);
}

#[cfg(feature = "implicit")]
#[test]
fn invalid_time_steps_are_refused() {
    let scene = Oscillator::UNIT.scene();
    let state = scene.initial_state();
    let mut out = state.clone();
    // A subnormal step too: a stage of an implicit method, a fraction of it, would round to
    // zero and divide (TR-BDF2 reported a divergence at dt = 5e-324).
    for dt in [
        0.0,
        -0.1,
        Real::NAN,
        Real::INFINITY,
        5e-324,
        Real::MIN_POSITIVE / 2.0,
    ] {
        for mut method in [
            Box::new(SymplecticEuler::new()) as Box<dyn Integrator>,
            Box::new(BackwardEuler::default()),
            Box::new(TrBdf2::default()),
        ] {
            let error = method.step(&scene, &state, &mut out, dt).unwrap_err();
            assert!(
                matches!(error, StepError::InvalidTimeStep { .. }),
                "{error}"
            );
        }
    }
}

#[test]
fn a_thread_count_of_zero_or_above_the_limit_is_refused_and_the_pool_kept() {
    // A pool of 100,000 threads took minutes to start (and Ctrl-C could not stop it).
    let mut sim = Simulation::new(problems::cloth(4, 1e3).unwrap(), SymplecticEuler::new());
    sim.set_threads(Some(2)).unwrap();
    for n in [0, Simulation::MAX_THREADS + 1, 100_000, usize::MAX] {
        match sim.set_threads(Some(n)) {
            Err(StepError::InvalidRun {
                parameter: "threads",
                value,
            }) => assert_eq!(value, n as Real),
            other => panic!("{n} threads: {other:?}"),
        }
        assert_eq!(sim.threads(), 2, "the pool set before is kept");
    }
}

#[test]
fn a_state_of_the_wrong_size_is_refused() {
    let scene = Oscillator::UNIT.scene();
    let other = problems::chain(3, 1.0, 0.0, 1.0, 1.0)
        .unwrap()
        .initial_state();
    let mut out = other.clone();
    let error = ForwardEuler::new()
        .step(&scene, &other, &mut out, 0.1)
        .unwrap_err();
    assert!(matches!(
        error,
        StepError::StateMismatch {
            scene_particles: 2,
            state_particles: 4
        }
    ));
    let mut sim = Simulation::new(scene, ForwardEuler::new());
    assert!(sim.set_state(other).is_err());
}

/// A state with a non-finite time, position or velocity is refused by name, and the
/// simulation keeps the state it had.
#[test]
fn a_non_finite_state_is_refused() {
    let scene = Oscillator::UNIT.scene();
    let mut sim = Simulation::new(scene.clone(), ForwardEuler::new());
    let mut bad = scene.initial_state();
    bad.velocities_mut()[1].z = Real::NAN;
    assert!(matches!(
        sim.set_state(bad),
        Err(StepError::InvalidState {
            particle: 1,
            quantity: Quantity::Velocity
        })
    ));
    let mut late = scene.initial_state();
    late.set_time(Real::INFINITY);
    assert!(matches!(
        sim.set_state(late),
        Err(StepError::InvalidTime { time }) if time == Real::INFINITY
    ));
    assert_eq!(sim.state(), &scene.initial_state());
}

#[cfg(feature = "implicit")]
#[test]
fn newton_that_runs_out_of_iterations_is_reported() {
    // One iteration cannot solve a nonlinear step; without accept_unconverged it is an error
    // and the simulation state is unchanged.
    let mut scene = problems::cloth(6, 1e4).unwrap();
    scene.set_drag(0.0).unwrap();
    let options = NewtonOptions {
        max_iterations: 1,
        ..Default::default()
    };
    let mut sim = Simulation::new(scene, BackwardEuler::new(options));
    let before = sim.state().clone();
    match sim.step(1.0 / 60.0) {
        Err(StepError::NewtonDidNotConverge {
            step: 1,
            iterations: 1,
            residual,
        }) => {
            assert!(residual > 0.0 && residual.is_finite())
        }
        other => panic!("expected NewtonDidNotConverge, got {other:?}"),
    }
    assert_eq!(sim.state(), &before);
}

#[cfg(feature = "implicit")]
#[test]
fn a_failing_user_force_is_passed_through() {
    #[derive(Debug)]
    struct Fails;
    impl Force for Fails {
        fn add_forces(
            &self,
            t: Real,
            _: &[Vec3],
            _: &[Vec3],
            _: &mut [Vec3],
        ) -> Result<(), ForceError> {
            if t > 0.05 {
                Err("sensor offline".into())
            } else {
                Ok(())
            }
        }
    }
    let mut scene = Oscillator::UNIT.scene();
    scene.add_force(Fails).unwrap();
    for method in [
        Box::new(SymplecticEuler::new()) as Box<dyn Integrator>,
        Box::new(BackwardEuler::default()),
    ] {
        let mut sim = Simulation::with_boxed(scene.clone(), method);
        let error = sim.advance(0.02, 10).unwrap_err();
        match &error {
            StepError::Force {
                step,
                force: 0,
                source,
            } => {
                assert!(*step >= 3 && *step <= 4, "step {step}");
                assert_eq!(source.to_string(), "sensor offline");
            }
            other => panic!("expected Force, got {other}"),
        }
        assert!(
            error
                .to_string()
                .contains("forces[0] failed: sensor offline")
        );
    }
}

#[test]
fn divergence_names_the_step_and_the_particle() {
    let osc = Oscillator {
        k: 1e6,
        ..Oscillator::UNIT
    };
    let mut sim = Simulation::new(osc.scene(), ForwardEuler::new());
    let error = sim.advance(0.1, 10_000).unwrap_err();
    let StepError::Diverged {
        step,
        particle,
        quantity,
    } = error
    else {
        panic!("expected Diverged, got {error}");
    };
    assert_eq!(particle, 1);
    assert!(matches!(quantity, Quantity::Position | Quantity::Velocity));
    assert_eq!(sim.state().step() + 1, step);
    assert!(sim.state().first_non_finite().is_none());
}

#[cfg(feature = "collision")]
/// Shapes refuse bad geometry with the shape and parameter named; materials and placements
/// are refused when the collider is added, and the scene keeps its colliders.
#[test]
fn invalid_shapes_and_colliders_are_refused() {
    use mote::{Collider, Material, Shape, ShapeError};
    assert_eq!(
        Shape::sphere(-1.0).unwrap_err(),
        ShapeError::NotPositive {
            shape: "sphere",
            parameter: "radius",
            value: -1.0
        }
    );
    assert!(matches!(
        Shape::cuboid(Vec3::new(1.0, Real::NAN, 1.0)),
        Err(ShapeError::NonFinite {
            shape: "cuboid",
            ..
        })
    ));
    assert!(matches!(
        Shape::half_space(Vec3::zeros(), 0.0),
        Err(ShapeError::Degenerate { .. })
    ));
    let tri = [Vec3::zeros(), Vec3::x(), Vec3::y()];
    assert_eq!(
        Shape::trimesh(&tri, &[[0, 1, 3]]).unwrap_err(),
        ShapeError::IndexOutOfRange {
            triangle: 0,
            index: 3,
            vertex_count: 3
        }
    );
    let flat = [Vec3::zeros(), Vec3::x(), Vec3::x() * 2.0];
    let degenerate = Shape::trimesh(&flat, &[[0, 1, 2]]).unwrap_err();
    assert!(degenerate.to_string().contains("zero area"), "{degenerate}");
    assert!(matches!(
        Shape::convex_hull(&tri),
        Err(ShapeError::Degenerate { .. })
    ));
    assert!(matches!(
        Shape::height_field(&[vec![0.0, 1.0]], Vec3::repeat(1.0)),
        Err(ShapeError::Degenerate { .. })
    ));
    let missing = Shape::trimesh_from_obj("/nonexistent/mesh.obj").unwrap_err();
    assert!(matches!(missing, ShapeError::Obj { .. }), "{missing}");

    let mut scene = two_particles();
    let ball = || Collider::new(Shape::sphere(1.0).unwrap());
    scene.add_collider(ball()).unwrap();
    for (collider, parameter, value) in [
        (
            ball().with_material(Material::restitution(1.5)),
            "restitution",
            1.5,
        ),
        (
            ball().with_material(Material::restitution(-0.1)),
            "restitution",
            -0.1,
        ),
        (
            ball().with_material(Material::inelastic().with_friction(-1.0)),
            "friction",
            -1.0,
        ),
        (
            ball().at(Vec3::new(Real::INFINITY, 0.0, 0.0)),
            "position",
            Real::INFINITY,
        ),
        (
            ball().moving(Vec3::new(0.0, Real::NAN, 0.0), Vec3::zeros()),
            "velocity",
            Real::NAN,
        ),
    ] {
        let err = scene.add_colliders([ball(), collider]).unwrap_err();
        match err {
            SceneError::InvalidCollider {
                collider: 2,
                parameter: p,
                value: v,
            } if p == parameter && (v == value || v.is_nan() && value.is_nan()) => {}
            other => panic!("{parameter}: {other}"),
        }
        assert_eq!(scene.collider_count(), 1);
    }
    let err = scene
        .add_particle(Particle::new(Vec3::zeros()).with_radius(-0.1))
        .unwrap_err();
    assert_eq!(
        err,
        SceneError::InvalidRadius {
            particle: 2,
            radius: -0.1
        }
    );
    assert!(scene.set_particle_radius(Real::NAN).is_err());
    assert_eq!(
        err.to_string(),
        "particles[2]: radius must be finite and >= 0, got -0.1"
    );
}

#[cfg(feature = "collision")]
/// A closed mesh read from an OBJ file (quads fanned into triangles, given inward-facing) is
/// oriented outwards: a point inside it is inside.
#[test]
fn a_closed_mesh_from_an_obj_file_has_an_inside() {
    use mote::{Collider, Shape};
    let path = std::env::temp_dir().join(format!("mote-cube-{}.obj", std::process::id()));
    // A unit cube with every face listed clockwise seen from outside (inward normals).
    let faces = [
        [1, 2, 4, 3],
        [5, 7, 8, 6],
        [1, 5, 6, 2],
        [3, 4, 8, 7],
        [1, 3, 7, 5],
        [2, 6, 8, 4],
    ];
    let mut text = String::from("# cube\n");
    for i in 0..8 {
        text += &format!("v {} {} {}\n", i & 1, (i >> 1) & 1, (i >> 2) & 1);
    }
    for f in faces {
        text += &format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]);
    }
    std::fs::write(&path, text).unwrap();
    let shape = Shape::trimesh_from_obj(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(shape.has_interior());
    let cube = Collider::new(shape);
    // A projection on the faces of a unit cube: exact to a few ulps of 1 m.
    let ulps = 16.0 * f64::EPSILON;
    let centre = cube.signed_distance(&Vec3::repeat(0.5), 0.0);
    approx::assert_abs_diff_eq!(centre, -0.5, epsilon = ulps);
    let above = cube.signed_distance(&Vec3::new(0.5, 0.5, 2.0), 0.0);
    approx::assert_abs_diff_eq!(above, 1.0, epsilon = ulps);
}

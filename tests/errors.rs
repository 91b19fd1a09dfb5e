//! Bad input gets a typed error naming the culprit, and leaves the scene or state as it was.
//! Every variant of `SceneError` and `StepError` is reached here.

mod common;
use common::Oscillator;
use mote::{
    BackwardEuler, Coupling, Force, ForceError, ForwardEuler, Integrator, NewtonOptions, Particle,
    Quantity, Real, Scene, SceneError, Simulation, Spring, StepError, SymplecticEuler, Vec3,
    problems,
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
        // The bad particle comes second in the batch: the first must not be added either.
        let batch = [
            Particle::new(Vec3::y()),
            Particle::new(position)
                .with_mass(mass)
                .with_velocity(velocity),
        ];
        assert_eq!(scene.add_particles(batch), Err(expected.clone()));
        assert_eq!(scene.particle_count(), 2, "{expected}");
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

#[test]
fn invalid_time_steps_are_refused() {
    let scene = Oscillator::UNIT.scene();
    let state = scene.initial_state();
    let mut out = state.clone();
    for dt in [0.0, -0.1, Real::NAN, Real::INFINITY] {
        for mut method in [
            Box::new(SymplecticEuler::new()) as Box<dyn Integrator>,
            Box::new(BackwardEuler::default()),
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
        let error = sim.run(0.02, 10).unwrap_err();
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
    let error = sim.run(0.1, 10_000).unwrap_err();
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

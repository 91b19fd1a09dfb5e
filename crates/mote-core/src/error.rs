//! Typed errors: what went wrong and where.
//!
//! [`SceneError`] refuses an invalid scene when it is built (the scene is left as it was);
//! [`StepError`] reports a step that could not be taken (the state is left as it was).

use std::fmt;

use crate::math::Real;

/// Which per-particle quantity an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Position \[m\].
    Position,
    /// Velocity [m/s].
    Velocity,
    /// Net force \[N\].
    Force,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Quantity::Position => "position",
            Quantity::Velocity => "velocity",
            Quantity::Force => "force",
        })
    }
}

/// A scene description was refused. Each variant names the culprit.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneError {
    /// A particle's mass is negative, zero or not finite (pin the particle to make it immovable).
    InvalidMass {
        /// Index the particle has (or would have had).
        particle: usize,
        /// The mass given \[kg\].
        mass: Real,
    },
    /// A particle's position or velocity has a non-finite component.
    NonFiniteParticle {
        /// Index the particle has (or would have had).
        particle: usize,
        /// Which quantity is not finite.
        quantity: Quantity,
    },
    /// A particle index does not exist in the scene.
    ParticleOutOfRange {
        /// The index given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
    /// A spring endpoint does not exist.
    SpringEndpointOutOfRange {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The endpoint given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
    /// A spring joins a particle to itself.
    SpringToItself {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The particle at both ends.
        particle: usize,
    },
    /// A spring's rest length is not a finite positive number (also when the default rest
    /// length, the initial distance, is zero).
    InvalidRestLength {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The rest length \[m\].
        rest_length: Real,
    },
    /// A spring's stiffness is negative or not finite.
    InvalidStiffness {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The stiffness [N per unit strain].
        stiffness: Real,
    },
    /// A spring's damping coefficient is negative or not finite.
    InvalidDamping {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The damping coefficient [N s/m].
        damping: Real,
    },
    /// A scene-wide parameter is invalid (non-finite gravity, negative drag, …).
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// The value given (the first offending component for a vector).
        value: Real,
    },
    /// A particle's radius is negative or not finite.
    InvalidRadius {
        /// Index the particle has (or would have had).
        particle: usize,
        /// The radius given \[m\].
        radius: Real,
    },
    /// A collider's placement, motion or material is invalid (restitution outside \[0, 1\],
    /// negative friction, a non-finite position or velocity).
    InvalidCollider {
        /// Index the collider has (or would have had).
        collider: usize,
        /// The offending parameter (`"restitution"`, `"friction"`, `"velocity"`, …).
        parameter: &'static str,
        /// The value given (the first offending component for a vector).
        value: Real,
    },
    /// A user force declared a coupling with a particle that does not exist.
    ForceParticleOutOfRange {
        /// Index of the user force.
        force: usize,
        /// The particle given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SceneError::InvalidMass { particle, mass } => write!(
                f,
                "particles[{particle}]: mass must be finite and > 0 (pin the particle instead), got {mass}"
            ),
            SceneError::NonFiniteParticle { particle, quantity } => {
                write!(f, "particles[{particle}]: {quantity} is not finite")
            }
            SceneError::ParticleOutOfRange {
                particle,
                particle_count,
            } => write!(
                f,
                "particle index {particle} out of range (the scene has {particle_count} particles)"
            ),
            SceneError::SpringEndpointOutOfRange {
                spring,
                particle,
                particle_count,
            } => write!(
                f,
                "springs[{spring}]: endpoint {particle} out of range (the scene has {particle_count} particles)"
            ),
            SceneError::SpringToItself { spring, particle } => {
                write!(f, "springs[{spring}]: joins particle {particle} to itself")
            }
            SceneError::InvalidRestLength {
                spring,
                rest_length,
            } => write!(
                f,
                "springs[{spring}]: rest length must be finite and > 0, got {rest_length}"
            ),
            SceneError::InvalidStiffness { spring, stiffness } => write!(
                f,
                "springs[{spring}]: stiffness must be finite and >= 0, got {stiffness}"
            ),
            SceneError::InvalidDamping { spring, damping } => write!(
                f,
                "springs[{spring}]: damping must be finite and >= 0, got {damping}"
            ),
            SceneError::InvalidParameter { name, value } => {
                write!(f, "{name}: invalid value {value}")
            }
            SceneError::InvalidRadius { particle, radius } => write!(
                f,
                "particles[{particle}]: radius must be finite and >= 0, got {radius}"
            ),
            SceneError::InvalidCollider {
                collider,
                parameter,
                value,
            } => {
                let rule = match parameter {
                    "restitution" => "must be in [0, 1]",
                    "friction" => "must be finite and >= 0",
                    _ => "must be finite",
                };
                write!(f, "colliders[{collider}]: {parameter} {rule}, got {value}")
            }
            SceneError::ForceParticleOutOfRange {
                force,
                particle,
                particle_count,
            } => write!(
                f,
                "forces[{force}]: couples particle {particle}, out of range (the scene has {particle_count} particles)"
            ),
        }
    }
}

impl std::error::Error for SceneError {}

/// The error a user force returns; it is passed through unchanged in [`StepError::Force`].
pub type ForceError = Box<dyn std::error::Error + Send + Sync>;

/// A step could not be taken. The state given to the step is unchanged.
#[derive(Debug)]
pub enum StepError {
    /// The step size is not a finite positive number.
    InvalidTimeStep {
        /// The step size given \[s\].
        dt: Real,
    },
    /// The step produced a non-finite value: the method is unstable at this step size.
    Diverged {
        /// The step that failed (1 for the first step from the initial state).
        step: u64,
        /// The first particle with a non-finite value.
        particle: usize,
        /// Which quantity blew up.
        quantity: Quantity,
    },
    /// Newton's method did not reach its tolerance within its iteration budget.
    NewtonDidNotConverge {
        /// The step that failed.
        step: u64,
        /// Newton iterations taken.
        iterations: usize,
        /// Final residual (the largest velocity error [m/s], see [`crate::NewtonOptions`]).
        residual: Real,
    },
    /// The state does not fit the scene (particle count differs).
    StateMismatch {
        /// Particles in the scene.
        scene_particles: usize,
        /// Particles in the state.
        state_particles: usize,
    },
    /// An explicit integrator was given a step above the scene's stable step and the
    /// simulation was asked to refuse such steps ([`crate::StabilityCheck::Refuse`]).
    UnstableStep {
        /// The step given \[s\].
        dt: Real,
        /// The estimated largest stable step \[s\] ([`crate::stability::stable_dt`]).
        stable_dt: Real,
        /// The integrator's name.
        integrator: &'static str,
    },
    /// The energy grew by more than the simulation's guard factor in one step
    /// ([`crate::Simulation::set_energy_guard`]); the state is the one before the step.
    EnergyGrowth {
        /// The step that failed.
        step: u64,
        /// Energy after the step over energy before (in magnitude).
        ratio: Real,
        /// The guard factor.
        factor: Real,
    },
    /// A user force returned an error; it is passed through unchanged.
    Force {
        /// The step that failed.
        step: u64,
        /// Index of the user force in the scene.
        force: usize,
        /// The error the force returned.
        source: ForceError,
    },
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::InvalidTimeStep { dt } => {
                write!(f, "dt: time step must be finite and > 0, got {dt}")
            }
            StepError::Diverged {
                step,
                particle,
                quantity,
            } => write!(
                f,
                "step {step} diverged: particles[{particle}] {quantity} is not finite (reduce dt or use an implicit integrator)"
            ),
            StepError::NewtonDidNotConverge {
                step,
                iterations,
                residual,
            } => write!(
                f,
                "step {step}: Newton did not converge in {iterations} iterations (residual {residual:e} m/s)"
            ),
            StepError::UnstableStep {
                dt,
                stable_dt,
                integrator,
            } => {
                if *stable_dt == 0.0 {
                    write!(
                        f,
                        "dt = {dt:e} s: {integrator} gains energy at every step on this scene's undamped oscillations; use an implicit integrator (backward Euler, implicit midpoint)"
                    )
                } else {
                    write!(
                        f,
                        "dt = {dt:e} s is above the largest stable step of {integrator} for this scene, about {stable_dt:e} s: take a smaller step or an implicit integrator (backward Euler, implicit midpoint)"
                    )
                }
            }
            StepError::EnergyGrowth {
                step,
                ratio,
                factor,
            } => write!(
                f,
                "step {step} diverged: the energy grew {ratio:e} times in one step (the guard allows {factor}); reduce dt or use an implicit integrator"
            ),
            StepError::StateMismatch {
                scene_particles,
                state_particles,
            } => write!(
                f,
                "state has {state_particles} particles but the scene has {scene_particles}"
            ),
            StepError::Force {
                step,
                force,
                source,
            } => write!(f, "step {step}: forces[{force}] failed: {source}"),
        }
    }
}

impl std::error::Error for StepError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StepError::Force { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

//! The mote particle-system engine: scenes of particles, gravity, drag, springs and dampers;
//! colliders with time-of-impact response; explicit and implicit integrators; energy,
//! momentum, stable-step estimates and work counters for every step; built-in accuracy
//! problems for the reports.
//!
//! Users normally depend on the `mote` crate, which re-exports this one.

#![warn(missing_docs)]

pub mod collision;
pub mod diagnostics;
pub mod error;
pub mod forces;
pub mod integrate;
pub(crate) mod linsolve;
pub mod math;
pub mod problems;
pub mod report;
pub mod scene;
pub mod simulation;
pub mod stability;
pub mod state;

pub use collision::{Collider, Material, Response, Shape, ShapeError};
pub use diagnostics::{Energy, StepStats};
pub use error::{ForceError, Quantity, SceneError, StepError};
pub use forces::{Coupling, Force, Jacobian};
pub use integrate::{
    BackwardEuler, ForwardEuler, Hessian, ImplicitMidpoint, Integrator, LinearSolver,
    NewtonOptions, Rk4, SymplecticEuler, VelocityVerlet,
};
pub use math::{Mat3, Real, Vec3};
pub use scene::{Particle, Scene, Spring};
pub use simulation::{Simulation, StabilityCheck};
pub use stability::FrequencyEstimate;
pub use state::State;

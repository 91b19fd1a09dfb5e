//! # mote — particle systems you can trust and measure
//!
//! Build a scene (particles with mass, gravity, drag, springs with dampers, your own forces),
//! pick an integrator, step it, and read back the energy, the momentum and the work each step
//! did ([`StepStats`]).
//!
//! ```
//! use mote::{BackwardEuler, Particle, Scene, Simulation, Spring, Vec3};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut scene = Scene::new();
//! scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
//! let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
//! let bob = scene.add_particle(Particle::new(Vec3::new(0.0, -1.0, 0.0)).with_mass(0.1))?;
//! // A stiff spring (k = 1e6 N per unit strain) at a large step: backward Euler stays stable.
//! scene.add_spring(Spring::new(anchor, bob, 1e6).with_damping(0.1))?;
//!
//! let mut sim = Simulation::new(scene, BackwardEuler::default());
//! let stats = sim.advance(1.0 / 60.0, 60)?;
//! assert!(stats.converged);
//! let stretch = -sim.state().positions()[bob].y - 1.0;
//! assert!((stretch - 0.1 * 9.8 / 1e6).abs() < 1e-7); // hangs at m g l / k
//! # Ok(()) }
//! ```
//!
//! Integrators: [`ForwardEuler`], [`SymplecticEuler`], [`VelocityVerlet`], [`Rk4`] (explicit:
//! no Jacobian, no linear solve) and [`BackwardEuler`], [`ImplicitMidpoint`] (Newton on the
//! incremental potential with faer's sparse Cholesky or conjugate gradients, see
//! [`NewtonOptions`]). Colliders ([`Collider`], [`Shape`], [`Material`]; see [`collision`])
//! answer particles that hit them at the time of impact, with restitution and friction.
//! [`stability::stable_dt`] (and [`Simulation::stable_dt`]) estimates the largest stable step of an explicit method, and
//! [`report`] holds the built-in accuracy problems. Errors are typed: [`SceneError`] and
//! [`ShapeError`] when a scene is built, [`StepError`] when a step fails (the state is then
//! left as it was).

pub use mote_core::*;

/// The README's Rust example, compiled and run as a doctest so it stays true.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

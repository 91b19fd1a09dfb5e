//! Time integrators: explicit methods (no Jacobian, no linear solve) and implicit methods
//! (Newton on the incremental potential, faer's sparse Cholesky).
//!
//! Every integrator is fixed-step and implements [`Integrator`]: it is prepared once for a
//! scene (buffers, and for implicit methods the sparsity pattern and symbolic factorisation)
//! and then maps a state to the next, returning the [`StepStats`] of the work done.

mod adaptive;
mod explicit;
pub(crate) mod forces;
#[cfg(feature = "implicit")]
mod implicit;
#[cfg(feature = "implicit")]
mod newton;
mod registry;
mod stencil;
mod sweep;
pub(crate) use sweep::{Planes, SWEEP_MIN, Written};

pub use adaptive::{AdaptiveOptions, ControllerState, Dop853, Tolerance, Tsit5};
#[cfg(feature = "implicit")]
pub use adaptive::{KenCarp4, TrBdf2};
pub use explicit::{ForwardEuler, Rk4, SymplecticEuler, VelocityVerlet};
#[cfg(feature = "implicit")]
pub use implicit::{BackwardEuler, ImplicitMidpoint};
#[cfg(feature = "implicit")]
pub use newton::{Hessian, LinearSolver, NewtonOptions};
pub use registry::{INTEGRATORS, IntegratorInfo, IntegratorSpec, by_name};

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};

#[cfg(feature = "collision")]
use crate::contact::{self, CollisionPass};
use crate::error::StepError;
use crate::math::Real;
use crate::scene::{Layout, Scene};
use crate::state::State;
use crate::stats::StepStats;

/// A fixed-step time integrator.
///
/// ```
/// use mote_core::{Integrator, Particle, Scene, SymplecticEuler, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
/// scene.add_particle(Particle::new(Vec3::zeros()))?;
/// let (mut state, mut next) = (scene.initial_state(), scene.initial_state());
/// let mut method = SymplecticEuler::new();
/// let stats = method.step(&scene, &state, &mut next, 0.01)?;
/// std::mem::swap(&mut state, &mut next);
/// assert_eq!(stats.force_evaluations, 1);
/// assert!(state.velocities()[0].y < 0.0);
/// # Ok(()) }
/// ```
pub trait Integrator: Send + Sync + fmt::Debug {
    /// The method's name, as in the physics literature (`"backward Euler"`).
    fn name(&self) -> &'static str;

    /// Whether the method solves a (non)linear system each step.
    fn is_implicit(&self) -> bool;

    /// The largest `w dt` at which the method is stable on an undamped oscillation of
    /// angular frequency `w` (its stability interval on the imaginary axis), or `None` if it
    /// is stable at every step (the implicit methods). See [`crate::stability::stable_dt`].
    fn stability_limit(&self) -> Option<Real>;

    /// Builds what the method derives from `scene`: buffers, the collision pass over its
    /// colliders (candidate index, static poses), and for implicit methods the sparsity
    /// pattern and symbolic factorisation. Calling it ahead keeps that cost out of the first
    /// step.
    fn prepare(&mut self, scene: &Scene);

    /// Advances `state` by `dt` \[s\] into `out` (whose previous contents are overwritten).
    /// On error `out` holds no meaningful state; `state` is untouched.
    ///
    /// `scene` must be the scene the integrator was last prepared for, or one grown from it
    /// (particles, springs, forces or colliders added, particles pinned): a step prepares
    /// again when the scene's part counts differ from the prepared ones. To step a different
    /// scene with the same counts, call [`Integrator::prepare`] first.
    fn step(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError>;

    /// The step-size controller's memory of an adaptive method (`None` for fixed-step
    /// methods): saved with a run, and given back by [`Integrator::set_controller`], it
    /// makes the resumed run continue bit for bit.
    fn controller(&self) -> Option<ControllerState> {
        None
    }

    /// Restores the controller's memory (ignored by fixed-step methods).
    fn set_controller(&mut self, state: ControllerState) {
        let _ = state;
    }

    /// Whether the method chooses its own steps by an error estimate: then `dt` of
    /// [`Integrator::step`] is an output interval, and [`Integrator::step_free`] with
    /// [`Integrator::interpolate`] sample a run by dense output.
    fn is_adaptive(&self) -> bool {
        false
    }

    /// One step from `state` toward the time `t_end` \[s\], not past it, into `out` (whose
    /// time says where it ended): an adaptive method takes the step its controller chooses
    /// (ending exactly at `t_end` if it gets there), making its dense output ready when
    /// `sample` \[s\] falls inside it; a fixed-step method takes one step of
    /// `t_end - t`.
    fn step_free(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        t_end: Real,
        sample: Option<Real>,
    ) -> Result<StepStats, StepError> {
        let _ = sample;
        self.step(scene, state, out, t_end - state.time())
    }

    /// The state at time `t` \[s\] inside the last [`Integrator::step_free`] (whose
    /// `sample` was at or before `t`), by the method's dense output, into `out`. Fails with
    /// [`StepError::InvalidRun`] for a time outside that step, and for fixed-step methods
    /// (which have no dense output).
    fn interpolate(&self, t: Real, out: &mut State) -> Result<(), StepError> {
        let _ = out;
        Err(StepError::InvalidRun {
            parameter: "interpolate: a fixed-step method has no dense output; time",
            value: t,
        })
    }
}

/// Checks the arguments of a step.
pub(crate) fn check_step(scene: &Scene, state: &State, dt: Real) -> Result<(), StepError> {
    // A subnormal step (below 2.2e-308 s) is refused too: a fraction of it (a stage of an
    // implicit method, gamma dt) would round to zero.
    if !(dt.is_normal() && dt > 0.0) {
        return Err(StepError::InvalidTimeStep { dt });
    }
    scene.check_state(state)
}

/// What every integrator derives from a scene when prepared for it: the collision pass.
#[derive(Debug, Clone, Default)]
pub(crate) struct Prepared {
    layout: Option<Layout>,
    #[cfg(feature = "collision")]
    collisions: CollisionPass,
}

impl Prepared {
    /// The static half-spaces a sweep's sink tests the particles it moves against, and the
    /// particles' radius \[m\]: where every collider is a static half-space and no particle
    /// has a radius of its own (otherwise none: the collision pass tests them).
    pub fn sweep_planes(&self, scene: &Scene) -> Planes<'_> {
        #[cfg(feature = "collision")]
        if let Some(planes) = self.collisions.static_planes() {
            if !scene.has_own_radii() {
                let radius = scene.particle_radius();
                return Planes { planes, radius };
            }
        }
        let _ = scene;
        Planes::default()
    }

    /// Builds for `scene` unless already built for its layout; true when it did.
    pub fn prepare(&mut self, scene: &Scene) -> bool {
        if self.layout == Some(scene.layout()) {
            return false;
        }
        self.layout = Some(scene.layout());
        #[cfg(feature = "collision")]
        {
            self.collisions = CollisionPass::new(scene.colliders());
        }
        true
    }
}

/// Ends a step: the check for non-finite values (which must not reach the collision queries),
/// then the collision pass (only when the scene has colliders), and the check again after it
/// where it changed `out`. Returns whether the collision pass changed `out`.
pub(crate) fn finish_step(
    prepared: &Prepared,
    scene: &Scene,
    state: &State,
    out: &mut State,
    dt: Real,
    stats: &mut StepStats,
) -> Result<bool, StepError> {
    let written = Written {
        finite: false,
        clear: false,
    };
    finish_swept(prepared, scene, state, out, dt, stats, written)
}

/// [`finish_step`] after a sweep whose sink checked, as it wrote `out`, whether every value
/// is finite (then `out` is not scanned again before the collision pass) and whether every
/// particle stayed clear of the static half-spaces (then there is no collision pass: it
/// would leave every particle as it is).
pub(crate) fn finish_swept(
    prepared: &Prepared,
    scene: &Scene,
    state: &State,
    out: &mut State,
    dt: Real,
    stats: &mut StepStats,
    written: Written,
) -> Result<bool, StepError> {
    if !written.finite {
        check_finite(out)?;
    }
    #[cfg(feature = "collision")]
    {
        let pass = &prepared.collisions;
        let touched = !pass.is_empty()
            && !written.clear
            && contact::resolve(pass, scene, state, out, dt, stats);
        if touched {
            // The response cannot make a finite state non-finite (an extreme collider could).
            check_finite(out)?;
        }
        Ok(touched)
    }
    #[cfg(not(feature = "collision"))]
    {
        let _ = (prepared, scene, state, dt, stats, written.clear);
        Ok(false)
    }
}

/// Fails with [`StepError::Diverged`] if `out` has a non-finite value.
pub(crate) fn check_finite(out: &State) -> Result<(), StepError> {
    match out.first_non_finite() {
        Some((particle, quantity)) => Err(StepError::Diverged {
            step: out.step(),
            particle,
            quantity,
        }),
        None => Ok(()),
    }
}

static NEXT_STAMP: AtomicU64 = AtomicU64::new(1);

/// A fresh non-zero stamp for a state an integrator wrote (see [`State`]).
pub(crate) fn next_stamp() -> u64 {
    NEXT_STAMP.fetch_add(1, Ordering::Relaxed)
}

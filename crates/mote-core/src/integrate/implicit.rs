//! Implicit methods: backward Euler and implicit midpoint, both solved by Newton's method on
//! the incremental potential (see [`NewtonOptions`]).

use crate::diagnostics::StepStats;
use crate::error::StepError;
use crate::math::Real;
use crate::scene::Scene;
use crate::state::State;

use super::newton::{NewtonOptions, NewtonSolver};
use super::{Integrator, check_step, finish_step};

/// The Newton workspace, built for one scene when first needed.
#[derive(Debug, Default)]
struct Workspace(Option<NewtonSolver>);

impl Workspace {
    fn prepare(&mut self, scene: &Scene, options: NewtonOptions) -> &mut NewtonSolver {
        match &mut self.0 {
            Some(s) if s.fits(scene) && s.options_match(&options) => s.set_options(options),
            slot => *slot = Some(NewtonSolver::new(scene, options)),
        }
        self.0.as_mut().expect("just built")
    }
}

/// Backward (implicit) Euler: `M (v' - v) = dt f(x + dt v', v')`, `x' = x + dt v'`.
///
/// First order and unconditionally stable: it dissipates energy (strictly, on an undamped
/// oscillator), more at larger steps, which is what makes it the workhorse for stiff cloth.
/// The nonlinear system is solved by Newton's method with faer's sparse Cholesky;
/// [`NewtonOptions::linearized`] gives the one-iteration scheme of Baraff and Witkin (1998).
///
/// ```
/// use mote_core::{BackwardEuler, Integrator, Particle, Scene, Spring, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
/// let bob = scene.add_particle(Particle::new(Vec3::new(1.5, 0.0, 0.0)))?;
/// scene.add_spring(Spring::new(anchor, bob, 1e8).with_rest_length(1.0))?;
/// let (state, mut next) = (scene.initial_state(), scene.initial_state());
/// // A very stiff spring at a large step: backward Euler stays bounded.
/// let stats = BackwardEuler::default().step(&scene, &state, &mut next, 0.1)?;
/// assert!(stats.converged && next.positions()[1].x.abs() < 1.5);
/// # Ok(()) }
/// ```
#[derive(Debug, Default)]
pub struct BackwardEuler {
    /// Newton options.
    pub options: NewtonOptions,
    workspace: Workspace,
}

impl BackwardEuler {
    /// Backward Euler with the given Newton options.
    pub fn new(options: NewtonOptions) -> Self {
        BackwardEuler {
            options,
            workspace: Workspace::default(),
        }
    }
}

impl Integrator for BackwardEuler {
    fn name(&self) -> &'static str {
        "backward Euler"
    }
    fn is_implicit(&self) -> bool {
        true
    }

    fn stability_limit(&self) -> Option<Real> {
        None
    }
    fn prepare(&mut self, scene: &Scene) {
        self.workspace.prepare(scene, self.options);
    }
    fn step(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        check_step(scene, state, dt)?;
        let newton = self.workspace.prepare(scene, self.options);
        let (x, v) = (state.positions(), state.velocities());
        let step = state.step() + 1;
        let stats = newton.solve(scene, x, v, dt, state.time() + dt, step)?;
        out.advance_from(state, dt);
        let w = newton.velocity();
        let (xo, vo) = out.parts_mut();
        for i in 0..x.len() {
            vo[i] = w[i];
            xo[i] = x[i] + w[i] * dt;
        }
        let mut stats = stats;
        finish_step(scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

/// Implicit midpoint: `x' = x + dt (v + v')/2`, `v' = v + dt f((x + x')/2, (v + v')/2)/m`.
///
/// Second order and symplectic: it conserves the energy of a linear oscillator exactly (to
/// the Newton tolerance) at any step. It is solved as a backward Euler half step for the
/// midpoint velocity `w = (v + v')/2` (`M (w - v) = dt/2 f(x + dt/2 w, w)`), so it shares
/// Newton, the line search on the incremental potential, and the symbolic factorisation with
/// [`BackwardEuler`]; then `v' = 2w - v` and `x' = x + dt w`.
#[derive(Debug, Default)]
pub struct ImplicitMidpoint {
    /// Newton options.
    pub options: NewtonOptions,
    workspace: Workspace,
}

impl ImplicitMidpoint {
    /// Implicit midpoint with the given Newton options.
    pub fn new(options: NewtonOptions) -> Self {
        ImplicitMidpoint {
            options,
            workspace: Workspace::default(),
        }
    }
}

impl Integrator for ImplicitMidpoint {
    fn name(&self) -> &'static str {
        "implicit midpoint"
    }
    fn is_implicit(&self) -> bool {
        true
    }

    fn stability_limit(&self) -> Option<Real> {
        None
    }
    fn prepare(&mut self, scene: &Scene) {
        self.workspace.prepare(scene, self.options);
    }
    fn step(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        check_step(scene, state, dt)?;
        let newton = self.workspace.prepare(scene, self.options);
        let (x, v) = (state.positions(), state.velocities());
        let step = state.step() + 1;
        let stats = newton.solve(scene, x, v, 0.5 * dt, state.time() + 0.5 * dt, step)?;
        out.advance_from(state, dt);
        let w = newton.velocity();
        let (xo, vo) = out.parts_mut();
        for i in 0..x.len() {
            vo[i] = w[i] * 2.0 - v[i];
            xo[i] = x[i] + w[i] * dt;
        }
        let mut stats = stats;
        finish_step(scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

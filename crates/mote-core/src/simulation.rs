//! A scene, its current state and an integrator, stepped together.

use crate::diagnostics::{Energy, StepStats};
use crate::error::StepError;
use crate::integrate::Integrator;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;

/// A scene being simulated: owns the scene, the current state and the integrator.
///
/// A failed step leaves the state as it was before the step.
///
/// ```
/// use mote_core::{BackwardEuler, Particle, Scene, Simulation, Spring, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
/// let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
/// let bob = scene.add_particle(Particle::new(Vec3::new(0.0, -1.0, 0.0)).with_mass(0.1))?;
/// scene.add_spring(Spring::new(anchor, bob, 1e6).with_damping(0.1))?;
/// let mut sim = Simulation::new(scene, BackwardEuler::default());
/// let stats = sim.run(1.0 / 60.0, 60)?;
/// assert!(stats.converged);
/// assert!((sim.state().time() - 1.0).abs() < 1e-12);
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct Simulation {
    scene: Scene,
    state: State,
    next: State,
    integrator: Box<dyn Integrator>,
}

impl Simulation {
    /// A simulation of `scene` from its initial state; the integrator is prepared for the
    /// scene here (for implicit methods: sparsity pattern and symbolic factorisation).
    pub fn new(scene: Scene, integrator: impl Integrator + 'static) -> Self {
        Self::with_boxed(scene, Box::new(integrator))
    }

    /// As [`Simulation::new`], with an integrator chosen at run time.
    pub fn with_boxed(scene: Scene, mut integrator: Box<dyn Integrator>) -> Self {
        integrator.prepare(&scene);
        let state = scene.initial_state();
        Simulation {
            next: state.clone(),
            state,
            scene,
            integrator,
        }
    }

    /// Takes one step of `dt` \[s\].
    pub fn step(&mut self, dt: Real) -> Result<StepStats, StepError> {
        let stats = self
            .integrator
            .step(&self.scene, &self.state, &mut self.next, dt)?;
        std::mem::swap(&mut self.state, &mut self.next);
        Ok(stats)
    }

    /// Takes `steps` steps of `dt` \[s\] and returns their statistics added up. On error the
    /// state is the one before the failing step.
    pub fn run(&mut self, dt: Real, steps: u64) -> Result<StepStats, StepError> {
        let mut total = StepStats::default();
        for _ in 0..steps {
            total += self.step(dt)?;
        }
        Ok(total)
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the current state (e.g. to resume from a checkpoint).
    pub fn set_state(&mut self, state: State) -> Result<(), StepError> {
        self.scene.check_state(&state)?;
        if let Some((particle, quantity)) = state.first_non_finite() {
            return Err(StepError::Diverged {
                step: state.step(),
                particle,
                quantity,
            });
        }
        self.state = state;
        Ok(())
    }

    /// The integrator.
    pub fn integrator(&self) -> &dyn Integrator {
        self.integrator.as_ref()
    }

    /// Energy of the current state.
    pub fn energy(&self) -> Energy {
        self.scene.energy(&self.state)
    }

    /// Linear momentum of the current state [kg m/s].
    pub fn momentum(&self) -> Vec3 {
        self.scene.momentum(&self.state)
    }
}

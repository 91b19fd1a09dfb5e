//! Implicit methods: backward Euler and implicit midpoint, one driver for both. Each step
//! solves `M (w - v) = h f(x + h w, w)` for a velocity `w` by Newton's method on the
//! incremental potential (see [`NewtonOptions`]), with `h = theta dt`, then moves
//! `x' = x + dt w` and sets `v'` from `w` by the method's update.

use crate::error::StepError;
use crate::math::Real;
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::newton::{CorrectionNorm, NewtonOptions, NewtonSolver, StartFactor, StepProblem};
use super::{Integrator, Prepared, check_step, finish_step};

/// The two one-stage implicit methods, by their weight and velocity update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Method {
    /// `theta = 1`, `v' = w`.
    BackwardEuler,
    /// `theta = 1/2`, `v' = 2w - v`.
    ImplicitMidpoint,
}

/// The Newton workspace and collision pass, built for one scene when first needed.
#[derive(Debug, Default)]
struct Driver {
    prepared: Prepared,
    newton: Option<NewtonSolver>,
}

impl Driver {
    fn prepare(&mut self, scene: &Scene, options: NewtonOptions) -> &mut NewtonSolver {
        self.prepared.prepare(scene);
        match &mut self.newton {
            Some(s) if s.fits(scene) && s.options_match(&options) => s.set_options(options),
            slot => *slot = Some(NewtonSolver::new(scene, options)),
        }
        self.newton.as_mut().expect("just built")
    }

    fn step(
        &mut self,
        method: Method,
        options: NewtonOptions,
        (scene, state, out, dt): (&Scene, &State, &mut State, Real),
    ) -> Result<StepStats, StepError> {
        check_step(scene, state, dt)?;
        let newton = self.prepare(scene, options);
        let (x, v) = (state.positions(), state.velocities());
        let h = match method {
            Method::BackwardEuler => dt,
            Method::ImplicitMidpoint => 0.5 * dt,
        };
        let problem = StepProblem {
            scene,
            x,
            v,
            h,
            t: state.time() + h,
            dt,
            step: state.step() + 1,
        };
        // Backward Euler first tries simplified Newton on the matrix at the step's start,
        // which the last step's error measurement left factorised.
        let simplified = if method == Method::BackwardEuler
            && options.position_tolerance > 0.0
            && options.max_iterations > 1
        {
            let start = StartFactor::AtPositions;
            newton.solve_simplified(&problem, v, start, &CorrectionNorm::Position)?
        } else {
            None
        };
        let mut stats = match simplified {
            Some(simplified) => simplified.or_else(|| newton.solve(&problem))?,
            None => newton.solve(&problem)?,
        };
        out.advance_from(state, dt);
        let w = newton.velocity();
        let (xo, vo) = out.parts_mut();
        for i in 0..x.len() {
            vo[i] = match method {
                Method::BackwardEuler => w[i],
                Method::ImplicitMidpoint => w[i] * 2.0 - v[i],
            };
            xo[i] = x[i] + w[i] * dt;
        }
        finish_step(&self.prepared, scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

macro_rules! implicit_integrator {
    ($ty:ident, $method:expr, $name:literal) => {
        impl $ty {
            #[doc = concat!("The ", $name, " method with the given Newton options.")]
            pub fn new(options: NewtonOptions) -> Self {
                $ty {
                    options,
                    driver: Driver::default(),
                }
            }
        }

        impl Integrator for $ty {
            fn name(&self) -> &'static str {
                $name
            }
            fn is_implicit(&self) -> bool {
                true
            }
            fn stability_limit(&self) -> Option<Real> {
                None
            }
            fn prepare(&mut self, scene: &Scene) {
                self.driver.prepare(scene, self.options);
            }
            fn step(
                &mut self,
                scene: &Scene,
                state: &State,
                out: &mut State,
                dt: Real,
            ) -> Result<StepStats, StepError> {
                let options = self.options;
                self.driver.step($method, options, (scene, state, out, dt))
            }
        }
    };
}

/// Backward (implicit) Euler: `M (v' - v) = dt f(x + dt v', v')`, `x' = x + dt v'`.
///
/// First order and unconditionally stable: it dissipates energy (strictly, on an undamped
/// oscillator), more at larger steps, which is what makes it the workhorse for stiff cloth.
/// The nonlinear system is solved by Newton's method with faer's sparse Cholesky (each step
/// first by simplified Newton on the matrix the last step's error measurement factorised,
/// which at small steps is all it takes); [`NewtonOptions::linearized`] gives the
/// one-iteration scheme of Baraff and Witkin (1998).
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
    driver: Driver,
}

implicit_integrator!(BackwardEuler, Method::BackwardEuler, "backward Euler");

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
    driver: Driver,
}

implicit_integrator!(
    ImplicitMidpoint,
    Method::ImplicitMidpoint,
    "implicit midpoint"
);

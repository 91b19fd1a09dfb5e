//! TR-BDF2 (Bank et al. 1985; Hosea and Shampine, "Analysis and implementation of TR-BDF2",
//! Appl. Numer. Math. 20 (1996) 21–37): a trapezoidal stage to `t + gamma h`, then a BDF2
//! stage to `t + h`, written as an L-stable, stiffly accurate ESDIRK with `gamma = 2 - sqrt 2`
//! and an embedded third-order estimate.
//!
//! Each implicit stage `Y = Y~ + d h F(Y)` (with `d = gamma/2`) of `y = (x, v)` is
//! `V = V~ + d h f(X~ + d h V, V)/m`, `X = X~ + d h V`: the velocity problem of backward
//! Euler from `(X~, V~)` with step `d h`, solved by the same Newton iteration, sparse
//! Cholesky and symbolic factorisation.

use crate::error::StepError;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::super::explicit::accel;
use super::super::forces::{self, force_failure};
use super::super::newton::{NewtonOptions, NewtonSolver, StepProblem};
use super::explicit::adaptive_integrator;
use super::{AdaptiveOptions, ControllerState, Driver, Pi, Scheme, Tolerance, error_squares};
use crate::integrate::Integrator;

/// `d = gamma / 2 = 1 - sqrt(2)/2`: the diagonal.
const D: Real = 1.0 - std::f64::consts::FRAC_1_SQRT_2;
/// `gamma = 2 - sqrt 2`: the node of the trapezoidal stage.
const GAMMA: Real = 2.0 * D;
/// `w = sqrt(2)/4`: the BDF2 stage's weights on the first two stages.
const W: Real = std::f64::consts::SQRT_2 / 4.0;
/// The error weights `b - b^` with `b^ = ((1 - w)/3, (3w + 1)/3, d/3)`.
const E: [Real; 3] = [
    (std::f64::consts::SQRT_2 - 1.0) / 3.0,
    -1.0 / 3.0,
    (2.0 - std::f64::consts::SQRT_2) / 3.0,
];

/// The Newton solves are kept this far below the step's position tolerance, so that the
/// error estimate measures the method and not the solver.
const NEWTON_FRACTION: Real = 1e-2;

/// The stages and the Newton workspace of TR-BDF2.
#[derive(Debug)]
pub(crate) struct Trbdf2Scheme {
    newton_options: NewtonOptions,
    newton: Option<NewtonSolver>,
    /// The scene's smallest rest length \[m\] (the Newton stopping rule's scale).
    length_scale: Real,
    /// Accelerations at the start, the two implicit stages (the second is the solution's).
    a0: Vec<Vec3>,
    v2: Vec<Vec3>,
    a2: Vec<Vec3>,
    a3: Vec<Vec3>,
    /// The base `(X~, V~)` of a stage, and force scratch.
    xt: Vec<Vec3>,
    vt: Vec<Vec3>,
    f: Vec<Vec3>,
    start: bool,
    h: Real,
    /// The last attempt's end, for the dense output: positions, velocities.
    x1: Vec<Vec3>,
    v1: Vec<Vec3>,
}

impl Trbdf2Scheme {
    fn new(newton_options: NewtonOptions) -> Self {
        Trbdf2Scheme {
            newton_options,
            newton: None,
            length_scale: 1.0,
            a0: Vec::new(),
            v2: Vec::new(),
            a2: Vec::new(),
            a3: Vec::new(),
            xt: Vec::new(),
            vt: Vec::new(),
            f: Vec::new(),
            start: false,
            h: 0.0,
            x1: Vec::new(),
            v1: Vec::new(),
        }
    }

    /// Solves the stage `V = V~ + dh f(X~ + dh V, V)/m` from `(xt, vt)`, leaving `X` in `xt`,
    /// `V` in `v` and `f/m` in `a`; `Ok(false)` when Newton did not converge.
    #[allow(clippy::too_many_arguments)]
    fn stage(
        newton: &mut NewtonSolver,
        scene: &Scene,
        (xt, vt): (&mut [Vec3], &[Vec3]),
        (v, a): (&mut [Vec3], &mut [Vec3]),
        dh: Real,
        t: Real,
        step: u64,
        stats: &mut StepStats,
    ) -> Result<bool, StepError> {
        let problem = StepProblem {
            scene,
            x: xt,
            v: vt,
            h: dh,
            t,
            dt: dh,
            step,
        };
        match newton.solve(&problem) {
            Ok(mut s) => {
                s.steps = 0;
                *stats += s;
            }
            Err(StepError::NewtonDidNotConverge { .. }) => return Ok(false),
            Err(e) => return Err(e),
        }
        let w = newton.velocity();
        let inv = scene.inverse_masses();
        for i in 0..w.len() {
            v[i] = w[i];
            a[i] = if inv[i] > 0.0 {
                (w[i] - vt[i]) / dh
            } else {
                Vec3::zeros()
            };
            xt[i] += w[i] * dh;
        }
        Ok(true)
    }
}

impl Scheme for Trbdf2Scheme {
    fn name(&self) -> &'static str {
        "TR-BDF2"
    }
    fn order(&self) -> u32 {
        2
    }
    fn estimate_order(&self) -> u32 {
        2
    }
    fn pi(&self) -> Pi {
        // No Lund stabilisation for a stiff method; the ratios of Hairer's RADAU5.
        Pi {
            beta: 0.0,
            shrink: 0.2,
            grow: 5.0,
        }
    }

    fn prepare(&mut self, scene: &Scene) {
        let n = scene.particle_count();
        for buffer in [
            &mut self.a0,
            &mut self.v2,
            &mut self.a2,
            &mut self.a3,
            &mut self.xt,
            &mut self.vt,
            &mut self.f,
            &mut self.x1,
            &mut self.v1,
        ] {
            *buffer = vec![Vec3::zeros(); n];
        }
        self.newton = Some(NewtonSolver::new(scene, self.newton_options));
        self.length_scale = scene
            .links()
            .iter()
            .map(|l| l.l)
            .reduce(Real::min)
            .unwrap_or(1.0);
    }

    fn forget(&mut self) {
        self.start = false;
    }

    fn start(
        &mut self,
        scene: &Scene,
        cur: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        if !self.start {
            let (x, v) = (cur.positions(), cur.velocities());
            forces::total(scene, cur.time(), x, v, &mut self.f)
                .map_err(|e| force_failure(cur.step() + 1, e))?;
            stats.force_evaluations += 1;
            let inv = scene.inverse_masses();
            for ((a, f), &w) in self.a0.iter_mut().zip(&self.f).zip(inv) {
                *a = accel(f, w);
            }
            self.start = true;
        }
        Ok(())
    }

    fn attempt(
        &mut self,
        scene: &Scene,
        cur: &State,
        next: &mut State,
        h: Real,
        tolerance: &Tolerance,
        stats: &mut StepStats,
    ) -> Result<Real, StepError> {
        self.h = h;
        let (x0, v0, t0) = (cur.positions(), cur.velocities(), cur.time());
        let step = cur.step() + 1;
        let dh = D * h;
        // Newton solves well below the position tolerance of this step.
        let size = x0.iter().fold(0.0, |m: Real, x| m.max(x.amax()));
        let floor = NEWTON_FRACTION * (tolerance.atol_position + tolerance.rtol * size);
        let mut options = self.newton_options;
        options.position_tolerance = options.position_tolerance.min(floor / self.length_scale);
        let newton = self.newton.as_mut().expect("prepared");
        newton.set_options(options);
        // The trapezoidal stage to t + gamma h.
        for i in 0..x0.len() {
            self.xt[i] = x0[i] + v0[i] * dh;
            self.vt[i] = v0[i] + self.a0[i] * dh;
        }
        let vt = std::mem::take(&mut self.vt);
        let ok = Self::stage(
            newton,
            scene,
            (&mut self.xt, &vt),
            (&mut self.v2, &mut self.a2),
            dh,
            t0 + GAMMA * h,
            step,
            stats,
        );
        self.vt = vt;
        if !ok? {
            return Ok(Real::INFINITY);
        }
        // The BDF2 stage to t + h.
        let (xo, vo) = next.parts_mut();
        for i in 0..x0.len() {
            self.xt[i] = x0[i] + (v0[i] + self.v2[i]) * (W * h);
            self.vt[i] = v0[i] + (self.a0[i] + self.a2[i]) * (W * h);
        }
        let vt = std::mem::take(&mut self.vt);
        let ok = Self::stage(
            newton,
            scene,
            (&mut self.xt, &vt),
            (vo, &mut self.a3),
            dh,
            t0 + h,
            step,
            stats,
        );
        self.vt = vt;
        if !ok? {
            return Ok(Real::INFINITY);
        }
        xo.copy_from_slice(&self.xt);
        self.x1.copy_from_slice(xo);
        self.v1.copy_from_slice(vo);
        next.set_time(t0 + h);
        let (x1, v1) = (next.positions(), next.velocities());
        let inv = scene.inverse_masses();
        let (mut sum, mut n) = (0.0, 0usize);
        for i in (0..x0.len()).filter(|&i| inv[i] > 0.0) {
            let ex = (v0[i] * E[0] + self.v2[i] * E[1] + v1[i] * E[2]) * h;
            let ev = (self.a0[i] * E[0] + self.a2[i] * E[1] + self.a3[i] * E[2]) * h;
            sum += error_squares(tolerance, (&x0[i], &v0[i]), (&x1[i], &v1[i]), (&ex, &ev));
            n += 6;
        }
        let err = if n == 0 {
            0.0
        } else {
            (sum / n as Real).sqrt()
        };
        Ok(if err.is_nan() { Real::INFINITY } else { err })
    }

    fn accepted(
        &mut self,
        _scene: &Scene,
        _next: &State,
        _stats: &mut StepStats,
    ) -> Result<(), StepError> {
        // The last stage's `f/m` holds only to the Newton tolerance: the next step starts from
        // the force evaluated at the solution instead, the same bits a restart from it gets.
        self.start = false;
        Ok(())
    }

    fn dense(
        &mut self,
        _scene: &Scene,
        _cur: &State,
        _next: &State,
        _stats: &mut StepStats,
    ) -> Result<(), StepError> {
        Ok(())
    }

    fn last_step(&self) -> Real {
        self.h
    }

    /// Cubic Hermite interpolation of positions (from `x`, `v` at both ends) and velocities
    /// (from `v`, `f/m`): third order, above the method's second.
    fn at(&self, cur: &State, i: usize, s: Real) -> (Vec3, Vec3) {
        let h = self.h;
        let (x0, v0) = (cur.positions()[i], cur.velocities()[i]);
        let (x1, v1) = (self.x1[i], self.v1[i]);
        let (a0, a1) = (self.a0[i], self.a3[i]);
        let s2 = s * s;
        let s3 = s2 * s;
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        (
            x0 * h00 + v0 * (h10 * h) + x1 * h01 + v1 * (h11 * h),
            v0 * h00 + a0 * (h10 * h) + v1 * h01 + a1 * (h11 * h),
        )
    }
}

/// TR-BDF2: an adaptive, L-stable, second-order implicit method for stiff scenes, its error
/// estimated by an embedded third-order solution (Hosea and Shampine 1996) and its dense
/// output a cubic Hermite interpolant. Each step solves two backward-Euler-like velocity
/// problems of step `(1 - sqrt(2)/2) h` by [`NewtonOptions`]' Newton iteration (kept 100
/// times below the step's position tolerance); a Newton solve that fails rejects the step
/// and retries it at a fifth.
///
/// ```
/// use mote_core::{AdaptiveOptions, Particle, Scene, Simulation, Spring, TrBdf2, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
/// let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
/// let bob = scene.add_particle(Particle::new(Vec3::new(0.0, -1.0, 0.0)).with_mass(0.1))?;
/// // Stiff and strongly damped: the fast mode dies out, and the steps grow past it.
/// scene.add_spring(Spring::new(anchor, bob, 1e6).with_damping(1e3))?;
/// let mut sim = Simulation::new(scene, TrBdf2::new(AdaptiveOptions::new(1e-6, 1e-9)));
/// let stats = sim.step(1.0)?;
/// assert!(stats.accepted_steps < 200);
/// let sag = 0.1 * 9.8 / 1e6; // the static stretch, m g l / k
/// assert!((sim.state().positions()[1].y + 1.0 + sag).abs() < 1e-8);
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct TrBdf2 {
    /// Tolerance and step limits.
    pub options: AdaptiveOptions,
    driver: Driver<Trbdf2Scheme>,
}

impl TrBdf2 {
    /// TR-BDF2 with the given options and the default Newton options.
    pub fn new(options: AdaptiveOptions) -> Self {
        Self::with_newton(options, NewtonOptions::default())
    }

    /// TR-BDF2 with the given options and Newton options (their `position_tolerance` is an
    /// upper bound; each solve is kept below the step's own).
    pub fn with_newton(options: AdaptiveOptions, newton: NewtonOptions) -> Self {
        let newton = NewtonOptions {
            accept_unconverged: false,
            ..newton
        };
        TrBdf2 {
            options,
            driver: Driver::new(options, Trbdf2Scheme::new(newton)),
        }
    }

    /// The Newton options.
    pub fn newton_options(&self) -> NewtonOptions {
        self.driver.scheme().newton_options
    }
}

impl Default for TrBdf2 {
    fn default() -> Self {
        TrBdf2::new(AdaptiveOptions::default())
    }
}

adaptive_integrator!(TrBdf2, true);

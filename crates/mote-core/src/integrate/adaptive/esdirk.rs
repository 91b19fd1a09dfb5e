//! The adaptive ESDIRK methods: L-stable, stiffly accurate, singly diagonally implicit
//! Runge–Kutta methods with an explicit first stage and an embedded estimate.
//!
//! - TR-BDF2 (Bank et al. 1985; Hosea and Shampine, "Analysis and implementation of
//!   TR-BDF2", Appl. Numer. Math. 20 (1996) 21–37): a trapezoidal stage to `t + gamma h`,
//!   then a BDF2 stage to `t + h`, with `gamma = 2 - sqrt 2`; second order, third-order
//!   companion.
//! - KenCarp4, ESDIRK4(3)6L\[2\]SA (Kennedy and Carpenter, "Additive Runge–Kutta schemes for
//!   convection–diffusion–reaction equations", Appl. Numer. Math. 44 (2003) 139–181, the
//!   implicit part of ARK4(3)6L\[2\]SA, as tabulated by SUNDIALS' ARKODE): six stages, fourth
//!   order, third-order companion, `gamma = 1/4`.
//!
//! Each implicit stage `Y = Y~ + gamma h F(Y)` of `y = (x, v)` is
//! `V = V~ + gamma h f(X~ + gamma h V, V)/m`, `X = X~ + gamma h V`: the velocity problem of
//! backward Euler from `(X~, V~)` with step `gamma h`, with the same sparse Cholesky and
//! symbolic factorisation: first by simplified Newton on one factorisation per attempt
//! (`newton/simplified.rs`), and where that does not converge by backward Euler's Newton
//! iteration. Each solve is kept [`NEWTON_FRACTION`] below the step's tolerances, of
//! positions and of velocities.

use crate::error::StepError;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::super::newton::{
    CorrectionNorm, NewtonOptions, NewtonSolver, Simplified, StartFactor, StepProblem,
};
use super::explicit::adaptive_integrator;
use super::{
    AdaptiveOptions, ControllerState, Driver, Pi, Scheme, Tolerance, accelerations, error_squares,
};
use crate::integrate::Integrator;

/// The most stages of an ESDIRK here.
const MAX_STAGES: usize = 6;

/// An ESDIRK tableau: stage 0 explicit, the diagonal `gamma`, the last row the solution.
#[derive(Debug)]
pub(crate) struct EsdirkTableau {
    name: &'static str,
    stages: usize,
    order: u32,
    estimate_order: u32,
    gamma: Real,
    c: [Real; MAX_STAGES],
    /// Row `i` below the diagonal (`a_ij`, `j < i`).
    a: [[Real; MAX_STAGES]; MAX_STAGES],
    /// `b - b^`: the error estimate `h sum e_i F_i`.
    e: [Real; MAX_STAGES],
}

const SQRT_2: Real = std::f64::consts::SQRT_2;
/// TR-BDF2's diagonal `d = gamma/2 = 1 - sqrt(2)/2` and BDF2 weight `w = sqrt(2)/4`.
const TR_D: Real = 1.0 - std::f64::consts::FRAC_1_SQRT_2;
const TR_W: Real = SQRT_2 / 4.0;

/// TR-BDF2 as an ESDIRK: `b = (w, w, d)`, `b^ = ((1 - w)/3, (3w + 1)/3, d/3)`.
static TR_BDF2: EsdirkTableau = EsdirkTableau {
    name: "TR-BDF2",
    stages: 3,
    order: 2,
    estimate_order: 2,
    gamma: TR_D,
    c: [0.0, 2.0 * TR_D, 1.0, 0.0, 0.0, 0.0],
    a: [
        [0.0; MAX_STAGES],
        [TR_D, 0.0, 0.0, 0.0, 0.0, 0.0],
        [TR_W, TR_W, 0.0, 0.0, 0.0, 0.0],
        [0.0; MAX_STAGES],
        [0.0; MAX_STAGES],
        [0.0; MAX_STAGES],
    ],
    e: [
        (SQRT_2 - 1.0) / 3.0,
        -1.0 / 3.0,
        (2.0 - SQRT_2) / 3.0,
        0.0,
        0.0,
        0.0,
    ],
};

/// ESDIRK4(3)6L\[2\]SA's rows, weights and embedded weights.
const KC_B: [Real; MAX_STAGES] = [
    82889.0 / 524892.0,
    0.0,
    15625.0 / 83664.0,
    69875.0 / 102672.0,
    -2260.0 / 8211.0,
    0.25,
];
const KC_BHAT: [Real; MAX_STAGES] = [
    4586570599.0 / 29645900160.0,
    0.0,
    178811875.0 / 945068544.0,
    814220225.0 / 1159782912.0,
    -3700637.0 / 11593932.0,
    61727.0 / 225920.0,
];

/// KenCarp4 (ESDIRK4(3)6L\[2\]SA).
static KEN_CARP4: EsdirkTableau = EsdirkTableau {
    name: "KenCarp4",
    stages: 6,
    order: 4,
    estimate_order: 3,
    gamma: 0.25,
    c: [0.0, 0.5, 83.0 / 250.0, 31.0 / 50.0, 17.0 / 20.0, 1.0],
    a: [
        [0.0; MAX_STAGES],
        [0.25, 0.0, 0.0, 0.0, 0.0, 0.0],
        [8611.0 / 62500.0, -1743.0 / 31250.0, 0.0, 0.0, 0.0, 0.0],
        [
            5012029.0 / 34652500.0,
            -654441.0 / 2922500.0,
            174375.0 / 388108.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            15267082809.0 / 155376265600.0,
            -71443401.0 / 120774400.0,
            730878875.0 / 902184768.0,
            2285395.0 / 8070912.0,
            0.0,
            0.0,
        ],
        [KC_B[0], KC_B[1], KC_B[2], KC_B[3], KC_B[4], 0.0],
    ],
    e: [
        KC_B[0] - KC_BHAT[0],
        KC_B[1] - KC_BHAT[1],
        KC_B[2] - KC_BHAT[2],
        KC_B[3] - KC_BHAT[3],
        KC_B[4] - KC_BHAT[4],
        KC_B[5] - KC_BHAT[5],
    ],
};

/// The Newton solves are kept this far below the step's position tolerance, so that the
/// error estimate measures the method and not the solver.
const NEWTON_FRACTION: Real = 1e-2;

/// The stages and the Newton workspace of an ESDIRK.
#[derive(Debug)]
pub(crate) struct Esdirk {
    tableau: &'static EsdirkTableau,
    newton_options: NewtonOptions,
    newton: Option<NewtonSolver>,
    /// The scene's smallest rest length \[m\] (the Newton stopping rule's scale).
    length_scale: Real,
    /// The stopping norm of the simplified stage solves: the step's tolerances.
    norm: CorrectionNorm,
    /// The last stage's simplified solve converged.
    simplified_converges: bool,
    /// Stage velocities and accelerations (stage 0: the start's).
    v: Vec<Vec<Vec3>>,
    a: Vec<Vec<Vec3>>,
    /// The base `(X~, V~)` of a stage.
    xt: Vec<Vec3>,
    vt: Vec<Vec3>,
    start: bool,
    h: Real,
    /// The last attempt's end, for the dense output: positions, velocities.
    x1: Vec<Vec3>,
    v1: Vec<Vec3>,
}

impl Esdirk {
    fn new(tableau: &'static EsdirkTableau, newton_options: NewtonOptions) -> Self {
        Esdirk {
            tableau,
            newton_options,
            newton: None,
            length_scale: 1.0,
            norm: CorrectionNorm::Weighted {
                rtol: 0.0,
                atol_position: 0.0,
                atol_velocity: 0.0,
                bound: NEWTON_FRACTION,
            },
            simplified_converges: true,
            v: Vec::new(),
            a: Vec::new(),
            xt: Vec::new(),
            vt: Vec::new(),
            start: false,
            h: 0.0,
            x1: Vec::new(),
            v1: Vec::new(),
        }
    }

    /// Solves stage `k`, `V = V~ + dh f(X~ + dh V, V)/m` from `(xt, vt)`, leaving `X` in
    /// `xt` and `V`, `f/m` in the stage; `Ok(false)` when Newton did not converge.
    fn solve_stage(
        &mut self,
        scene: &Scene,
        k: usize,
        dh: Real,
        t: Real,
        step: u64,
        stats: &mut StepStats,
    ) -> Result<bool, StepError> {
        let newton = self.newton.as_mut().expect("prepared");
        let problem = StepProblem {
            scene,
            x: &self.xt,
            v: &self.vt,
            h: dh,
            t,
            dt: dh,
            step,
        };
        // Simplified Newton on the attempt's one factorisation first (made at its first
        // stage), the full iteration where it does not converge; once it has failed in an
        // attempt, its factor is too far from this step's matrices for the stages left.
        let simplified = if k == 1 || self.simplified_converges {
            let factor = if k == 1 {
                StartFactor::AtGuess
            } else {
                StartFactor::Held
            };
            newton.solve_simplified(&problem, &self.vt, factor, &self.norm)?
        } else {
            None
        };
        self.simplified_converges = matches!(simplified, Some(Simplified::Solved(_)));
        let solved = match simplified {
            Some(simplified) => simplified.or_else(|| newton.solve(&problem)),
            None => newton.solve(&problem),
        };
        match solved {
            Ok(mut s) => {
                s.steps = 0;
                *stats += s;
            }
            // A smaller step makes both solvable: its Newton matrix is nearer the masses.
            Err(
                StepError::NewtonDidNotConverge { .. } | StepError::SingularNewtonMatrix { .. },
            ) => {
                return Ok(false);
            }
            Err(e) => return Err(e),
        }
        let w = newton.velocity();
        let inv = scene.inverse_masses();
        for i in 0..w.len() {
            self.v[k][i] = w[i];
            self.a[k][i] = if inv[i] > 0.0 {
                (w[i] - self.vt[i]) / dh
            } else {
                Vec3::zeros()
            };
            self.xt[i] += w[i] * dh;
        }
        Ok(true)
    }
}

impl Scheme for Esdirk {
    fn name(&self) -> &'static str {
        self.tableau.name
    }
    fn order(&self) -> u32 {
        self.tableau.order
    }
    fn estimate_order(&self) -> u32 {
        self.tableau.estimate_order
    }
    fn pi(&self) -> Pi {
        // No Lund stabilisation for a stiff method; the ratios of Hairer's RADAU5.
        Pi {
            beta: 0.0,
            shift: 0.0,
            shrink: 0.2,
            grow: 5.0,
        }
    }

    fn prepare(&mut self, scene: &Scene) {
        let n = scene.particle_count();
        let stages = self.tableau.stages;
        self.v = vec![vec![Vec3::zeros(); n]; stages];
        self.a = vec![vec![Vec3::zeros(); n]; stages];
        for buffer in [&mut self.xt, &mut self.vt, &mut self.x1, &mut self.v1] {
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
            let (x, v, t) = (cur.positions(), cur.velocities(), cur.time());
            let a = &mut self.a[0];
            accelerations(scene, (t, x, v), a, cur.step() + 1, stats)?;
            self.v[0].copy_from_slice(v);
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
        let t = self.tableau;
        self.h = h;
        let (x0, v0, t0) = (cur.positions(), cur.velocities(), cur.time());
        let step = cur.step() + 1;
        let dh = t.gamma * h;
        // Newton solves well below the tolerances of this step, of positions and of
        // velocities: a stage's velocity error `dw` moves its positions by `dh dw`.
        let size = x0.iter().fold(0.0, |m: Real, x| m.max(x.amax()));
        let speed = v0.iter().fold(0.0, |m: Real, v| m.max(v.amax()));
        let floor = NEWTON_FRACTION
            * (tolerance.atol_position + tolerance.rtol * size)
                .min(dh * (tolerance.atol_velocity + tolerance.rtol * speed));
        let mut options = self.newton_options;
        options.position_tolerance = options.position_tolerance.min(floor / self.length_scale);
        self.newton.as_mut().expect("prepared").set_options(options);
        self.norm = CorrectionNorm::Weighted {
            rtol: tolerance.rtol,
            atol_position: tolerance.atol_position,
            atol_velocity: tolerance.atol_velocity,
            bound: NEWTON_FRACTION,
        };
        for k in 1..t.stages {
            let row = &t.a[k];
            for i in 0..x0.len() {
                let (mut dx, mut dv) = (Vec3::zeros(), Vec3::zeros());
                for j in (0..k).filter(|&j| row[j] != 0.0) {
                    dx += self.v[j][i] * row[j];
                    dv += self.a[j][i] * row[j];
                }
                self.xt[i] = x0[i] + dx * h;
                self.vt[i] = v0[i] + dv * h;
            }
            if !self.solve_stage(scene, k, dh, t0 + t.c[k] * h, step, stats)? {
                return Ok(Real::INFINITY);
            }
        }
        // Stiffly accurate: the solution is the last stage.
        let last = t.stages - 1;
        {
            let (xo, vo) = next.parts_mut();
            xo.copy_from_slice(&self.xt);
            vo.copy_from_slice(&self.v[last]);
        }
        self.x1.copy_from_slice(&self.xt);
        self.v1.copy_from_slice(&self.v[last]);
        next.set_time(t0 + h);
        // The embedded estimate into the stage scratch, filtered through the last stage's
        // Newton matrix.
        let (ex, ev) = (&mut self.xt, &mut self.vt);
        for i in 0..x0.len() {
            let (mut dx, mut dv) = (Vec3::zeros(), Vec3::zeros());
            for j in (0..t.stages).filter(|&j| t.e[j] != 0.0) {
                dx += self.v[j][i] * t.e[j];
                dv += self.a[j][i] * t.e[j];
            }
            (ex[i], ev[i]) = (dx * h, dv * h);
        }
        let problem = StepProblem {
            scene,
            x: &self.x1,
            v: &self.v1,
            h: dh,
            t: t0 + h,
            dt: dh,
            step,
        };
        let newton = self.newton.as_mut().expect("prepared");
        newton.filter_error(&problem, ex, ev, stats)?;
        let (x1, v1) = (next.positions(), next.velocities());
        let inv = scene.inverse_masses();
        let (mut sum, mut n) = (0.0, 0usize);
        for i in (0..x0.len()).filter(|&i| inv[i] > 0.0) {
            sum += error_squares(
                tolerance,
                (&x0[i], &v0[i]),
                (&x1[i], &v1[i]),
                (&ex[i], &ev[i]),
            );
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
    /// (from `v`, `f/m`): third order.
    fn at(&self, cur: &State, i: usize, s: Real) -> (Vec3, Vec3) {
        let h = self.h;
        let (x0, v0) = (cur.positions()[i], cur.velocities()[i]);
        let (x1, v1) = (self.x1[i], self.v1[i]);
        let (a0, a1) = (self.a[0][i], self.a[self.tableau.stages - 1][i]);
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

/// An ESDIRK method's public type: its options, Newton options and driver.
macro_rules! esdirk_method {
    ($(#[$doc:meta])* $ty:ident, $tableau:expr, $label:literal) => {
        $(#[$doc])*
        #[derive(Debug)]
        pub struct $ty {
            /// Tolerance and step limits.
            pub options: AdaptiveOptions,
            driver: Driver<Esdirk>,
        }

        impl $ty {
            #[doc = concat!($label, " with the given options and the default Newton options.")]
            pub fn new(options: AdaptiveOptions) -> Self {
                Self::with_newton(options, NewtonOptions::default())
            }

            #[doc = concat!($label, " with the given options and Newton options (their")]
            /// `position_tolerance` is an upper bound; each solve is kept below the step's own).
            pub fn with_newton(options: AdaptiveOptions, newton: NewtonOptions) -> Self {
                let newton = NewtonOptions {
                    accept_unconverged: false,
                    ..newton
                };
                $ty {
                    options,
                    driver: Driver::new(options, Esdirk::new(&$tableau, newton)),
                }
            }

            /// The Newton options.
            pub fn newton_options(&self) -> NewtonOptions {
                self.driver.scheme().newton_options
            }
        }

        impl Default for $ty {
            fn default() -> Self {
                $ty::new(AdaptiveOptions::default())
            }
        }

        adaptive_integrator!($ty, true);
    };
}

esdirk_method!(
/// TR-BDF2: an adaptive, L-stable, second-order implicit method for stiff scenes, its error
/// estimated by an embedded third-order solution (Hosea and Shampine 1996) and its dense
/// output a cubic Hermite interpolant. Each step solves two backward-Euler-like velocity
/// problems of step `(1 - sqrt(2)/2) h`, kept 100 times below the step's tolerances: by
/// simplified Newton on one factorisation per attempt (as Radau5 and CVODE do), and where
/// that does not converge by [`NewtonOptions`]' Newton iteration; a Newton solve that fails
/// rejects the step and retries it at a fifth.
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
    TrBdf2,
    TR_BDF2,
    "TR-BDF2"
);

esdirk_method!(
/// KenCarp4, ESDIRK4(3)6L\[2\]SA (Kennedy and Carpenter 2003; OrdinaryDiffEq's `KenCarp4`):
/// an adaptive, L-stable, fourth-order implicit method with a third-order embedded
/// estimate, five Newton solves of step `h/4` per step (sharing backward Euler's sparse
/// Cholesky, solved as [`TrBdf2`]'s), and a cubic Hermite dense output. For stiff scenes
/// wanted more accurately than TR-BDF2 gives at its cost; its Newton options as
/// [`TrBdf2`]'s.
///
/// ```
/// use mote_core::{AdaptiveOptions, KenCarp4, Particle, Scene, Simulation, Spring, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.add_particles([Particle::new(Vec3::zeros()).pinned(), Particle::new(Vec3::x() * 1.1)])?;
/// scene.add_spring(Spring::new(0, 1, 1.0).with_rest_length(1.0))?;
/// let mut sim = Simulation::new(scene, KenCarp4::new(AdaptiveOptions::new(1e-9, 1e-12)));
/// sim.step(5.0)?;
/// let exact = 1.0 + 0.1 * (5.0 as f64).cos();
/// assert!((sim.state().positions()[1].x - exact).abs() < 1e-7);
/// # Ok(()) }
/// ```
    KenCarp4,
    KEN_CARP4,
    "KenCarp4"
);

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows sum to the nodes; the weights to one; the error weights to zero; the last row
    /// is the solution's (stiffly accurate), each row ending on the diagonal.
    #[test]
    fn the_tableaus_are_consistent() {
        for t in [&TR_BDF2, &KEN_CARP4] {
            for i in 1..t.stages {
                let sum: Real = t.a[i].iter().sum::<Real>() + t.gamma;
                assert!((sum - t.c[i]).abs() < 1e-14, "{} row {i}: {sum}", t.name);
            }
            let b: Real = t.a[t.stages - 1].iter().sum::<Real>() + t.gamma;
            assert!((b - 1.0).abs() < 1e-14, "{}: sum b = {b}", t.name);
            assert!(t.e.iter().sum::<Real>().abs() < 1e-14, "{}: sum e", t.name);
        }
    }
}

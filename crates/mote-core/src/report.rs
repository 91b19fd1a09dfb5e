//! Built-in accuracy problems and one work-precision measurement, shared by the tests, the
//! `work_precision` example and the Python reports (`mote report accuracy`).
//!
//! Each [`Problem`] builds a scene, a duration and a length scale, and either an exact
//! solution or a reference: a run of the most accurate method (RK4) at a small step, verified
//! by self-convergence (the reference at that step and at twice it agree to a stated bound,
//! [`Reference::agreement`]).

use std::time::{Duration, Instant};

#[cfg(feature = "collision")]
use crate::collision::{Collider, Material, Shape};
use crate::error::StepError;
use crate::integrate::{Integrator, Rk4};
use crate::math::{Real, Vec3};
use crate::problems::{GRAVITY, chain, cloth};
use crate::scene::{Particle, Scene, Spring};
use crate::simulation::{Simulation, StabilityCheck};

/// The names of the built-in problems, in report order.
/// (The bouncing ball needs the `collision` feature.)
pub const PROBLEMS: &[&str] = &[
    "harmonic",
    "damped",
    "projectile",
    "elastic_pendulum",
    "stiff_chain",
    #[cfg(feature = "collision")]
    "bouncing_ball",
    "cloth",
];

/// Samples along a run at which positions are compared (and the final time).
pub const SAMPLES: usize = 20;

/// An accuracy problem.
pub struct Problem {
    /// Its name (one of [`PROBLEMS`]).
    pub name: &'static str,
    /// The scene at t = 0.
    pub scene: Scene,
    /// Simulated time \[s\].
    pub duration: Real,
    /// The length errors are relative to \[m\] (an amplitude, a size).
    pub length: Real,
    /// Whether the exact dynamics conserve energy (then the drift is reported).
    pub conserves_energy: bool,
    exact: Option<fn(Real) -> Vec<Vec3>>,
    /// RK4 steps per sample interval of the reference (problems without a closed form).
    reference_steps: usize,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Problem({}, T = {} s)", self.name, self.duration)
    }
}

/// Harmonic oscillator: one particle of 1 kg on a spring (k = 1 N, l = 1 m) to a pinned anchor
/// along x, released 0.1 m from rest length: `x(t) = l + 0.1 cos t`.
fn harmonic_scene(damping: Real) -> Scene {
    let mut scene = Scene::new();
    scene
        .add_particles([
            Particle::new(Vec3::zeros()).pinned(),
            Particle::new(Vec3::new(1.1, 0.0, 0.0)),
        ])
        .expect("valid particles");
    scene
        .add_spring(
            Spring::new(0, 1, 1.0)
                .with_rest_length(1.0)
                .with_damping(damping),
        )
        .expect("valid spring");
    scene
}

/// Durations of the oscillator problems \[s\]: not whole periods, where the phase error of
/// the symplectic methods cancels in the displacement and the measured order doubles.
const HARMONIC_T: Real = 5.0;
const DAMPED_T: Real = 7.0;

/// Damping ratio of the damped problem (c = 0.2 N s/m with k/l = 1 N/m, m = 1 kg).
const ZETA: Real = 0.1;

fn harmonic_exact(t: Real) -> Vec<Vec3> {
    vec![Vec3::zeros(), Vec3::new(1.0 + 0.1 * t.cos(), 0.0, 0.0)]
}

fn damped_exact(t: Real) -> Vec<Vec3> {
    let wd = (1.0 - ZETA * ZETA).sqrt();
    let x = 0.1 * (-ZETA * t).exp() * ((wd * t).cos() + ZETA / wd * (wd * t).sin());
    vec![Vec3::zeros(), Vec3::new(1.0 + x, 0.0, 0.0)]
}

const PROJECTILE_V0: Vec3 = Vec3::new(3.0, 4.0, 0.0);

fn projectile_exact(t: Real) -> Vec<Vec3> {
    vec![PROJECTILE_V0 * t + GRAVITY * (0.5 * t * t)]
}

/// Bouncing ball: dropped from 1 m on the ground with restitution 0.8.
#[cfg(feature = "collision")]
const BOUNCE_E: Real = 0.8;

#[cfg(feature = "collision")]
fn bouncing_exact(t: Real) -> Vec<Vec3> {
    let g = GRAVITY.norm();
    let t1 = (2.0 / g).sqrt();
    if t <= t1 {
        return vec![Vec3::new(0.0, 1.0 - 0.5 * g * t * t, 0.0)];
    }
    // After impact k the ball leaves at e^k g t1 and lands 2 e^k t1 later.
    let (mut start, mut speed) = (t1, BOUNCE_E * g * t1);
    loop {
        let flight = 2.0 * speed / g;
        if t <= start + flight || flight < 1e-12 {
            let s = (t - start).min(flight);
            return vec![Vec3::new(0.0, speed * s - 0.5 * g * s * s, 0.0)];
        }
        start += flight;
        speed *= BOUNCE_E;
    }
}

/// The stiff chain: 20 particles of 10 g, k = 1e5 N, l = 0.05 m, c = 0.01 N s/m.
const CHAIN_N: usize = 20;
const CHAIN_K: Real = 1e5;
const CHAIN_M: Real = 0.01;
const CHAIN_L: Real = 0.05;
const CHAIN_C: Real = 0.01;

/// The stiff chain's exact motion. It hangs and moves along y only, every spring stretched,
/// so its dynamics are linear: `m y'' = -(k/l) L (y - y_eq) - c L y'` with `L` the chain's
/// Laplacian (anchor fixed, tip free). Spring stiffness and damping share `L`, so its
/// eigenvectors decouple the modes: each a damped oscillator with `w0^2 = k lambda / (l m)`
/// and decay rate `c lambda / (2 m)`, released from rest at the rest-length shape.
fn chain_exact(t: Real) -> Vec<Vec3> {
    let n = CHAIN_N;
    let laplacian = nalgebra::DMatrix::from_fn(n, n, |i, j| match (i, j) {
        _ if i == j && i + 1 == n => 1.0,
        _ if i == j => 2.0,
        _ if i.abs_diff(j) == 1 => -1.0,
        _ => 0.0,
    });
    let eigen = nalgebra::SymmetricEigen::new(laplacian);
    let equilibrium = crate::problems::chain_equilibrium(n, CHAIN_K, CHAIN_M, CHAIN_L);
    let start = nalgebra::DVector::from_fn(n, |i, _| {
        -((i + 1) as Real) * CHAIN_L - equilibrium[i + 1].y
    });
    let mut modes = eigen.eigenvectors.transpose() * start;
    for (q, &lambda) in modes.iter_mut().zip(eigen.eigenvalues.iter()) {
        let w0 = (CHAIN_K * lambda / (CHAIN_L * CHAIN_M)).sqrt();
        let decay = CHAIN_C * lambda / (2.0 * CHAIN_M);
        let wd = (w0 * w0 - decay * decay).sqrt();
        *q *= (-decay * t).exp() * ((wd * t).cos() + decay / wd * (wd * t).sin());
    }
    let y = eigen.eigenvectors * modes;
    std::iter::once(Vec3::zeros())
        .chain((0..n).map(|i| Vec3::new(0.0, equilibrium[i + 1].y + y[i], 0.0)))
        .collect()
}

/// The problem called `name`, or `None`.
///
/// ```
/// let p = mote_core::report::problem("harmonic").unwrap();
/// assert_eq!(p.exact(0.0).unwrap()[1].x, 1.1);
/// ```
pub fn problem(name: &str) -> Option<Problem> {
    let p = |name, scene, duration, length, conserves_energy, exact| Problem {
        name,
        scene,
        duration,
        length,
        conserves_energy,
        exact,
        reference_steps: REFERENCE_STEPS,
    };
    Some(match name {
        "harmonic" => p(
            "harmonic",
            harmonic_scene(0.0),
            HARMONIC_T,
            0.1,
            true,
            Some(harmonic_exact as fn(Real) -> Vec<Vec3>),
        ),
        "damped" => p(
            "damped",
            harmonic_scene(2.0 * ZETA),
            DAMPED_T,
            0.1,
            false,
            Some(damped_exact),
        ),
        "projectile" => {
            let mut scene = Scene::new();
            scene.set_gravity(GRAVITY).expect("finite");
            scene
                .add_particle(Particle::new(Vec3::zeros()).with_velocity(PROJECTILE_V0))
                .expect("valid particle");
            p("projectile", scene, 0.8, 1.0, true, Some(projectile_exact))
        }
        "elastic_pendulum" => {
            let mut scene = Scene::new();
            scene.set_gravity(GRAVITY).expect("finite");
            scene
                .add_particles([
                    Particle::new(Vec3::zeros()).pinned(),
                    Particle::new(Vec3::new(0.6, -0.9, 0.2))
                        .with_velocity(Vec3::new(0.0, 0.0, 1.0)),
                ])
                .expect("valid particles");
            scene
                .add_spring(Spring::new(0, 1, 100.0).with_rest_length(1.0))
                .expect("valid spring");
            p("elastic_pendulum", scene, 2.0, 1.0, true, None)
        }
        "stiff_chain" => {
            let (n, k, m, l) = (CHAIN_N, CHAIN_K, CHAIN_M, CHAIN_L);
            let scene = chain(n, k, CHAIN_C, m, l).expect("valid chain");
            // Its motion is the static sag of the tip, m g l n (n + 1) / (2 k) = 1e-5 m:
            // errors are relative to that, not to the chain's length.
            let sag = m * GRAVITY.norm() * l * (n * (n + 1)) as Real / (2.0 * k);
            p(
                "stiff_chain",
                scene,
                2.0,
                sag,
                false,
                Some(chain_exact as fn(Real) -> Vec<Vec3>),
            )
        }
        #[cfg(feature = "collision")]
        "bouncing_ball" => {
            let mut scene = Scene::new();
            scene.set_gravity(GRAVITY).expect("finite");
            scene
                .add_particle(Particle::new(Vec3::new(0.0, 1.0, 0.0)))
                .expect("valid particle");
            let ground = Shape::half_space(Vec3::y(), 0.0).expect("unit normal");
            scene
                .add_collider(Collider::new(ground).with_material(Material::restitution(BOUNCE_E)))
                .expect("valid collider");
            p(
                "bouncing_ball",
                scene,
                2.0,
                1.0,
                false,
                Some(bouncing_exact),
            )
        }
        "cloth" => p(
            "cloth",
            cloth(8, 1e3).expect("valid cloth"),
            1.0,
            1.0,
            false,
            None,
        ),
        _ => return None,
    })
}

impl Problem {
    /// The exact positions at `t`, where the problem has a closed form.
    pub fn exact(&self, t: Real) -> Option<Vec<Vec3>> {
        self.exact.map(|f| f(t))
    }

    /// Whether the problem has a closed form (otherwise [`Problem::reference`] is used).
    pub fn has_exact(&self) -> bool {
        self.exact.is_some()
    }

    /// Positions at the [`SAMPLES`] + 1 sample times `k T / SAMPLES`: exact, or the reference.
    pub fn truth(&self) -> Result<(Vec<Vec<Vec3>>, Option<Reference>), StepError> {
        self.truth_while(&mut || true)
    }

    /// [`Problem::truth`], asking `keep_going` before each reference step: when it says no,
    /// [`StepError::Interrupted`].
    pub fn truth_while(
        &self,
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<(Vec<Vec<Vec3>>, Option<Reference>), StepError> {
        match self.exact {
            Some(f) => Ok((
                (0..=SAMPLES)
                    .map(|k| f(self.duration * k as Real / SAMPLES as Real))
                    .collect(),
                None,
            )),
            None => {
                let reference = self.reference_while(keep_going)?;
                Ok((reference.samples.clone(), Some(reference)))
            }
        }
    }

    /// RK4 at 4096 steps per sample interval (8 times more on the stiff chain), checked
    /// against RK4 at half as many.
    pub fn reference(&self) -> Result<Reference, StepError> {
        self.reference_while(&mut || true)
    }

    fn reference_while(
        &self,
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<Reference, StepError> {
        let fine = sample_run(self, Box::new(Rk4::new()), self.reference_steps, keep_going)?;
        let coarse = sample_run(
            self,
            Box::new(Rk4::new()),
            self.reference_steps / 2,
            keep_going,
        )?;
        let agreement = max_error(&fine, &coarse) / self.length;
        Ok(Reference {
            dt: self.duration / (SAMPLES * self.reference_steps) as Real,
            agreement,
            samples: fine,
        })
    }
}

/// Reference steps per sample interval (RK4), by default.
const REFERENCE_STEPS: usize = 4096;

/// A reference solution and how well it is verified.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Its step \[s\].
    pub dt: Real,
    /// The largest difference, relative to the length scale, between the reference and RK4 at
    /// twice its step: an upper bound (16 times, for fourth order) on the reference's own error.
    pub agreement: Real,
    /// Positions at the sample times.
    pub samples: Vec<Vec<Vec3>>,
}

fn max_error(a: &[Vec<Vec3>], b: &[Vec<Vec3>]) -> Real {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).norm()))
        .fold(0.0, Real::max)
}

fn sample_run(
    p: &Problem,
    integrator: Box<dyn Integrator>,
    per_sample: usize,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<Vec<Vec<Vec3>>, StepError> {
    let mut sim = Simulation::with_boxed(p.scene.clone(), integrator);
    sim.set_stability_check(StabilityCheck::Ignore);
    let dt = p.duration / (SAMPLES * per_sample) as Real;
    let mut out = vec![sim.state().positions().to_vec()];
    for _ in 0..SAMPLES {
        advance_while(&mut sim, dt, per_sample as u64, keep_going)?;
        out.push(sim.state().positions().to_vec());
    }
    Ok(out)
}

/// [`Simulation::advance`], asking `keep_going` before each step: when it says no,
/// [`StepError::Interrupted`].
fn advance_while(
    sim: &mut Simulation,
    dt: Real,
    steps: u64,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<crate::stats::StepStats, StepError> {
    let mut total = crate::stats::StepStats {
        converged: true,
        ..Default::default()
    };
    for _ in 0..steps {
        if !keep_going() {
            return Err(StepError::Interrupted {
                steps: sim.state().step(),
            });
        }
        total += sim.step(dt)?;
    }
    Ok(total)
}

/// One run of a work-precision sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Problem name.
    pub problem: &'static str,
    /// Integrator name.
    pub integrator: &'static str,
    /// Step \[s\] (for an adaptive method, the mean of the steps it took).
    pub dt: Real,
    /// Steps taken (for an adaptive method, its accepted steps).
    pub steps: u64,
    /// Steps an adaptive method rejected.
    pub rejected_steps: u64,
    /// Position error at the final time, relative to the length scale (NaN if diverged).
    pub final_error: Real,
    /// Largest position error over the sample times, relative (NaN if diverged).
    pub max_error: Real,
    /// `|E(T) - E(0)| / |E(0)|` where energy is conserved (else NaN).
    pub energy_drift: Real,
    /// Wall time of the run, the fastest of the repeats.
    pub wall: Duration,
    /// Force evaluations.
    pub force_evaluations: u64,
    /// Newton iterations.
    pub newton_iterations: u64,
    /// `None`, or the error that stopped the run (divergence with its step, Newton failure).
    pub failure: Option<String>,
    /// The step at which it failed.
    pub failed_at: Option<u64>,
}

/// Runs `problem` with the integrator `make` builds at `per_sample` steps per sample interval
/// (dt = T / (SAMPLES per_sample)), `repeats` times after a warm-up (`repeats = 0`: once,
/// without one: for runs long enough not to need it), against `truth` (from
/// [`Problem::truth`]). An adaptive integrator takes the steps its tolerance needs instead
/// (`per_sample` is not used) and records the samples by dense output
/// ([`Simulation::run_sampled`]).
pub fn measure(
    problem: &Problem,
    make: &dyn Fn() -> Box<dyn Integrator>,
    per_sample: usize,
    repeats: usize,
    truth: &[Vec<Vec3>],
) -> Run {
    measure_while(problem, make, per_sample, repeats, truth, &mut || true)
        .unwrap_or_else(|| unreachable!("never stopped"))
}

/// [`measure`], asking `keep_going` before each step: `None` when it says no.
pub fn measure_while(
    problem: &Problem,
    make: &dyn Fn() -> Box<dyn Integrator>,
    per_sample: usize,
    repeats: usize,
    truth: &[Vec<Vec3>],
    keep_going: &mut dyn FnMut() -> bool,
) -> Option<Run> {
    let dt = problem.duration / (SAMPLES * per_sample) as Real;
    let times: Vec<Real> = (0..=SAMPLES)
        .map(|k| problem.duration * k as Real / SAMPLES as Real)
        .collect();
    let mut best = Duration::MAX;
    let mut result = None;
    for _ in 0..repeats + 1 {
        let mut sim = Simulation::with_boxed(problem.scene.clone(), make());
        sim.set_stability_check(StabilityCheck::Ignore);
        let e0 = sim.energy().total();
        let started = Instant::now();
        let error = |positions: &[Vec3], expected: &[Vec3]| {
            let worst = positions
                .iter()
                .zip(expected)
                .map(|(p, q)| (p - q).norm())
                .fold(0.0, Real::max);
            worst / problem.length
        };
        let mut errors = Vec::with_capacity(SAMPLES);
        let mut outcome = Ok(crate::stats::StepStats::default());
        let adaptive = sim.integrator().is_adaptive();
        if adaptive {
            // Every sample by dense output, in one run.
            let n = sim.state().particle_count();
            match sim.run_sampled(problem.duration, None, &times, &mut *keep_going) {
                Ok(run) if run.times.len() < times.len() => return None,
                Ok(run) => {
                    for (k, expected) in truth.iter().enumerate().skip(1) {
                        errors.push(error(&run.positions[k * n..(k + 1) * n], expected));
                    }
                    outcome = Ok(run.stats);
                }
                Err(failed) if matches!(failed.error, StepError::Interrupted { .. }) => {
                    return None;
                }
                Err(failed) => outcome = Err(failed.error),
            }
        }
        for expected in truth[1..=SAMPLES].iter().filter(|_| !adaptive) {
            match advance_while(&mut sim, dt, per_sample as u64, keep_going) {
                Err(StepError::Interrupted { .. }) => return None,
                Ok(stats) => {
                    if let Ok(total) = &mut outcome {
                        *total += stats;
                    }
                }
                Err(e) => {
                    outcome = Err(e);
                    break;
                }
            }
            errors.push(error(sim.state().positions(), expected));
        }
        let elapsed = started.elapsed();
        best = best.min(elapsed);
        let run = match outcome {
            Ok(stats) => Run {
                problem: problem.name,
                integrator: sim.integrator().name(),
                dt: if sim.integrator().is_adaptive() {
                    problem.duration / stats.accepted_steps.max(1) as Real
                } else {
                    dt
                },
                steps: if sim.integrator().is_adaptive() {
                    stats.accepted_steps
                } else {
                    stats.steps
                },
                rejected_steps: stats.rejected_steps,
                final_error: *errors.last().unwrap_or(&Real::NAN),
                max_error: errors.iter().copied().fold(0.0, Real::max),
                energy_drift: if problem.conserves_energy {
                    (sim.energy().total() - e0).abs() / e0.abs()
                } else {
                    Real::NAN
                },
                wall: elapsed,
                force_evaluations: stats.force_evaluations,
                newton_iterations: stats.newton_iterations,
                failure: None,
                failed_at: None,
            },
            Err(e) => {
                let failed_at = match &e {
                    StepError::Diverged { step, .. }
                    | StepError::NewtonDidNotConverge { step, .. }
                    | StepError::SingularNewtonMatrix { step }
                    | StepError::EnergyGrowth { step, .. }
                    | StepError::Force { step, .. } => Some(*step),
                    _ => None,
                };
                Run {
                    problem: problem.name,
                    integrator: sim.integrator().name(),
                    dt,
                    steps: sim.state().step(),
                    rejected_steps: 0,
                    final_error: Real::NAN,
                    max_error: Real::NAN,
                    energy_drift: Real::NAN,
                    wall: elapsed,
                    force_evaluations: 0,
                    newton_iterations: 0,
                    failure: Some(e.to_string()),
                    failed_at,
                }
            }
        };
        let diverged = run.failure.is_some();
        result = Some(run);
        if diverged {
            break; // a failing run is not repeated
        }
    }
    let mut run = result.expect("at least one run");
    run.wall = best;
    Some(run)
}

//! The explicit adaptive pairs, Tsitouras 5(4) and Dormand–Prince 8(5,3), on one engine.

use crate::error::StepError;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::tableau::{DOP853, MAX_STAGES, TSIT5, Tableau, Terms};
use super::{
    AdaptiveOptions, ControllerState, Driver, Pi, Scheme, Tolerance, accelerations, error_squares,
};
use crate::integrate::Integrator;

/// One stage's slope of one particle: its `k_x` (a velocity) and `k_v` (an acceleration),
/// the six components in a row.
type Slope = [Real; 6];

/// An explicit Runge–Kutta pair on `y = (x, v)`, `y' = (v, f(x, v)/m)`.
///
/// The slopes are stored particle by particle, `k[i * S + j]` for particle `i` and stage
/// `j` of `S = dense_stages`: the sums over the stages (each stage's state, the solution,
/// the error estimate, the dense output), which are most of the arithmetic besides the
/// force evaluations, then read one contiguous run per particle.
#[derive(Debug, Clone)]
pub(crate) struct Erk {
    tableau: &'static Tableau,
    pi: Pi,
    k: Vec<Slope>,
    /// A stage's positions and velocities (its `k_x`), and the accelerations at them (its
    /// `k_v`), contiguous for the force evaluation.
    xs: Vec<Vec3>,
    vs: Vec<Vec3>,
    acc: Vec<Vec3>,
    /// The particles that stay where they are in the last attempt (pinned and at rest), in
    /// increasing order: every stage of theirs is zero, so their sums are skipped (`x + 0` is
    /// what they give, bit for bit). The anchor of a one-particle oscillator is half of its
    /// particles: skipping it saves 6 to 10 percent of a Dop853 run there
    /// (`benches/README.md`).
    still: Vec<usize>,
    /// The derivative at the current state is in stage 0.
    start: bool,
    /// The derivative at the last attempt's solution is in stage `stages`.
    end: bool,
    /// The last attempt's dense-output stages are computed.
    dense: bool,
    /// The last attempt was accepted and its end derivative is the next start (moved to
    /// stage 0 when the next step starts).
    first_same_as_last: bool,
    /// The last attempt's step \[s\].
    h: Real,
}

impl Erk {
    fn new(tableau: &'static Tableau, pi: Pi) -> Self {
        Erk {
            tableau,
            pi,
            k: Vec::new(),
            xs: Vec::new(),
            vs: Vec::new(),
            acc: Vec::new(),
            still: Vec::new(),
            start: false,
            end: false,
            dense: false,
            first_same_as_last: false,
            h: 0.0,
        }
    }

    /// The stages of particle `i`.
    #[inline]
    fn slopes(&self, i: usize) -> &[Slope] {
        let stages = self.tableau.dense_stages;
        &self.k[i * stages..(i + 1) * stages]
    }

    /// The derivative at `(t, x, v)` into stage `s`: one force evaluation.
    fn derivative(
        &mut self,
        scene: &Scene,
        (t, x, v): (Real, &[Vec3], &[Vec3]),
        s: usize,
        step: u64,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        accelerations(scene, (t, x, v), &mut self.acc, step, stats)?;
        store(&mut self.k, self.tableau.dense_stages, s, (v, &self.acc));
        Ok(())
    }

    /// Evaluates stage `s` of the step `h` from `cur`: its state from the stages before,
    /// then its derivative.
    fn stage(
        &mut self,
        scene: &Scene,
        cur: &State,
        s: usize,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        let t = self.tableau;
        let (x, v) = (cur.positions(), cur.velocities());
        let (k, stages) = (&self.k[..], t.dense_stages);
        combine(
            (k, stages, &t.sums.a[s]),
            (x, v),
            self.h,
            &self.still,
            (&mut self.xs, &mut self.vs),
        );
        let time = cur.time() + t.c[s] * self.h;
        accelerations(
            scene,
            (time, &self.xs, &self.vs),
            &mut self.acc,
            cur.step() + 1,
            stats,
        )?;
        store(&mut self.k, stages, s, (&self.vs, &self.acc));
        Ok(())
    }

    /// The derivative at the last attempt's solution `next`, into stage `stages`.
    fn end_derivative(
        &mut self,
        scene: &Scene,
        next: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        if !self.end {
            let (x, v) = (next.positions(), next.velocities());
            let (s, step) = (self.tableau.stages, next.step() + 1);
            self.derivative(scene, (next.time(), x, v), s, step, stats)?;
            self.end = true;
        }
        Ok(())
    }
}

impl Scheme for Erk {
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
        self.pi
    }

    fn prepare(&mut self, scene: &Scene) {
        let n = scene.particle_count();
        self.k = vec![[0.0; 6]; n * self.tableau.dense_stages];
        self.xs = vec![Vec3::zeros(); n];
        self.vs = vec![Vec3::zeros(); n];
        self.acc = vec![Vec3::zeros(); n];
        self.still = Vec::with_capacity(n);
    }

    fn forget(&mut self) {
        (self.start, self.first_same_as_last) = (false, false);
    }

    fn start(
        &mut self,
        scene: &Scene,
        cur: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        if std::mem::take(&mut self.first_same_as_last) {
            let (last, stages) = (self.tableau.stages, self.tableau.dense_stages);
            for k in self.k.chunks_exact_mut(stages) {
                k[0] = k[last];
            }
            (self.end, self.dense) = (false, false);
        }
        if !self.start {
            let (x, v) = (cur.positions(), cur.velocities());
            self.derivative(scene, (cur.time(), x, v), 0, cur.step() + 1, stats)?;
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
        (self.end, self.dense) = (false, false);
        let (x, v) = (cur.positions(), cur.velocities());
        let w = scene.inverse_masses();
        self.still.clear();
        let still = (0..x.len()).filter(|&i| w[i] == 0.0 && v[i] == Vec3::zeros());
        self.still.extend(still);
        for s in 1..t.stages {
            self.stage(scene, cur, s, stats)?;
        }
        let stages = (&self.k[..], t.dense_stages, &t.sums.b);
        combine(stages, (x, v), h, &self.still, next.parts_mut());
        next.set_time(cur.time() + h);
        // Tsit5's estimate weighs the derivative at the solution (first same as last).
        if t.e[t.stages] != 0.0 {
            self.end_derivative(scene, next, stats)?;
        }
        let (xo, vo) = (next.positions(), next.velocities());
        let (mut high, mut low, mut n) = (0.0, 0.0, 0usize);
        for i in (0..x.len()).filter(|&i| w[i] > 0.0) {
            let k = self.slopes(i);
            let squares = |e: &Terms| {
                let (ex, ev) = halves(&sum(k, e));
                error_squares(tolerance, (&x[i], &v[i]), (&xo[i], &vo[i]), (&ex, &ev))
            };
            high += squares(&t.sums.e);
            if let Some(e3) = &t.sums.e_low {
                low += squares(e3);
            }
            n += 6;
        }
        if n == 0 {
            return Ok(0.0);
        }
        let n = n as Real;
        let err = match t.e_low {
            // Tsit5: h |e|, RMS.
            None => h * (high / n).sqrt(),
            // DOP853: the fifth-order estimate, damped by the third-order one where that is
            // large (Hairer's code): h |e5|^2 / sqrt(n (|e5|^2 + 0.01 |e3|^2)).
            Some(_) if high == 0.0 && low == 0.0 => 0.0,
            Some(_) => h * high / (n * (high + 0.01 * low)).sqrt(),
        };
        // A non-finite estimate (an overflowing stage) is a rejection, not an acceptance.
        Ok(if err.is_nan() { Real::INFINITY } else { err })
    }

    fn accepted(
        &mut self,
        scene: &Scene,
        next: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        // The end derivative becomes the next start when the next step starts: until then
        // the stages still describe this step (its dense output).
        self.end_derivative(scene, next, stats)?;
        (self.start, self.first_same_as_last) = (true, true);
        Ok(())
    }

    fn dense(
        &mut self,
        scene: &Scene,
        cur: &State,
        next: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        let t = self.tableau;
        if !self.dense {
            self.end_derivative(scene, next, stats)?;
            for s in t.stages + 1..t.dense_stages {
                self.stage(scene, cur, s, stats)?;
            }
            self.dense = true;
        }
        Ok(())
    }

    fn last_step(&self) -> Real {
        self.h
    }

    fn at(&self, cur: &State, i: usize, s: Real) -> (Vec3, Vec3) {
        let t = self.tableau;
        if self.still.binary_search(&i).is_ok() {
            return (
                cur.positions()[i] + Vec3::zeros(),
                cur.velocities()[i] + Vec3::zeros(),
            );
        }
        let mut w = [0.0; MAX_STAGES];
        (t.weights)(s, &mut w);
        let mut d = [0.0; 6];
        for (k, wj) in self.slopes(i).iter().zip(&w) {
            for (d, k) in d.iter_mut().zip(k) {
                *d += k * wj;
            }
        }
        let (dx, dv) = halves(&d);
        (
            cur.positions()[i] + dx * self.h,
            cur.velocities()[i] + dv * self.h,
        )
    }
}

/// Stores the velocities `v` and accelerations `a` of every particle as stage `s` of the
/// slopes `k` (`stages` per particle).
fn store(k: &mut [Slope], stages: usize, s: usize, (v, a): (&[Vec3], &[Vec3])) {
    for ((k, v), a) in k.chunks_exact_mut(stages).zip(v).zip(a) {
        k[s] = [v.x, v.y, v.z, a.x, a.y, a.z];
    }
}

/// A slope's `k_x` and `k_v`.
#[inline]
fn halves(d: &Slope) -> (Vec3, Vec3) {
    (Vec3::new(d[0], d[1], d[2]), Vec3::new(d[3], d[4], d[5]))
}

/// `sum_j c_j k_j` over the terms `(j, c_j)` of one particle's stages `k`.
#[inline]
fn sum(k: &[Slope], terms: &Terms) -> Slope {
    let mut d = [0.0; 6];
    for (j, c) in terms.iter() {
        for (d, k) in d.iter_mut().zip(&k[j]) {
            *d += k * c;
        }
    }
    d
}

/// `(x, v) + h sum_j c_j k_j` over the terms `(j, c_j)` (the nonzero weights, in stage
/// order) of the slopes `k` (`stages` per particle) into `out`, for every particle; the
/// sorted `still` ones, whose stages are all zero, take `(x, v) + 0` without the sums (the
/// same bits).
fn combine(
    (k, stages, terms): (&[Slope], usize, &Terms),
    (x, v): (&[Vec3], &[Vec3]),
    h: Real,
    still: &[usize],
    (xo, vo): (&mut [Vec3], &mut [Vec3]),
) {
    let mut from = 0;
    for end in still.iter().copied().chain(std::iter::once(x.len())) {
        for i in from..end {
            let (dx, dv) = halves(&sum(&k[i * stages..(i + 1) * stages], terms));
            xo[i] = x[i] + dx * h;
            vo[i] = v[i] + dv * h;
        }
        if end < x.len() {
            (xo[end], vo[end]) = (x[end] + Vec3::zeros(), v[end] + Vec3::zeros());
        }
        from = end + 1;
    }
}

/// The [`Integrator`] impl of an adaptive method holding a [`Driver`] in `driver`.
macro_rules! adaptive_integrator {
    ($ty:ident, $implicit:expr) => {
        impl Integrator for $ty {
            fn name(&self) -> &'static str {
                self.driver.name()
            }
            fn is_implicit(&self) -> bool {
                $implicit
            }
            fn stability_limit(&self) -> Option<Real> {
                // The controller keeps each internal step stable: no limit on `dt`.
                None
            }
            fn prepare(&mut self, scene: &Scene) {
                self.driver.prepare(scene);
            }
            fn step(
                &mut self,
                scene: &Scene,
                state: &State,
                out: &mut State,
                dt: Real,
            ) -> Result<StepStats, StepError> {
                self.driver.options = self.options;
                self.driver.step(scene, state, out, dt)
            }
            fn controller(&self) -> Option<ControllerState> {
                Some(self.driver.controller())
            }
            fn set_controller(&mut self, state: ControllerState) {
                self.driver.set_controller(state);
            }
            fn is_adaptive(&self) -> bool {
                true
            }
            fn step_free(
                &mut self,
                scene: &Scene,
                state: &State,
                out: &mut State,
                t_end: Real,
                sample: Option<Real>,
            ) -> Result<StepStats, StepError> {
                self.driver.options = self.options;
                self.driver.step_free(scene, state, out, t_end, sample)
            }
            fn interpolate(&self, t: Real, out: &mut State) -> Result<(), StepError> {
                self.driver.interpolate(t, out)
            }
        }
    };
}
#[cfg(feature = "implicit")]
pub(crate) use adaptive_integrator;

/// An explicit pair's public type: its options and driver.
macro_rules! erk_method {
    ($(#[$doc:meta])* $ty:ident, $tableau:expr, $pi:expr, $label:literal) => {
        $(#[$doc])*
        #[derive(Debug)]
        pub struct $ty {
            /// Tolerance and step limits.
            pub options: AdaptiveOptions,
            driver: Driver<Erk>,
        }

        impl $ty {
            #[doc = concat!($label, " with the given options.")]
            pub fn new(options: AdaptiveOptions) -> Self {
                $ty {
                    options,
                    driver: Driver::new(options, Erk::new(&$tableau, $pi)),
                }
            }
        }

        impl Default for $ty {
            fn default() -> Self {
                $ty::new(AdaptiveOptions::default())
            }
        }

        adaptive_integrator!($ty, false);
    };
}

erk_method!(
/// Tsitouras 5(4) (`Tsit5`): an explicit fifth-order pair with a fourth-order error
/// estimate, seven stages of which the last is the first of the next step (six force
/// evaluations per accepted step), and a free fourth-order dense output. The usual first
/// choice for non-stiff problems at moderate tolerances (1e-3 to 1e-8).
///
/// ```
/// use mote_core::{AdaptiveOptions, Particle, Scene, Simulation, Tsit5, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
/// scene.add_particle(Particle::new(Vec3::zeros()))?;
/// let mut sim = Simulation::new(scene, Tsit5::new(AdaptiveOptions::new(1e-8, 1e-10)));
/// let stats = sim.step(1.0)?; // one output interval of 1 s, steps chosen inside it
/// assert!(stats.accepted_steps >= 1);
/// assert!((sim.state().positions()[0].y + 4.9).abs() < 1e-9);
/// # Ok(()) }
/// ```
    Tsit5,
    TSIT5,
    TSIT5_PI,
    "Tsitouras 5(4)"
);

/// Hairer's DOPRI5 constants: Lund stabilisation 0.04, ratios 0.2 to 10.
const TSIT5_PI: Pi = Pi {
    beta: 0.04,
    shift: 0.75 * 0.04,
    shrink: 0.2,
    grow: 10.0,
};

erk_method!(
/// Dormand–Prince 8(5,3) (`Dop853`): an explicit eighth-order pair, twelve stages (and the
/// derivative at the solution), an error estimate combining fifth- and third-order ones,
/// and a seventh-order dense output from three more stages (computed only where it is
/// used: collisions and sampled runs). For tight tolerances (1e-7 and below).
///
/// ```
/// use mote_core::{AdaptiveOptions, Dop853, Particle, Scene, Simulation, Spring, Vec3};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let mut scene = Scene::new();
/// scene.add_particles([Particle::new(Vec3::zeros()).pinned(), Particle::new(Vec3::x() * 1.1)])?;
/// scene.add_spring(Spring::new(0, 1, 1.0).with_rest_length(1.0))?;
/// let mut sim = Simulation::new(scene, Dop853::new(AdaptiveOptions::new(1e-10, 1e-12)));
/// sim.step(5.0)?;
/// let exact = 1.0 + 0.1 * (5.0 as f64).cos();
/// assert!((sim.state().positions()[1].x - exact).abs() < 1e-9);
/// # Ok(()) }
/// ```
    Dop853,
    DOP853,
    DOP853_PI,
    "Dormand-Prince 8(5,3)"
);

/// Hairer's DOP853 constants, ratios 1/3 to 6, with its Lund stabilisation switched on at the
/// largest value its code recommends (0.04; the code's default is 0, a plain I controller).
/// On the accuracy problems this takes 6 to 24 percent fewer force evaluations to a largest
/// error of 1e-6 (8 percent on cloth-8, whose steps its stability limits), the step sequence
/// no longer oscillating between rejections and small errors (`benches/README.md`).
const DOP853_PI: Pi = Pi {
    beta: 0.04,
    shift: 0.2 * 0.04,
    shrink: 1.0 / 3.0,
    grow: 6.0,
};

//! Error-controlled adaptive methods: each [`Integrator::step`] of `dt` is covered by as
//! many internal steps as the tolerance needs, the last one shortened to end exactly at
//! `t + dt` (so `dt` is the output interval, not the step).
//!
//! Every internal step is checked by the method's embedded error estimate in the weighted
//! RMS norm of Hairer, Nørsett and Wanner (I, II.4): component `i` of the estimate `err` is
//! scaled by `atol_i + rtol max(|y0_i|, |y1_i|)` (`atol` separate for positions and
//! velocities) and the step is accepted when the RMS over every free particle's six
//! components is at most 1. The next step size comes from a PI controller (Gustafsson;
//! Hairer–Wanner II, IV.2) with a safety factor of 0.9 and growth limits; the first step of a
//! run from Hairer's starting-step algorithm. The controller's memory
//! ([`ControllerState`]) is part of a run: a run saved and resumed with it continues bit
//! for bit.
//!
//! Collisions: a particle clear of every collider at the start of an internal step whose
//! swept segment reaches one is followed along the step's dense output, and the first time
//! it touches (the root of its signed distance along the interpolant, to a hundredth of the
//! collision skin) ends the step there: the state is interpolated to that time, the contact
//! responds, and integration restarts from it. A particle that starts the step touching a
//! collider and not moving away from it (resting or sliding contact) is not an event: the
//! fixed-step contact response handles it at the end of each internal step, so resting
//! contact costs the controller nothing (its first-order error is not part of the estimate).

#[cfg(feature = "implicit")]
mod esdirk;
mod explicit;
mod tableau;

#[cfg(feature = "implicit")]
pub use esdirk::{KenCarp4, TrBdf2};
pub use explicit::{Dop853, Tsit5};

use crate::error::StepError;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::explicit::accel;
use super::forces::{self, force_failure};
use super::{Prepared, check_finite, check_step, next_stamp};

/// The accuracy an adaptive method keeps each internal step to: the local error of every
/// position component below `atol_position + rtol |x|` and of every velocity component below
/// `atol_velocity + rtol |v|`, in the RMS over all of them.
///
/// ```
/// use mote_core::Tolerance;
/// let tight = Tolerance::new(1e-8, 1e-10).with_velocity_atol(1e-8);
/// assert_eq!((tight.rtol, tight.atol_position, tight.atol_velocity), (1e-8, 1e-10, 1e-8));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Relative tolerance (default 1e-6).
    pub rtol: Real,
    /// Absolute tolerance on positions \[m\] (default 1e-9).
    pub atol_position: Real,
    /// Absolute tolerance on velocities \[m/s\] (default 1e-9).
    pub atol_velocity: Real,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance::new(1e-6, 1e-9)
    }
}

impl Tolerance {
    /// Relative tolerance `rtol`, absolute tolerance `atol` on positions \[m\] and
    /// velocities \[m/s\] alike.
    pub fn new(rtol: Real, atol: Real) -> Self {
        Tolerance {
            rtol,
            atol_position: atol,
            atol_velocity: atol,
        }
    }

    /// The same, with the absolute tolerance on velocities \[m/s\] set apart.
    pub fn with_velocity_atol(mut self, atol: Real) -> Self {
        self.atol_velocity = atol;
        self
    }

    /// Fails with [`StepError::InvalidRun`] unless every tolerance is finite and >= 0 and
    /// the relative one or both absolute ones are > 0.
    fn check(&self) -> Result<(), StepError> {
        for (parameter, value) in [
            ("rtol", self.rtol),
            ("atol_position", self.atol_position),
            ("atol_velocity", self.atol_velocity),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(StepError::InvalidRun { parameter, value });
            }
        }
        if self.rtol == 0.0 && (self.atol_position == 0.0 || self.atol_velocity == 0.0) {
            return Err(StepError::InvalidRun {
                parameter: "rtol (0 needs both absolute tolerances > 0)",
                value: 0.0,
            });
        }
        Ok(())
    }

    /// The scale of a component that was `a` and became `b`, position or velocity.
    #[inline]
    fn scale(&self, a: Real, b: Real, velocity: bool) -> Real {
        let atol = if velocity {
            self.atol_velocity
        } else {
            self.atol_position
        };
        atol + self.rtol * a.abs().max(b.abs())
    }
}

/// Options of an adaptive method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveOptions {
    /// The accuracy of each internal step.
    pub tolerance: Tolerance,
    /// The most internal steps (accepted and rejected) one [`Integrator::step`] may take
    /// (default 100,000): past it the step fails with [`StepError::TooManyAdaptiveSteps`]
    /// instead of crawling on (an explicit method on a stiff scene).
    ///
    /// [`Integrator::step`]: crate::Integrator::step
    pub max_steps: u64,
    /// Take each `dt` as one step, without error control (to measure the method's order).
    pub fixed_step: bool,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        AdaptiveOptions {
            tolerance: Tolerance::default(),
            max_steps: 100_000,
            fixed_step: false,
        }
    }
}

impl AdaptiveOptions {
    /// The defaults with the tolerance `rtol`, `atol`.
    pub fn new(rtol: Real, atol: Real) -> Self {
        AdaptiveOptions {
            tolerance: Tolerance::new(rtol, atol),
            ..Default::default()
        }
    }

    /// Steps of exactly `dt`, without error control.
    pub fn fixed() -> Self {
        AdaptiveOptions {
            fixed_step: true,
            ..Default::default()
        }
    }
}

/// The memory of an adaptive method's step-size controller between steps: what a saved run
/// must keep to resume bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerState {
    /// The size of the next internal step \[s\] (`None` before the first: it is then chosen
    /// by Hairer's starting-step algorithm).
    pub next_step: Option<Real>,
    /// The error of the last accepted step, in units of the tolerance (the PI controller's
    /// memory; 1e-4 before the first).
    pub last_error: Real,
}

/// The PI controller's constants (Hairer's DOPRI5 and DOP853 codes).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pi {
    /// Exponent weight of the previous error (Lund stabilisation).
    pub beta: Real,
    /// What comes off the current error's exponent `1/(q + 1)` (for an estimate of order
    /// `q`) with it: `0.75 beta` in Hairer's DOPRI5, `0.2 beta` in his DOP853.
    pub shift: Real,
    /// Smallest and largest ratio of a step to the one before.
    pub shrink: Real,
    pub grow: Real,
}

/// The safety factor on the predicted step.
const SAFETY: Real = 0.9;
/// The controller's memory before the first accepted step.
const FIRST_ERROR: Real = 1e-4;

/// The step-size controller of one method.
#[derive(Debug, Clone, Copy)]
struct Controller {
    state: ControllerState,
    pi: Pi,
    /// `1 / (estimate order + 1)`.
    exponent: Real,
}

impl Controller {
    fn new(pi: Pi, estimate_order: u32) -> Self {
        Controller {
            state: ControllerState {
                next_step: None,
                last_error: FIRST_ERROR,
            },
            pi,
            exponent: 1.0 / (estimate_order as Real + 1.0),
        }
    }

    /// The step after an accepted step `h` of error `err`; not larger than `h` right after a
    /// rejection.
    fn accepted(&mut self, err: Real, h: Real, after_rejection: bool) -> Real {
        let fac11 = err.powf(self.exponent - self.pi.shift);
        let fac = if self.pi.beta == 0.0 {
            fac11
        } else {
            fac11 / self.state.last_error.powf(self.pi.beta)
        };
        let ratio = (SAFETY / fac).clamp(self.pi.shrink, self.pi.grow);
        self.state.last_error = err.max(FIRST_ERROR);
        let next = h * ratio;
        if after_rejection { next.min(h) } else { next }
    }

    /// The step to retry after a rejected step `h` of error `err` (> 1).
    fn rejected(&self, err: Real, h: Real) -> Real {
        let fac11 = err.powf(self.exponent - self.pi.shift);
        h * (SAFETY / fac11).max(self.pi.shrink)
    }
}

/// What an adaptive method provides to the shared driver: attempts of an internal step from
/// the current state, its error, and its dense output.
pub(crate) trait Scheme: std::fmt::Debug + Send + Sync {
    /// The method's name.
    fn name(&self) -> &'static str;
    /// Order of the solution (for the starting step).
    fn order(&self) -> u32;
    /// Order of the error estimate (for the controller's exponent).
    fn estimate_order(&self) -> u32;
    /// The controller's constants.
    fn pi(&self) -> Pi;
    /// Sizes the buffers for `scene`.
    fn prepare(&mut self, scene: &Scene);
    /// Forgets the derivative at the current state (the state was changed).
    fn forget(&mut self);
    /// Makes the derivative at `cur` known (evaluated unless kept from the last step).
    fn start(&mut self, scene: &Scene, cur: &State, stats: &mut StepStats)
    -> Result<(), StepError>;
    /// One attempt of a step `h` from `cur` (after [`Scheme::start`]) into `next` (time
    /// and arrays set), returning its error in units of the tolerance.
    fn attempt(
        &mut self,
        scene: &Scene,
        cur: &State,
        next: &mut State,
        h: Real,
        tolerance: &Tolerance,
        stats: &mut StepStats,
    ) -> Result<Real, StepError>;
    /// After the attempt into `next` was accepted: its end derivative becomes the start of
    /// the next step.
    fn accepted(
        &mut self,
        scene: &Scene,
        next: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError>;
    /// Makes the dense output of the last attempt `cur -> next` ready (extra stages, where
    /// it needs them).
    fn dense(
        &mut self,
        scene: &Scene,
        cur: &State,
        next: &State,
        stats: &mut StepStats,
    ) -> Result<(), StepError>;
    /// The last attempt's step \[s\].
    fn last_step(&self) -> Real;
    /// Position and velocity of particle `i` at fraction `s` of the last attempt from `cur`.
    fn at(&self, cur: &State, i: usize, s: Real) -> (Vec3, Vec3);
}

/// An adaptive method: its options, controller, scheme, and the states it steps between.
#[derive(Debug)]
pub(crate) struct Driver<S> {
    pub options: AdaptiveOptions,
    controller: Controller,
    scheme: S,
    prepared: Prepared,
    cur: State,
    next: State,
    /// The stamp of the state the last step wrote, whose derivative the scheme still knows.
    stamp: u64,
    /// The last step's dense output is ready ([`Driver::interpolate`]).
    dense_ready: bool,
    /// The particles whose swept segment hits a collider in the current step.
    #[cfg(feature = "collision")]
    found: Vec<(usize, usize, Real)>,
    /// Scratch for the starting step.
    x1: Vec<Vec3>,
    v1: Vec<Vec3>,
    a0: Vec<Vec3>,
    a1: Vec<Vec3>,
}

impl<S: Scheme> Driver<S> {
    pub fn new(options: AdaptiveOptions, scheme: S) -> Self {
        Driver {
            options,
            controller: Controller::new(scheme.pi(), scheme.estimate_order()),
            scheme,
            prepared: Prepared::default(),
            cur: State::new(0.0, Vec::new(), Vec::new()),
            next: State::new(0.0, Vec::new(), Vec::new()),
            stamp: 0,
            dense_ready: false,
            #[cfg(feature = "collision")]
            found: Vec::new(),
            x1: Vec::new(),
            v1: Vec::new(),
            a0: Vec::new(),
            a1: Vec::new(),
        }
    }

    pub fn name(&self) -> &'static str {
        self.scheme.name()
    }

    #[cfg(feature = "implicit")]
    pub fn scheme(&self) -> &S {
        &self.scheme
    }

    pub fn prepare(&mut self, scene: &Scene) {
        if self.prepared.prepare(scene) {
            self.scheme.prepare(scene);
            self.scheme.forget();
            let n = scene.particle_count();
            for buffer in [&mut self.x1, &mut self.v1, &mut self.a0, &mut self.a1] {
                *buffer = vec![Vec3::zeros(); n];
            }
            self.stamp = 0;
        }
    }

    pub fn controller(&self) -> ControllerState {
        self.controller.state
    }

    pub fn set_controller(&mut self, state: ControllerState) {
        self.controller.state = state;
    }

    /// [`Integrator::step`](crate::Integrator::step): on error, the controller is as before.
    pub fn step(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        let t_end = state.time() + dt;
        self.guarded(scene, state, dt, |d, stats, mut h| {
            let mut attempts = 0;
            while !d.one_step(scene, t_end, &mut h, &mut attempts, None, stats)? {}
            d.finish(state, out, Some(dt));
            Ok(h)
        })
    }

    /// [`Integrator::step_free`](crate::Integrator::step_free): one accepted step toward
    /// `t_end`; its dense output is made ready when `sample` falls inside it.
    pub fn step_free(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        t_end: Real,
        sample: Option<Real>,
    ) -> Result<StepStats, StepError> {
        let dt = t_end - state.time();
        self.guarded(scene, state, dt, |d, stats, mut h| {
            let mut attempts = 0;
            d.one_step(scene, t_end, &mut h, &mut attempts, sample, stats)?;
            d.finish(state, out, None);
            Ok(h)
        })
    }

    /// The state at time `t` inside the last [`Driver::step_free`] (whose `sample` was at or
    /// before `t`), by dense output, into `out`.
    pub fn interpolate(&self, t: Real, out: &mut State) -> Result<(), StepError> {
        // After the step, `next` holds its start and `cur` its end.
        let (start, end) = (&self.next, &self.cur);
        let h = self.scheme.last_step();
        let s = (t - start.time()) / h;
        if !(self.dense_ready && (0.0..=1.0).contains(&s) && t <= end.time()) {
            return Err(StepError::InvalidRun {
                parameter: "interpolate: a time outside the last step",
                value: t,
            });
        }
        out.clone_from(end);
        out.set_time(t);
        if t < end.time() {
            let (xo, vo) = out.parts_mut();
            for i in 0..xo.len() {
                (xo[i], vo[i]) = self.scheme.at(start, i, s);
            }
        }
        Ok(())
    }

    /// Checks the arguments, runs `body` from `state` with the step size to try, and keeps
    /// the step size it returns; on error the controller and the scheme are as before.
    fn guarded(
        &mut self,
        scene: &Scene,
        state: &State,
        dt: Real,
        body: impl FnOnce(&mut Self, &mut StepStats, Real) -> Result<Real, StepError>,
    ) -> Result<StepStats, StepError> {
        check_step(scene, state, dt)?;
        self.options.tolerance.check()?;
        if self.options.max_steps == 0 {
            return Err(StepError::InvalidRun {
                parameter: "max_steps",
                value: 0.0,
            });
        }
        self.prepare(scene);
        let saved = self.controller.state;
        let mut stats = StepStats {
            steps: 1,
            converged: true,
            ..Default::default()
        };
        self.dense_ready = false;
        let result = self
            .begin(scene, state, dt, &mut stats)
            .and_then(|h| body(self, &mut stats, h));
        match result {
            Ok(h) => {
                if !self.options.fixed_step {
                    self.controller.state.next_step = Some(h);
                }
                Ok(stats)
            }
            Err(e) => {
                self.controller.state = saved;
                self.scheme.forget();
                self.stamp = 0;
                self.dense_ready = false;
                Err(e)
            }
        }
    }

    /// Starts from `state`: its derivative, and the step size to try first.
    fn begin(
        &mut self,
        scene: &Scene,
        state: &State,
        dt: Real,
        stats: &mut StepStats,
    ) -> Result<Real, StepError> {
        if state.stamp == 0 || state.stamp != self.stamp {
            self.scheme.forget();
            self.cur.clone_from(state);
            self.next.clone_from(state);
        } else {
            // The state this method wrote last: `cur` holds it already.
            self.cur.set_step(state.step());
        }
        match (self.options.fixed_step, self.controller.state.next_step) {
            (true, _) => Ok(dt),
            (false, Some(h)) => Ok(h),
            (false, None) => self.starting_step(scene, dt, state.step() + 1, stats),
        }
    }

    /// Writes the current state into `out` as the successor of `state`: at `state`'s time
    /// plus `dt` when given (exactly), else at the current time.
    fn finish(&mut self, state: &State, out: &mut State, dt: Option<Real>) {
        out.advance_from(state, dt.unwrap_or(self.cur.time() - state.time()));
        if dt.is_none() {
            out.set_time(self.cur.time());
        }
        let (xo, vo) = out.parts_mut();
        xo.copy_from_slice(self.cur.positions());
        vo.copy_from_slice(self.cur.velocities());
        out.stamp = next_stamp();
        self.stamp = out.stamp;
    }

    /// One accepted internal step from `cur` (swapped into `cur`; `next` then holds its
    /// start), trying `h` first and leaving the next step to try in it, not past `t_end`;
    /// true when it reached `t_end`. `attempts` counts against `max_steps`.
    #[allow(clippy::too_many_arguments)]
    fn one_step(
        &mut self,
        scene: &Scene,
        t_end: Real,
        h: &mut Real,
        attempts: &mut u64,
        sample: Option<Real>,
        stats: &mut StepStats,
    ) -> Result<bool, StepError> {
        let tolerance = self.options.tolerance;
        let step = self.cur.step() + 1;
        self.scheme.start(scene, &self.cur, stats)?;
        let mut after_rejection = false;
        loop {
            if !crate::interrupt::keep_going() {
                return Err(StepError::Interrupted { steps: step - 1 });
            }
            if *attempts == self.options.max_steps {
                return Err(StepError::TooManyAdaptiveSteps {
                    step,
                    time: self.cur.time(),
                    steps: *attempts,
                });
            }
            *attempts += 1;
            let t = self.cur.time();
            let remaining = t_end - t;
            // The last step lands on t_end; one a rounding short of it stretches to it.
            let last = *h >= remaining * (1.0 - 1e-12);
            let hh = if last { remaining } else { *h };
            let err =
                self.scheme
                    .attempt(scene, &self.cur, &mut self.next, hh, &tolerance, stats)?;
            if !(self.options.fixed_step || err <= 1.0) {
                stats.rejected_steps += 1;
                after_rejection = true;
                *h = self.controller.rejected(err, hh);
                if !(*h > 4.0 * Real::EPSILON * t.abs() && t + *h > t) {
                    return Err(StepError::StepSizeTooSmall {
                        step,
                        time: t,
                        size: *h,
                    });
                }
                continue;
            }
            stats.accepted_steps += 1;
            stats.local_error = Some(stats.local_error.map_or(err, |e| e.max(err)));
            if !self.options.fixed_step {
                let proposal = self.controller.accepted(err, hh, after_rejection);
                // A step shortened to land on the end keeps the longer proposal.
                *h = if last { proposal.max(*h) } else { proposal };
            }
            self.next.set_time(if last { t_end } else { t + hh });
            check_finite(&self.next).map_err(|e| with_step(e, step))?;
            if sample.is_some_and(|s| s <= self.next.time()) {
                self.scheme.dense(scene, &self.cur, &self.next, stats)?;
                self.dense_ready = true;
            }
            let (cut, touched) = self.collide(scene, stats)?;
            if cut || touched {
                check_finite(&self.next).map_err(|e| with_step(e, step))?;
                self.scheme.forget();
            } else {
                self.scheme.accepted(scene, &self.next, stats)?;
            }
            std::mem::swap(&mut self.cur, &mut self.next);
            return Ok(last && !cut);
        }
    }

    /// The collisions of the accepted attempt `cur -> next`: the step cut at the first
    /// event (then `next` is the interpolated state there), and the contact response.
    /// Returns (cut, touched).
    #[cfg(feature = "collision")]
    fn collide(&mut self, scene: &Scene, stats: &mut StepStats) -> Result<(bool, bool), StepError> {
        let pass = &self.prepared.collisions;
        if pass.is_empty() {
            return Ok((false, false));
        }
        let t0 = self.cur.time();
        let end = self.next.time() - t0;
        crate::contact::crossings(
            pass,
            scene,
            &self.cur,
            &self.next,
            end,
            stats,
            &mut self.found,
        );
        let mut cut = None;
        if !self.found.is_empty() {
            self.scheme.dense(scene, &self.cur, &self.next, stats)?;
            self.dense_ready = true;
            let (scheme, cur) = (&self.scheme, &self.cur);
            let path = |i: usize, s: Real| scheme.at(cur, i, s).0;
            let event = crate::contact::first_touch(pass, scene, cur, end, &self.found, &path);
            if let Some((s, i, c)) = event {
                let (xo, vo) = self.next.parts_mut();
                for k in 0..xo.len() {
                    (xo[k], vo[k]) = scheme.at(cur, k, s);
                }
                // The event's particle responds where it touches; the others, if any hit in
                // the same step, in the contact pass below.
                let t = t0 + s * end;
                crate::contact::respond_at(pass, scene, (i, c), (&mut xo[i], &mut vo[i]), t, stats);
                self.next.set_time(t);
                cut = Some(s);
            }
        }
        let dt = self.next.time() - t0;
        let touched = crate::contact::resolve(pass, scene, &self.cur, &mut self.next, dt, stats);
        Ok((cut.is_some(), touched))
    }

    #[cfg(not(feature = "collision"))]
    fn collide(
        &mut self,
        _scene: &Scene,
        _stats: &mut StepStats,
    ) -> Result<(bool, bool), StepError> {
        Ok((false, false))
    }

    /// Hairer's starting step (Hairer, Nørsett and Wanner I, II.4), at most `dt`: from the
    /// sizes of the state and its derivative, and the derivative's change over a trial
    /// Euler step.
    fn starting_step(
        &mut self,
        scene: &Scene,
        dt: Real,
        step: u64,
        stats: &mut StepStats,
    ) -> Result<Real, StepError> {
        let tol = self.options.tolerance;
        let w = scene.inverse_masses();
        let (x0, v0, t0) = (self.cur.positions(), self.cur.velocities(), self.cur.time());
        accelerations(scene, (t0, x0, v0), &mut self.a0, step, stats)?;
        let a0 = &self.a0;
        let (d0, d1) = Rms::of(|norms| {
            for i in (0..x0.len()).filter(|&i| w[i] > 0.0) {
                for c in 0..3 {
                    let (sx, sv) = (
                        tol.scale(x0[i][c], 0.0, false),
                        tol.scale(v0[i][c], 0.0, true),
                    );
                    norms.add(
                        &[x0[i][c] / sx, v0[i][c] / sv],
                        &[v0[i][c] / sx, a0[i][c] / sv],
                    );
                }
            }
        });
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
        .min(dt);
        for i in 0..x0.len() {
            self.x1[i] = x0[i] + v0[i] * h0;
            self.v1[i] = v0[i] + a0[i] * h0;
        }
        let (x1, v1) = (&self.x1, &self.v1);
        accelerations(scene, (t0 + h0, x1, v1), &mut self.a1, step, stats)?;
        let (v1, a1) = (&self.v1, &self.a1);
        let d2 = Rms::of(|change| {
            for i in (0..x0.len()).filter(|&i| w[i] > 0.0) {
                for c in 0..3 {
                    let (sx, sv) = (
                        tol.scale(x0[i][c], 0.0, false),
                        tol.scale(v0[i][c], 0.0, true),
                    );
                    let dx = (v1[i][c] - v0[i][c]) / sx;
                    let dv = (a1[i][c] - a0[i][c]) / sv;
                    change.add(&[dx, dv], &[0.0, 0.0]);
                }
            }
        })
        .0 / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(1.0 / (self.scheme.order() as Real + 1.0))
        };
        let h = (100.0 * h0).min(h1).min(dt);
        if h.is_finite() && h > 0.0 {
            Ok(h)
        } else {
            Err(StepError::StepSizeTooSmall {
                step,
                time: t0,
                size: h,
            })
        }
    }
}

/// `f/m` at `(t, x, v)` into `a` (zero for pinned particles; the forces are evaluated into
/// it and scaled in place): one force evaluation, counted in `stats`; a failing user force
/// names step `step`.
pub(crate) fn accelerations(
    scene: &Scene,
    (t, x, v): (Real, &[Vec3], &[Vec3]),
    a: &mut [Vec3],
    step: u64,
    stats: &mut StepStats,
) -> Result<(), StepError> {
    forces::total(scene, t, x, v, a).map_err(|e| force_failure(step, e))?;
    stats.force_evaluations += 1;
    for (ai, &wi) in a.iter_mut().zip(scene.inverse_masses()) {
        *ai = accel(ai, wi);
    }
    Ok(())
}

/// Two RMS norms accumulated together, of values divided by `scale` (1 unless the squares
/// overflowed: see [`Rms::of`]).
struct Rms {
    a: Real,
    b: Real,
    n: usize,
    scale: Real,
    /// The largest magnitude added.
    largest: Real,
}

impl Rms {
    fn new(scale: Real) -> Self {
        Rms {
            a: 0.0,
            b: 0.0,
            n: 0,
            scale,
            largest: 0.0,
        }
    }
    /// The two norms of the values `fill` adds; where their squares overflow (values above
    /// about 1e154, a scene in units far from its tolerances), of the values divided by the
    /// largest, scaled back (otherwise the same bits: a division by 1 is exact).
    fn of(mut fill: impl FnMut(&mut Rms)) -> (Real, Real) {
        let mut plain = Rms::new(1.0);
        fill(&mut plain);
        let (a, b) = plain.finish();
        if (a.is_finite() && b.is_finite()) || !(plain.largest.is_finite() && plain.largest > 0.0) {
            return (a, b);
        }
        let mut scaled = Rms::new(plain.largest);
        fill(&mut scaled);
        scaled.finish()
    }
    fn add(&mut self, a: &[Real], b: &[Real]) {
        let scale = self.scale;
        for x in a.iter().chain(b) {
            self.largest = self.largest.max(x.abs());
        }
        self.a += a.iter().map(|x| (x / scale) * (x / scale)).sum::<Real>();
        self.b += b.iter().map(|x| (x / scale) * (x / scale)).sum::<Real>();
        self.n += a.len();
    }
    fn finish(&self) -> (Real, Real) {
        if self.n == 0 {
            return (0.0, 0.0);
        }
        let n = self.n as Real;
        (
            (self.a / n).sqrt() * self.scale,
            (self.b / n).sqrt() * self.scale,
        )
    }
}

/// The weighted RMS of an error `(ex, ev)` of the step `(x0, v0) -> (x1, v1)` over the free
/// particles, in units of the tolerance: the sum of squares and the count.
#[inline]
pub(crate) fn error_squares(
    tol: &Tolerance,
    (x0, v0): (&Vec3, &Vec3),
    (x1, v1): (&Vec3, &Vec3),
    (ex, ev): (&Vec3, &Vec3),
) -> Real {
    let mut sum = 0.0;
    for c in 0..3 {
        let sx = tol.scale(x0[c], x1[c], false);
        let sv = tol.scale(v0[c], v1[c], true);
        sum += (ex[c] / sx).powi(2) + (ev[c] / sv).powi(2);
    }
    sum
}

/// `e` with its step number set to `step` where it names one.
fn with_step(e: StepError, step: u64) -> StepError {
    match e {
        StepError::Diverged {
            particle, quantity, ..
        } => StepError::Diverged {
            step,
            particle,
            quantity,
        },
        e => e,
    }
}

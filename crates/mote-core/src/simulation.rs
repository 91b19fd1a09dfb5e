//! A scene, its current state and an integrator, stepped together.

use crate::diagnostics::{self, Energy};
use crate::error::StepError;
use crate::integrate::{ControllerState, Integrator};
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::stability;
use crate::state::State;
use crate::stats::StepStats;

/// What a simulation does with a step above the explicit integrator's stable step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StabilityCheck {
    /// Take the step.
    Ignore,
    /// Take the step, and say once on stderr that it is above the stable step.
    #[default]
    Warn,
    /// Take the step, and keep the warning (once) for [`Simulation::take_warning`], for a
    /// front end that reports warnings its own way (Python raises a `StabilityWarning`).
    Collect,
    /// Refuse it with [`StepError::UnstableStep`].
    Refuse,
}

/// The frames a [`Simulation::run`] recorded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Time of each frame \[s\].
    pub times: Vec<Real>,
    /// Positions \[m\], frame after frame (`times.len()` frames of N particles).
    pub positions: Vec<Vec3>,
    /// Velocities [m/s], laid out as `positions`.
    pub velocities: Vec<Vec3>,
    /// The energy of each frame.
    pub energies: Vec<Energy>,
    /// The statistics of every step of the run, added up.
    pub stats: StepStats,
}

/// A run a step of which failed: the frames it recorded before, and the step's error.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct FailedRun {
    /// The frames recorded before the failing step (none if the run was refused at once).
    pub trajectory: Trajectory,
    /// Why the step failed.
    pub error: StepError,
}

/// The most steps a run takes: 2^53, the largest count every step of which an `f64` time
/// can tell apart.
const MAX_STEPS: Real = 9_007_199_254_740_992.0;

/// How far from a whole number of steps `duration / dt` may be, relative to it: the rounding
/// of the division, with room (2.0 / 1e-3 is 1999.9999999999998).
const WHOLE_STEPS: Real = 1e-9;

/// The number of steps of `dt` (finite, > 0) in `duration` (finite, >= 0): refused when
/// it is not whole, or more than a run can count.
fn whole_steps(duration: Real, dt: Real) -> Result<u64, StepError> {
    // Finite and positive arguments: the ratio is a number (infinite past f64::MAX).
    let ratio = duration / dt;
    let steps = ratio.round();
    if steps > MAX_STEPS {
        return Err(StepError::TooManySteps { steps: ratio });
    }
    if (ratio - steps).abs() > WHOLE_STEPS * steps.max(1.0) {
        return Err(StepError::NotWholeSteps { duration, dt });
    }
    Ok(steps as u64)
}

impl Trajectory {
    /// Reserves room for `frames` frames of `particles` particles, or says how much memory
    /// they need.
    fn reserve(&mut self, particles: usize, frames: u64) -> Result<(), StepError> {
        let frames = usize::try_from(frames).unwrap_or(usize::MAX);
        let bytes = (frames as u128)
            * (2 * particles * std::mem::size_of::<Vec3>()
                + std::mem::size_of::<Real>()
                + std::mem::size_of::<Energy>()) as u128;
        let vectors = frames.checked_mul(particles);
        let fits = vectors.is_some_and(|v| {
            self.positions.try_reserve_exact(v).is_ok()
                && self.velocities.try_reserve_exact(v).is_ok()
                && self.times.try_reserve_exact(frames).is_ok()
                && self.energies.try_reserve_exact(frames).is_ok()
        });
        if fits {
            Ok(())
        } else {
            *self = Trajectory::default();
            Err(StepError::OutOfMemory { bytes })
        }
    }

    /// Appends the simulation's current state as a frame.
    fn record(&mut self, sim: &Simulation) {
        self.record_state(sim.scene(), sim.state());
    }

    /// Appends `state` of `scene` as a frame.
    fn record_state(&mut self, scene: &Scene, state: &State) {
        self.times.push(state.time());
        self.positions.extend_from_slice(state.positions());
        self.velocities.extend_from_slice(state.velocities());
        self.energies.push(diagnostics::energy(scene, state));
    }
}

/// A scene being simulated: owns the scene, the current state and the integrator.
///
/// A failed step leaves the state as it was before the step.
///
/// A scene of 10,000 particles or more whose springs join distant particle numbers (a mesh
/// in its mesher's order; more than 4,096 apart) is stepped under numbers of its own, along
/// its springs ([`Scene::renumbered`]), where that shortens them at least fourfold: the
/// explicit sweep is then several times faster. Everything read back or given is in the
/// scene's own numbers: [`Simulation::scene`], [`Simulation::state`],
/// [`Simulation::set_state`], trajectories and the particle an error names. The steps differ
/// from those under the scene's numbers only by rounding, since each particle's forces add up
/// in another order; scenes with user forces are never renumbered.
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
/// let stats = sim.advance(1.0 / 60.0, 60)?;
/// assert!(stats.converged);
/// assert!((sim.state().time() - 1.0).abs() < 1e-12);
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct Simulation {
    scene: Scene,
    stability: StabilityCheck,
    /// The scene's stable step for the integrator, once estimated.
    stable_dt: Option<Real>,
    warned: bool,
    /// The warning [`StabilityCheck::Collect`] kept, until taken.
    warning: Option<StepError>,
    energy_guard: Option<Real>,
    /// The threads steps run on, when set ([`Simulation::set_threads`]); otherwise rayon's
    /// global pool (`RAYON_NUM_THREADS`, or one thread per core).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    state: State,
    next: State,
    integrator: Box<dyn Integrator>,
    /// Where the steps run under numbers of their own: `scene`, `state` and `next` are in
    /// those, and this holds the user's.
    renumbering: Option<Box<Renumbering>>,
}

/// The user's view of a simulation stepped under numbers of its own.
#[derive(Debug)]
struct Renumbering {
    /// `order[new] = old`: the user's number of each particle of the stepped scene.
    order: Vec<usize>,
    /// `at[old] = new`: the stepped number of each of the user's particles.
    at: Vec<u32>,
    /// Whether a step was taken since `state` was last brought in step.
    dirty: bool,
    /// The scene as given.
    scene: Scene,
    /// The current state in the user's numbers, kept in step with the stepped one.
    state: State,
    /// A dense-output sample in the user's numbers, once one is taken.
    sample: Option<State>,
}

/// Particles from which a scene may be renumbered ([`Simulation`]).
const RENUMBER_FROM: usize = 10_000;
/// The largest distance between a spring's endpoint numbers above which a scene may be
/// renumbered: below, the sweep's ring of force slots (and the far ends it reads) stay in
/// the caches anyway.
const RENUMBER_SPAN: usize = 4096;

/// The largest distance between a spring's endpoint numbers.
fn span(scene: &Scene) -> usize {
    scene
        .links()
        .iter()
        .map(|l| l.a().abs_diff(l.b()))
        .max()
        .unwrap_or(0)
}

/// `scene` renumbered along its springs with its order, where that pays (see [`Simulation`]).
fn renumbering(scene: &Scene) -> Option<(Scene, Vec<usize>)> {
    if scene.particle_count() < RENUMBER_FROM || scene.force_count() > 0 {
        return None;
    }
    let before = span(scene);
    if before <= RENUMBER_SPAN {
        return None;
    }
    let (local, order) = scene.renumbered().ok()?;
    (4 * span(&local) <= before).then_some((local, order))
}

/// Particles per chunk of the copy into the user's numbers on threads: large enough to
/// keep the hand-over small against the random reads.
const GATHER_CHUNK: usize = 8192;

impl Renumbering {
    /// Copies `stepped` (in the stepped numbers) into `user` (in the user's): a gather,
    /// sequential writes and random reads, on rayon's threads for large scenes.
    fn to_user(at: &[u32], stepped: &State, user: &mut State) {
        use rayon::prelude::*;
        user.set_time(stepped.time());
        user.set_step(stepped.step());
        let (xs, vs) = (stepped.positions(), stepped.velocities());
        let (x, v) = user.parts_mut();
        let copy = |(at, (x, v)): (&[u32], (&mut [Vec3], &mut [Vec3]))| {
            for ((&k, x), v) in at.iter().zip(x).zip(v) {
                *x = xs[k as usize];
                *v = vs[k as usize];
            }
        };
        if at.len() >= 2 * GATHER_CHUNK && rayon::current_num_threads() > 1 {
            at.par_chunks(GATHER_CHUNK)
                .zip(
                    x.par_chunks_mut(GATHER_CHUNK)
                        .zip(v.par_chunks_mut(GATHER_CHUNK)),
                )
                .for_each(copy);
        } else {
            copy((at, (x, v)));
        }
    }

    /// Copies `user` (in the user's numbers) into `stepped` (in the stepped ones).
    fn to_stepped(order: &[usize], user: &State, stepped: &mut State) {
        stepped.set_time(user.time());
        stepped.set_step(user.step());
        let (x, v) = stepped.parts_mut();
        for (new, &old) in order.iter().enumerate() {
            x[new] = user.positions()[old];
            v[new] = user.velocities()[old];
        }
    }

    /// `error` with the particle it names in the user's numbers.
    fn user_error(&self, error: StepError) -> StepError {
        match error {
            StepError::Diverged {
                step,
                particle,
                quantity,
            } => StepError::Diverged {
                step,
                particle: self.order[particle],
                quantity,
            },
            other => other,
        }
    }
}

impl Simulation {
    /// A simulation of `scene` from its initial state; the integrator is prepared for the
    /// scene here (for implicit methods: sparsity pattern and symbolic factorisation).
    pub fn new(scene: Scene, integrator: impl Integrator + 'static) -> Self {
        Self::with_boxed(scene, Box::new(integrator))
    }

    /// As [`Simulation::new`], with an integrator chosen at run time.
    pub fn with_boxed(mut scene: Scene, mut integrator: Box<dyn Integrator>) -> Self {
        scene.order_springs();
        let renumbering = renumbering(&scene).map(|(mut local, order)| {
            local.order_springs();
            let mut at = vec![0; order.len()];
            for (new, &old) in order.iter().enumerate() {
                at[old] = new as u32;
            }
            Box::new(Renumbering {
                order,
                at,
                dirty: false,
                state: scene.initial_state(),
                sample: None,
                scene: std::mem::replace(&mut scene, local),
            })
        });
        integrator.prepare(&scene);
        let state = scene.initial_state();
        Simulation {
            renumbering,
            stability: StabilityCheck::default(),
            stable_dt: None,
            warned: false,
            warning: None,
            energy_guard: None,
            pool: None,
            next: state.clone(),
            state,
            scene,
            integrator,
        }
    }

    /// Takes one step of `dt` \[s\].
    pub fn step(&mut self, dt: Real) -> Result<StepStats, StepError> {
        let stats = self.step_unsynced(dt);
        self.sync();
        stats
    }

    /// Brings the state in the user's numbers in step with the stepped one, if a step was
    /// taken since it last was (a renumbered simulation; see [`Simulation`]). Every public
    /// method that steps ends with it.
    fn sync(&mut self) {
        let Some(r) = self.renumbering.as_mut().filter(|r| r.dirty) else {
            return;
        };
        let (at, state, user) = (&r.at, &self.state, &mut r.state);
        match pool(&self.pool, &self.scene) {
            Some(pool) => pool.install(|| Renumbering::to_user(at, state, user)),
            None => Renumbering::to_user(at, state, user),
        }
        r.dirty = false;
    }

    /// Appends the current state to `trajectory`, in the user's numbers.
    fn record_into(&mut self, trajectory: &mut Trajectory) {
        self.sync();
        trajectory.record(self);
    }

    /// [`Simulation::step`], leaving the state in the user's numbers behind.
    fn step_unsynced(&mut self, dt: Real) -> Result<StepStats, StepError> {
        if self.stability != StabilityCheck::Ignore && dt > self.stable_dt() {
            let stable_dt = self.stable_dt();
            let unstable = StepError::UnstableStep {
                dt,
                stable_dt,
                integrator: self.integrator.name(),
            };
            match self.stability {
                StabilityCheck::Refuse => return Err(unstable),
                StabilityCheck::Warn if !self.warned => {
                    eprintln!("mote warning: {unstable}");
                    self.warned = true;
                }
                StabilityCheck::Collect if !self.warned => {
                    self.warning = Some(unstable);
                    self.warned = true;
                }
                _ => {}
            }
        }
        let controller = self.integrator.controller();
        let (scene, state, next) = (&self.scene, &self.state, &mut self.next);
        let integrator = &mut self.integrator;
        let stats = match pool(&self.pool, scene) {
            Some(pool) => pool.install(|| integrator.step(scene, state, next, dt)),
            None => integrator.step(scene, state, next, dt),
        }
        .map_err(|e| self.user_error(e))?;
        self.commit(controller)?;
        Ok(stats)
    }

    /// `error` with the particle it names in the user's numbers.
    fn user_error(&self, error: StepError) -> StepError {
        match &self.renumbering {
            Some(r) => r.user_error(error),
            None => error,
        }
    }

    /// Makes the step just written into `next` the current state, unless the energy guard
    /// refuses it; then an adaptive integrator's controller goes back to `controller`, its
    /// memory before the step, so that the refused step leaves no trace.
    fn commit(&mut self, controller: Option<ControllerState>) -> Result<(), StepError> {
        let refused = self.refusal();
        if let Some(error) = refused {
            if let Some(c) = controller {
                self.integrator.set_controller(c);
            }
            return Err(error);
        }
        std::mem::swap(&mut self.state, &mut self.next);
        if let Some(r) = &mut self.renumbering {
            r.dirty = true;
        }
        Ok(())
    }

    /// The energy guard's refusal of the step written into `next`, if it refuses it.
    fn refusal(&self) -> Option<StepError> {
        if let Some(factor) = self.energy_guard {
            let before = diagnostics::energy(&self.scene, &self.state).scale();
            let after = diagnostics::energy(&self.scene, &self.next).scale();
            if before > 0.0 && after > factor * before {
                return Some(StepError::EnergyGrowth {
                    step: self.next.step(),
                    ratio: after / before,
                    factor,
                });
            }
        }
        None
    }

    /// The largest stable step of the integrator for the scene (estimated once, see
    /// [`stability::stable_dt`]); infinite for implicit integrators.
    pub fn stable_dt(&mut self) -> Real {
        if self.stable_dt.is_none() {
            self.stable_dt = Some(stability::stable_dt(&self.scene, self.integrator.as_ref()));
        }
        self.stable_dt.unwrap_or(Real::INFINITY)
    }

    /// The warning a step above the stable step left under [`StabilityCheck::Collect`] (a
    /// [`StepError::UnstableStep`]), once.
    pub fn take_warning(&mut self) -> Option<StepError> {
        self.warning.take()
    }

    /// What a step above [`Simulation::stable_dt`] does (default: warn once on stderr).
    pub fn set_stability_check(&mut self, check: StabilityCheck) {
        self.stability = check;
        self.warned = false;
    }

    /// Stops a step with [`StepError::EnergyGrowth`] when the energy's scale
    /// ([`Energy::scale`]: kinetic + spring + |gravitational|, which a fall or a swing keeps
    /// and a blow-up multiplies) grows by more than `factor` (> 1) in it; `None` turns the
    /// guard off (the default). Not checked from a state of zero energy.
    pub fn set_energy_guard(&mut self, factor: Option<Real>) {
        self.energy_guard = factor;
    }

    /// Runs the steps on `threads` threads of their own (`None`: rayon's global pool, sized
    /// by `RAYON_NUM_THREADS` or the cores). The results are the same, bit for bit, for any
    /// number of threads; scenes of fewer than 20,000 particles step on one thread anyway, the
    /// calling one. At most [`Simulation::MAX_THREADS`]: more threads than cores only slow a
    /// step, and a pool of a hundred thousand would take minutes to start.
    /// [`StepError::InvalidRun`] for 0 or more, the pool left as it was.
    ///
    /// ```
    /// use mote_core::{Simulation, SymplecticEuler, problems};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let mut one = Simulation::new(problems::cloth(150, 1e3)?, SymplecticEuler::new());
    /// let mut two = Simulation::new(problems::cloth(150, 1e3)?, SymplecticEuler::new());
    /// one.set_threads(Some(1))?;
    /// two.set_threads(Some(2))?;
    /// one.advance(1e-5, 3)?;
    /// two.advance(1e-5, 3)?;
    /// assert_eq!(one.state().positions(), two.state().positions());
    /// # Ok(()) }
    /// ```
    pub fn set_threads(&mut self, threads: Option<usize>) -> Result<(), StepError> {
        self.pool = match threads {
            None => None,
            Some(n) if n == 0 || n > Self::MAX_THREADS => {
                return Err(StepError::InvalidRun {
                    parameter: "threads",
                    value: n as Real,
                });
            }
            Some(n) => Some(std::sync::Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|_| StepError::InvalidRun {
                        parameter: "threads",
                        value: n as Real,
                    })?,
            )),
        };
        Ok(())
    }

    /// The most threads [`Simulation::set_threads`] takes.
    pub const MAX_THREADS: usize = 1024;

    /// The threads steps run on: the number set, or the global pool's.
    pub fn threads(&self) -> usize {
        self.pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads())
    }

    /// Takes `steps` steps of `dt` \[s\] and returns their statistics added up. On error the
    /// state is the one before the failing step.
    pub fn advance(&mut self, dt: Real, steps: u64) -> Result<StepStats, StepError> {
        // No step taken is no step unconverged.
        let mut total = StepStats {
            converged: true,
            ..Default::default()
        };
        let mut failed = None;
        for _ in 0..steps {
            match self.step_unsynced(dt) {
                Ok(stats) => total += stats,
                Err(error) => {
                    failed = Some(error);
                    break;
                }
            }
        }
        self.sync();
        failed.map_or(Ok(total), Err)
    }

    /// Runs for `duration` \[s\], a whole number of steps of `dt` \[s\], recording the state
    /// every `record_every` steps, and the state it starts from, into a [`Trajectory`]. The
    /// frames are reserved first: a run they cannot fit in memory is refused with
    /// [`StepError::OutOfMemory`] before any step. On error the state is the one before the
    /// failing step.
    ///
    /// ```
    /// use mote_core::{Particle, Scene, Simulation, SymplecticEuler, Vec3};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let mut scene = Scene::new();
    /// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
    /// scene.add_particle(Particle::new(Vec3::zeros()))?;
    /// let mut sim = Simulation::new(scene, SymplecticEuler::new());
    /// let trajectory = sim.run(1.0, 0.01, 10)?;
    /// assert_eq!(trajectory.times.len(), 11); // t = 0, 0.1, ..., 1
    /// assert_eq!(trajectory.stats.steps, 100);
    /// # Ok(()) }
    /// ```
    pub fn run(
        &mut self,
        duration: Real,
        dt: Real,
        record_every: u64,
    ) -> Result<Trajectory, StepError> {
        self.run_while(duration, dt, record_every, || true)
            .map_err(|failed| failed.error)
    }

    /// [`Simulation::run`], asking `keep_going` before each step: when it says no, the run
    /// stops there and returns the frames recorded so far (a caller that stops it knows it
    /// did: Python's `run` stops this way on Ctrl-C). A step that fails ends the run with a
    /// [`FailedRun`], which keeps those frames too; the state is the one before the failing
    /// step.
    ///
    /// ```
    /// use mote_core::{Particle, Scene, Simulation, SymplecticEuler, Vec3};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let mut scene = Scene::new();
    /// scene.add_particle(Particle::new(Vec3::zeros()).with_velocity(Vec3::x()))?;
    /// let mut sim = Simulation::new(scene, SymplecticEuler::new());
    /// let mut budget = 30;
    /// let trajectory = sim.run_while(1.0, 0.01, 10, || { budget -= 1; budget >= 0 })?;
    /// assert_eq!(trajectory.stats.steps, 30); // stopped after 30 of 100 steps
    /// assert_eq!(trajectory.times.len(), 4); // t = 0, 0.1, 0.2, 0.3
    /// # Ok(()) }
    /// ```
    pub fn run_while(
        &mut self,
        duration: Real,
        dt: Real,
        record_every: u64,
        keep_going: impl FnMut() -> bool,
    ) -> Result<Trajectory, Box<FailedRun>> {
        let run = self.run_while_unsynced(duration, dt, record_every, keep_going);
        self.sync();
        run
    }

    /// [`Simulation::run_while`], leaving the state in the user's numbers behind.
    fn run_while_unsynced(
        &mut self,
        duration: Real,
        dt: Real,
        record_every: u64,
        mut keep_going: impl FnMut() -> bool,
    ) -> Result<Trajectory, Box<FailedRun>> {
        let failed = |error| {
            Box::new(FailedRun {
                trajectory: Trajectory::default(),
                error,
            })
        };
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(failed(StepError::InvalidRun {
                parameter: "duration",
                value: duration,
            }));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(failed(StepError::InvalidTimeStep { dt }));
        }
        if record_every == 0 {
            return Err(failed(StepError::InvalidRun {
                parameter: "record_every",
                value: 0.0,
            }));
        }
        let steps = whole_steps(duration, dt).map_err(failed)?;
        let mut trajectory = Trajectory::default();
        trajectory
            .reserve(self.state.particle_count(), steps / record_every + 1)
            .map_err(failed)?;
        self.record_into(&mut trajectory);
        for k in 1..=steps {
            if !keep_going() {
                break;
            }
            match self.step_unsynced(dt) {
                Ok(stats) => trajectory.stats += stats,
                Err(error) => return Err(Box::new(FailedRun { trajectory, error })),
            }
            if k % record_every == 0 {
                self.record_into(&mut trajectory);
            }
        }
        Ok(trajectory)
    }

    /// Runs for `duration` \[s\] and records the state at each of `times` \[s\] (absolute,
    /// increasing, inside `[t, t + duration]` from the current time `t`), into a
    /// [`Trajectory`]; `keep_going` is asked before each step (as in
    /// [`Simulation::run_while`]).
    ///
    /// An adaptive method ([`Integrator::is_adaptive`]) takes the steps its tolerance needs
    /// and records the samples by its dense output, without stepping to them (`dt` is not
    /// used; give `None`). A fixed-step method steps by `dt`, and every sample time must be a
    /// whole number of steps from the start, or the run is refused with
    /// [`StepError::InvalidSampleTime`] before any step. The trajectory's
    /// [`StepStats`] count the steps taken and rejected.
    ///
    /// ```
    /// use mote_core::{AdaptiveOptions, Particle, Scene, Simulation, Tsit5, Vec3};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let mut scene = Scene::new();
    /// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
    /// scene.add_particle(Particle::new(Vec3::zeros()))?;
    /// let mut sim = Simulation::new(scene, Tsit5::new(AdaptiveOptions::new(1e-9, 1e-12)));
    /// let times: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    /// let run = sim.run_sampled(1.0, None, &times, || true)?;
    /// assert_eq!(run.times, times);
    /// assert!((run.positions[50].y + 0.5 * 9.8 * 0.25).abs() < 1e-9);
    /// assert!(run.stats.accepted_steps < 10); // a parabola needs few steps
    /// # Ok(()) }
    /// ```
    pub fn run_sampled(
        &mut self,
        duration: Real,
        dt: Option<Real>,
        times: &[Real],
        keep_going: impl FnMut() -> bool,
    ) -> Result<Trajectory, Box<FailedRun>> {
        let run = self.run_sampled_unsynced(duration, dt, times, keep_going);
        self.sync();
        run
    }

    /// [`Simulation::run_sampled`], leaving the state in the user's numbers behind.
    fn run_sampled_unsynced(
        &mut self,
        duration: Real,
        dt: Option<Real>,
        times: &[Real],
        mut keep_going: impl FnMut() -> bool,
    ) -> Result<Trajectory, Box<FailedRun>> {
        let failed = |error| {
            Box::new(FailedRun {
                trajectory: Trajectory::default(),
                error,
            })
        };
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(failed(StepError::InvalidRun {
                parameter: "duration",
                value: duration,
            }));
        }
        let adaptive = self.integrator.is_adaptive();
        let step = match (adaptive, dt) {
            (true, _) => None,
            (false, Some(dt)) if dt.is_finite() && dt > 0.0 => Some(dt),
            (false, Some(dt)) => return Err(failed(StepError::InvalidTimeStep { dt })),
            (false, None) => {
                return Err(failed(StepError::InvalidRun {
                    parameter: "dt (a fixed-step method needs one)",
                    value: Real::NAN,
                }));
            }
        };
        let t0 = self.state.time();
        let t_end = t0 + duration;
        // Sample times as step counts for a fixed step, checked before any step.
        let mut counts = Vec::new();
        let mut last = Real::NEG_INFINITY;
        for (index, &time) in times.iter().enumerate() {
            let bad = StepError::InvalidSampleTime {
                index,
                time,
                dt: step,
            };
            let slack = WHOLE_STEPS * t_end.abs().max(duration);
            if !(time.is_finite() && time >= last && time >= t0 - slack && time <= t_end + slack) {
                return Err(failed(bad));
            }
            last = time;
            if let Some(dt) = step {
                let ratio = (time - t0) / dt;
                if (ratio - ratio.round()).abs() > WHOLE_STEPS * ratio.round().max(1.0) {
                    return Err(failed(bad));
                }
                counts.push(ratio.round() as u64);
            }
        }
        let steps = match step {
            Some(dt) => whole_steps(duration, dt).map_err(failed)?,
            None => 0,
        };
        let mut trajectory = Trajectory::default();
        trajectory
            .reserve(self.state.particle_count(), times.len() as u64)
            .map_err(failed)?;
        let Some(dt) = step else {
            return self.run_dense(t_end, times, trajectory, &mut keep_going);
        };
        let mut next = counts.iter().peekable();
        while next.next_if_eq(&&0).is_some() {
            self.record_into(&mut trajectory);
        }
        for k in 1..=steps {
            if !keep_going() {
                break;
            }
            match self.step_unsynced(dt) {
                Ok(stats) => trajectory.stats += stats,
                Err(error) => return Err(Box::new(FailedRun { trajectory, error })),
            }
            while next.next_if_eq(&&k).is_some() {
                self.record_into(&mut trajectory);
            }
        }
        Ok(trajectory)
    }

    /// [`Simulation::run_sampled`] for an adaptive method: free steps to `t_end`, each sample
    /// interpolated in the step that contains it.
    fn run_dense(
        &mut self,
        t_end: Real,
        times: &[Real],
        mut trajectory: Trajectory,
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<Trajectory, Box<FailedRun>> {
        let mut pending = times.iter().copied().peekable();
        while pending.next_if(|&t| t <= self.state.time()).is_some() {
            self.record_into(&mut trajectory);
        }
        let mut sample = self.state.clone();
        while self.state.time() < t_end {
            if !keep_going() {
                break;
            }
            let controller = self.integrator.controller();
            let (scene, state, next) = (&self.scene, &self.state, &mut self.next);
            let integrator = &mut self.integrator;
            let at = pending.peek().copied();
            let result = match pool(&self.pool, scene) {
                Some(pool) => pool.install(|| integrator.step_free(scene, state, next, t_end, at)),
                None => integrator.step_free(scene, state, next, t_end, at),
            }
            .map_err(|e| self.user_error(e))
            .and_then(|stats| self.commit(controller).map(|()| stats));
            match result {
                Ok(stats) => trajectory.stats += stats,
                Err(error) => return Err(Box::new(FailedRun { trajectory, error })),
            }
            while let Some(t) = pending.next_if(|&t| t <= self.state.time()) {
                if t == self.state.time() {
                    self.record_into(&mut trajectory);
                    continue;
                }
                if let Err(error) = self.integrator.interpolate(t, &mut sample) {
                    let error = self.user_error(error);
                    return Err(Box::new(FailedRun { trajectory, error }));
                }
                match &mut self.renumbering {
                    Some(r) => {
                        let user = r.sample.get_or_insert_with(|| r.state.clone());
                        Renumbering::to_user(&r.at, &sample, user);
                        trajectory.record_state(&r.scene, user);
                    }
                    None => trajectory.record_state(&self.scene, &sample),
                }
            }
        }
        // Times a rounding past the end.
        while pending.next().is_some() {
            self.record_into(&mut trajectory);
        }
        Ok(trajectory)
    }

    /// The scene, as given.
    pub fn scene(&self) -> &Scene {
        self.renumbering.as_ref().map_or(&self.scene, |r| &r.scene)
    }

    /// The current state.
    pub fn state(&self) -> &State {
        self.renumbering.as_ref().map_or(&self.state, |r| &r.state)
    }

    /// Replaces the current state (e.g. to resume from a checkpoint); refuses a state that
    /// does not fit the scene or has a non-finite time, position or velocity.
    pub fn set_state(&mut self, state: State) -> Result<(), StepError> {
        self.scene.check_state(&state)?;
        if !state.time().is_finite() {
            return Err(StepError::InvalidTime { time: state.time() });
        }
        if let Some((particle, quantity)) = state.first_non_finite() {
            return Err(StepError::InvalidState { particle, quantity });
        }
        match &mut self.renumbering {
            Some(r) => {
                Renumbering::to_stepped(&r.order, &state, &mut self.state);
                r.state = state;
                r.dirty = false;
            }
            None => self.state = state,
        }
        Ok(())
    }

    /// The step-size controller's memory of an adaptive integrator (`None` for a fixed-step
    /// one): with the state, what a saved run needs to resume bit for bit.
    ///
    /// ```
    /// use mote_core::{Simulation, Tsit5, problems};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let make = || Simulation::new(problems::chain(5, 1e3, 0.1, 0.01, 0.1).unwrap(), Tsit5::default());
    /// let (mut whole, mut first) = (make(), make());
    /// whole.advance(0.01, 4)?;
    /// first.advance(0.01, 2)?;
    /// let mut resumed = make();
    /// resumed.set_state(first.state().clone())?;
    /// resumed.set_controller(first.controller().unwrap());
    /// resumed.advance(0.01, 2)?;
    /// assert_eq!(resumed.state().positions(), whole.state().positions());
    /// # Ok(()) }
    /// ```
    pub fn controller(&self) -> Option<ControllerState> {
        self.integrator.controller()
    }

    /// Restores an adaptive integrator's controller memory (ignored by fixed-step ones).
    pub fn set_controller(&mut self, state: ControllerState) {
        self.integrator.set_controller(state);
    }

    /// The integrator.
    pub fn integrator(&self) -> &dyn Integrator {
        self.integrator.as_ref()
    }

    /// Energy of the current state.
    pub fn energy(&self) -> Energy {
        diagnostics::energy(self.scene(), self.state())
    }

    /// Linear momentum of the current state [kg m/s].
    pub fn momentum(&self) -> Vec3 {
        diagnostics::momentum(self.scene(), self.state())
    }
}

/// Particles from which a pass of a step may run on threads: the explicit sweep's and the
/// collision pass's thresholds.
#[cfg(feature = "collision")]
const THREADED_FROM: usize = if crate::integrate::SWEEP_MIN < crate::contact::PARALLEL_MIN {
    crate::integrate::SWEEP_MIN
} else {
    crate::contact::PARALLEL_MIN
};
#[cfg(not(feature = "collision"))]
const THREADED_FROM: usize = crate::integrate::SWEEP_MIN;

/// The pool a step of `scene` runs in: the one set ([`Simulation::set_threads`]) if the scene
/// is large enough for any pass to take threads, otherwise none, and the step runs on the
/// calling thread with the same result. Handing a step to a pool and back costs about 10 us
/// on this project's machine: twenty times a step of a two-particle oscillator.
fn pool<'a>(
    pool: &'a Option<std::sync::Arc<rayon::ThreadPool>>,
    scene: &Scene,
) -> Option<&'a rayon::ThreadPool> {
    pool.as_deref()
        .filter(|_| scene.particle_count() >= THREADED_FROM)
}

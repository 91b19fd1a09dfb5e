//! `mote.Simulation`, `mote.State`, `mote.StepStats` and `mote.Trajectory`.

use mote_core::{Energy, Real, Simulation, State, StepStats, Trajectory, Vec3};
use numpy::{PyArray1, PyArrayMethods};
use std::sync::{Mutex, MutexGuard, PoisonError, TryLockError};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::convert::{self, vectors_to_numpy};
use crate::errors;
use crate::integrators;
use crate::scene::PyScene;
use crate::signals::{self, SIGNAL_INTERVAL};

/// Particles from which a simulation is made on a thread of its own that Ctrl-C can abandon
/// ([`signals::abandonable`]): from where making it can take seconds (an implicit method's
/// symbolic factorisation, a renumbering; `Simulation` renumbers from 10,000 particles).
const ABANDONABLE_FROM: usize = 10_000;

/// The work of one or more steps: the engine's counters and timings [s].
#[pyclass(name = "StepStats", module = "mote", frozen)]
#[derive(Clone)]
pub struct PyStepStats {
    pub inner: StepStats,
}

macro_rules! counters {
    ($($name:ident: $doc:literal),* $(,)?) => {
        #[pymethods]
        impl PyStepStats {
            $(
                #[doc = $doc]
                #[getter]
                fn $name(&self) -> u64 {
                    self.inner.$name
                }
            )*

            /// Final Newton residual of the last step [m/s] (0 for explicit methods).
            #[getter]
            fn residual(&self) -> Real {
                self.inner.residual
            }

            /// The position error an implicit step left [m], where it was measured (the
            /// stopping rule measures it; `NewtonOptions(estimate_error=True)` asks for it
            /// after every step), else None: one projected Newton correction at the
            /// returned velocities, times dt.
            #[getter]
            fn error_estimate(&self) -> Option<Real> {
                self.inner.error_estimate
            }

            /// The largest error estimate of the internal steps an adaptive method accepted,
            /// in units of its tolerance (at most 1 under error control); None for
            /// fixed-step methods.
            #[getter]
            fn local_error(&self) -> Option<Real> {
                self.inner.local_error
            }

            /// Whether every Newton solve reached its tolerance.
            #[getter]
            fn converged(&self) -> bool {
                self.inner.converged
            }

            /// Time assembling Newton matrices [s].
            #[getter]
            fn assembly_time(&self) -> Real {
                self.inner.assembly_time.as_secs_f64()
            }

            /// Time in numeric factorisations [s].
            #[getter]
            fn factorization_time(&self) -> Real {
                self.inner.factorization_time.as_secs_f64()
            }

            /// Time in linear solves [s].
            #[getter]
            fn solve_time(&self) -> Real {
                self.inner.solve_time.as_secs_f64()
            }

            /// Time in the collision pass [s].
            #[getter]
            fn collision_time(&self) -> Real {
                self.inner.collision_time.as_secs_f64()
            }

            /// Every counter and timing by name.
            fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                $( d.set_item(stringify!($name), self.inner.$name)?; )*
                d.set_item("residual", self.inner.residual)?;
                d.set_item("converged", self.inner.converged)?;
                d.set_item("error_estimate", self.inner.error_estimate)?;
                d.set_item("local_error", self.inner.local_error)?;
                d.set_item("assembly_time", self.assembly_time())?;
                d.set_item("factorization_time", self.factorization_time())?;
                d.set_item("solve_time", self.solve_time())?;
                d.set_item("collision_time", self.collision_time())?;
                Ok(d)
            }

            fn __repr__(&self) -> String {
                let s = &self.inner;
                let mut parts = vec![format!("steps={}", s.steps)];
                $(
                    if stringify!($name) != "steps" && s.$name != 0 {
                        parts.push(format!("{}={}", stringify!($name), s.$name));
                    }
                )*
                if s.newton_iterations + s.simplified_iterations > 0 {
                    parts.push(format!("residual={:.3e}", s.residual));
                }
                parts.push(format!("converged={}", if s.converged { "True" } else { "False" }));
                format!("mote.StepStats({})", parts.join(", "))
            }
        }
    };
}

counters!(
    steps: "Steps counted.",
    accepted_steps: "Internal steps an adaptive method accepted (0 for fixed-step methods).",
    rejected_steps: "Internal steps an adaptive method rejected (error estimate above the tolerance) and retried smaller.",
    force_evaluations: "Evaluations of the total force.",
    jacobian_assemblies: "Assemblies of the Newton matrix.",
    factorizations: "Sparse Cholesky numeric factorisations.",
    projection_fallbacks: "Newton iterations whose exact matrix was indefinite (the PSD-projected one preconditioned truncated CG on it).",
    linear_iterations: "Conjugate-gradient iterations (of the CG solver, or of the truncated CG on an indefinite matrix).",
    newton_iterations: "Newton iterations (each an assembly and a factorisation).",
    simplified_iterations: "Simplified Newton iterations (a residual and a solve with a factor already made).",
    line_search_backtracks: "Line-search step halvings.",
    continuation_stages: "Softened problems an implicit step was solved through after Newton alone did not converge (continuation in stiffness).",
    error_estimates: "Measurements of the position error a Newton iterate leaves (each one assembly, factorisation and solve).",
    time_of_impact_queries: "Time-of-impact queries of the collision pass.",
    contacts: "Impacts a collider responded to.",
    collision_substeps: "Pieces of motion after a hit.",
    push_outs: "Particles projected out of a collider.",
);

/// A snapshot of a simulation: time [s], step count, positions (N, 3) [m], velocities
/// (N, 3) [m/s] (copies).
#[pyclass(name = "State", module = "mote", frozen)]
pub struct PyState {
    #[pyo3(get)]
    time: Real,
    #[pyo3(get)]
    step: u64,
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
}

#[pymethods]
impl PyState {
    #[new]
    #[pyo3(signature = (time, positions, velocities, step = 0))]
    fn new(
        time: Real,
        positions: &Bound<'_, PyAny>,
        velocities: &Bound<'_, PyAny>,
        step: u64,
    ) -> PyResult<Self> {
        let positions = convert::vectors(positions, "positions")?;
        let velocities = convert::vectors(velocities, "velocities")?;
        if positions.len() != velocities.len() {
            return Err(convert::input(format!(
                "velocities: {} rows for {} positions",
                velocities.len(),
                positions.len()
            )));
        }
        Ok(PyState {
            time,
            step,
            positions,
            velocities,
        })
    }

    /// Positions (N, 3) [m] (a copy).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, &self.positions)
    }

    /// Velocities (N, 3) [m/s] (a copy).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, &self.velocities)
    }

    fn __repr__(&self) -> String {
        format!(
            "mote.State(time={}, step={}, {} particles)",
            self.time,
            self.step,
            self.positions.len()
        )
    }

    fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let kwargs = PyDict::new(py);
        kwargs.set_item("step", self.step)?;
        let args = (self.time, self.positions(py)?, self.velocities(py)?);
        (args, kwargs).into_pyobject(py)
    }
}

impl PyState {
    fn from_core(s: &State) -> Self {
        PyState {
            time: s.time(),
            step: s.step(),
            positions: s.positions().to_vec(),
            velocities: s.velocities().to_vec(),
        }
    }

    fn to_core(&self) -> State {
        let mut s = State::new(self.time, self.positions.clone(), self.velocities.clone());
        s.set_step(self.step);
        s
    }
}

/// The mechanical energy of a state [J], by kind (Rust's `Energy`): `kinetic`,
/// `gravitational` (free particles only) and `spring`; `total()` and `scale()`.
#[pyclass(name = "Energy", module = "mote", frozen)]
#[derive(Clone, Copy)]
pub struct PyEnergy(pub Energy);

#[pymethods]
impl PyEnergy {
    /// `sum 1/2 m |v|^2` [J].
    #[getter]
    fn kinetic(&self) -> Real {
        self.0.kinetic
    }
    /// `-sum m g . x` [J].
    #[getter]
    fn gravitational(&self) -> Real {
        self.0.gravitational
    }
    /// `sum k/(2l) (|d| - l)^2` [J].
    #[getter]
    fn spring(&self) -> Real {
        self.0.spring
    }
    /// Kinetic + gravitational + spring [J].
    fn total(&self) -> Real {
        self.0.total()
    }
    /// Kinetic + spring + |gravitational| [J]: the size of the energy.
    fn scale(&self) -> Real {
        self.0.scale()
    }
    fn __repr__(&self) -> String {
        format!(
            "mote.Energy(kinetic={:e}, gravitational={:e}, spring={:e})",
            self.0.kinetic, self.0.gravitational, self.0.spring
        )
    }
}

/// Frames recorded by `Simulation.run`: times (F,), positions and velocities (F, N, 3),
/// total energies (F,) [J], and the StepStats of the run.
#[pyclass(name = "Trajectory", module = "mote", frozen)]
pub struct PyTrajectory {
    #[pyo3(get)]
    times: Py<PyAny>,
    #[pyo3(get)]
    positions: Py<PyAny>,
    #[pyo3(get)]
    velocities: Py<PyAny>,
    #[pyo3(get)]
    energies: Py<PyAny>,
    #[pyo3(get)]
    stats: Py<PyStepStats>,
}

#[pymethods]
impl PyTrajectory {
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.times.bind(py).len()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape: Vec<usize> = self.positions.bind(py).getattr("shape")?.extract()?;
        Ok(format!(
            "mote.Trajectory({} frames, {} particles)",
            shape[0], shape[1]
        ))
    }
}

/// A scene, its current state and an integrator, stepped together in Rust. The scene is
/// copied when the simulation is made: later changes to the Scene object do not affect it.
/// A `Simulation` may be shared by threads: each call waits (without the GIL) for the one
/// in progress to finish, and sees the state of the last completed step. A call from the
/// thread that is stepping it (a force callback calling back into its own simulation) would
/// wait for itself, and is refused with `mote.InputError` instead.
#[pyclass(name = "Simulation", module = "mote", frozen)]
pub struct PySimulation {
    sim: Mutex<Simulation>,
    /// The thread stepping the simulation, while it does.
    stepping: Mutex<Option<std::thread::ThreadId>>,
    /// "warn", "refuse" or "ignore".
    stability: &'static str,
    energy_guard: Option<Real>,
    /// The threads asked for (`None`: rayon's global pool).
    threads: Option<usize>,
    /// The scene's recorded calls (for pickling) and the integrator object.
    ops: Py<PyList>,
    integrator: Py<PyAny>,
}

#[pymethods]
impl PySimulation {
    /// `stability`: what a step above the explicit integrator's stable step does, "warn"
    /// (a `mote.StabilityWarning`, once), "refuse" (`mote.StabilityError`) or "ignore".
    /// `energy_guard`: stop with `DivergenceError` when the energy grows by more than this
    /// factor in one step. `threads`: the threads steps run on, 1 to 1024 (default:
    /// `RAYON_NUM_THREADS` or one per core); the results are the same, bit for bit, for any
    /// number.
    #[new]
    #[pyo3(signature = (scene, integrator = None, *, stability = "warn", energy_guard = None, threads = None))]
    fn new(
        py: Python<'_>,
        scene: &Bound<'_, PyScene>,
        integrator: Option<&Bound<'_, PyAny>>,
        stability: &str,
        energy_guard: Option<Real>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        errors::guard(py, "Simulation", || {
            let stability = match stability {
                "warn" => "warn",
                "refuse" => "refuse",
                "ignore" => "ignore",
                other => {
                    return Err(convert::input(format!(
                        "stability: expected 'warn', 'refuse' or 'ignore', got {other:?}"
                    )));
                }
            };
            if let Some(f) = energy_guard {
                if !(f.is_finite() && f > 1.0) {
                    return Err(convert::input(format!(
                        "energy_guard: must be finite and > 1, got {f}"
                    )));
                }
            }
            let default;
            let integrator = match integrator {
                Some(i) => i,
                None => {
                    default = "backward_euler".into_pyobject(py)?.into_any();
                    &default
                }
            };
            let (spec, object) = integrators::resolve(integrator)?;
            // The simulation stores the springs sorted; sorting the scene's own first lets
            // the two share them (a cloth-1000 built from Python: 192 MB less).
            if let Ok(mut scene) = scene.try_borrow_mut() {
                scene.inner.order_springs();
            }
            let scene = scene.borrow();
            let ops = scene.pickle_ops(py)?.unbind();
            let inner = scene.inner.clone();
            // Preparing an implicit method builds its sparsity pattern and symbolic
            // factorisation, and a large scene may be renumbered: seconds to minutes for large
            // scenes, which Ctrl-C stops.
            let integrator = spec.build();
            let mut sim = if inner.particle_count() >= ABANDONABLE_FROM {
                signals::abandonable(py, move || Simulation::with_boxed(inner, integrator))?
            } else {
                py.detach(|| Simulation::with_boxed(inner, integrator))
            };
            sim.set_stability_check(match stability {
                "refuse" => mote_core::StabilityCheck::Refuse,
                "warn" => mote_core::StabilityCheck::Collect,
                _ => mote_core::StabilityCheck::Ignore,
            });
            sim.set_energy_guard(energy_guard);
            sim.set_threads(threads).map_err(|e| errors::step(py, e))?;
            Ok(PySimulation {
                sim: Mutex::new(sim),
                stepping: Mutex::new(None),
                stability,
                energy_guard,
                threads,
                ops,
                integrator: object.unbind(),
            })
        })
    }

    /// Takes one step of `dt` [s] in Rust without the GIL and returns its StepStats. On
    /// error the state is the one before the step.
    fn step(&self, py: Python<'_>, dt: Real) -> PyResult<PyStepStats> {
        self.advance(py, dt, 1)
    }

    /// Takes `steps` steps of `dt` [s] in Rust without the GIL (a Python force callback takes
    /// it back while it runs) and returns their StepStats added up. On error the state is the
    /// one before the failing step.
    ///
    /// The GIL is taken back about every 50 ms of work to check for signals: Ctrl-C raises
    /// `KeyboardInterrupt` with the state at the last completed step.
    fn advance(&self, py: Python<'_>, dt: Real, steps: u64) -> PyResult<PyStepStats> {
        let mut total = StepStats {
            converged: true,
            ..Default::default()
        };
        let mut done = 0;
        let mut guard = self.lock(py)?;
        let _stepping = Stepping::new(&self.stepping);
        loop {
            let sim = &mut *guard;
            let (chunk, result) = py.detach(|| {
                // A single long step (a Newton solve) checks for Ctrl-C too.
                let _check = mote_core::interrupt::Installed::new(signals::check());
                let started = std::time::Instant::now();
                let mut chunk = StepStats::default();
                while done + chunk.steps < steps && started.elapsed() < SIGNAL_INTERVAL {
                    match errors::catch_panic(|| sim.step(dt)) {
                        Ok(Ok(stats)) => chunk += stats,
                        Ok(Err(e)) => return (chunk, Err(Ok(e))),
                        Err(panic) => return (chunk, Err(Err(panic))),
                    }
                }
                (chunk, Ok(()))
            });
            done += chunk.steps;
            if chunk.steps > 0 {
                total += chunk;
            }
            self.warn(py, &mut guard)?;
            result.map_err(|e| match e {
                Ok(e) => errors::step(py, e),
                Err(panic) => errors::internal(py, "Simulation.advance", panic),
            })?;
            if done >= steps {
                return Ok(PyStepStats { inner: total });
            }
            py.check_signals()?;
        }
    }

    /// Runs for `duration` [s] and records a Trajectory. With `dt`: steps of `dt` (for an
    /// adaptive integrator, output intervals), recording every `record_every` of them and
    /// the initial state. With `t_eval` (increasing absolute times inside the run): the
    /// states at exactly those times, by dense output for an adaptive integrator (which then
    /// needs no `dt` and takes only the steps its tolerance needs), or at those steps of
    /// `dt` for a fixed-step one (each must be a whole number of steps from the start, or
    /// `InputError` before any step). An adaptive integrator without either records the
    /// start and the end. Ctrl-C (checked about every 50 ms) stops it at a completed step
    /// with KeyboardInterrupt; a failing step raises its error. Either way the exception's
    /// `trajectory` holds the frames recorded so far. The trajectory's `stats` count the
    /// steps taken and rejected.
    #[pyo3(signature = (duration, dt = None, record_every = 1, *, t_eval = None))]
    fn run(
        &self,
        py: Python<'_>,
        duration: Real,
        dt: Option<Real>,
        record_every: u64,
        t_eval: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyTrajectory> {
        let times = match t_eval {
            None => None,
            Some(t) => {
                let (times, shape) = convert::floats(t, "t_eval")?;
                if shape.len() != 1 {
                    return Err(convert::shape_mismatch("t_eval", "(T,)", &shape));
                }
                Some(times)
            }
        };
        let mut guard = self.lock(py)?;
        let _stepping = Stepping::new(&self.stepping);
        let n = guard.state().particle_count();
        let adaptive = guard.integrator().is_adaptive();
        let dt = match (dt, adaptive, &times) {
            (Some(dt), _, _) => dt,
            (None, true, None) => duration,
            (None, _, Some(_)) => Real::NAN,
            (None, false, None) => {
                return Err(errors::input(
                    py,
                    "dt: a fixed-step integrator needs a step (or t_eval with dt)".into(),
                ));
            }
        };
        let sim = &mut *guard;
        let (result, interrupt) = signals::interruptible(py, |keep_going| {
            let _check = mote_core::interrupt::Installed::new(signals::check());
            errors::catch_panic(|| match &times {
                None => sim.run_while(duration, dt, record_every, keep_going),
                Some(times) => {
                    let dt = (!dt.is_nan()).then_some(dt);
                    sim.run_sampled(duration, dt, times, keep_going)
                }
            })
        });
        self.warn(py, &mut guard)?;
        let result = result.map_err(|panic| errors::internal(py, "Simulation.run", panic))?;
        let (trajectory, error) = match result {
            Ok(trajectory) => (trajectory, interrupt),
            Err(failed) => (failed.trajectory, Some(errors::step(py, failed.error))),
        };
        let trajectory = trajectory_to_py(py, trajectory, n)?;
        match error {
            None => Ok(trajectory),
            Some(error) => {
                error
                    .value(py)
                    .setattr("trajectory", Py::new(py, trajectory)?)?;
                Err(error)
            }
        }
    }

    /// Current positions (N, 3) [m] (a copy: later steps do not change it).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, self.lock(py)?.state().positions())
    }

    /// Current velocities (N, 3) [m/s] (a copy).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors_to_numpy(py, self.lock(py)?.state().velocities())
    }

    /// The largest stable step [s] of the integrator for the scene (infinite for implicit
    /// ones); estimated once, from the fastest oscillation of the initial state.
    #[getter]
    fn stable_dt(&self, py: Python<'_>) -> PyResult<Real> {
        errors::guard(py, "Simulation.stable_dt", || {
            let mut sim = self.lock(py)?;
            let sim = &mut *sim;
            Ok(py.detach(|| sim.stable_dt()))
        })
    }

    /// Current time [s].
    #[getter]
    fn time(&self, py: Python<'_>) -> PyResult<Real> {
        Ok(self.lock(py)?.state().time())
    }

    /// Steps taken since the initial state.
    #[getter]
    fn step_count(&self, py: Python<'_>) -> PyResult<u64> {
        Ok(self.lock(py)?.state().step())
    }

    /// The threads steps run on.
    #[getter]
    fn threads(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(self.lock(py)?.threads())
    }

    /// The integrator object.
    #[getter]
    fn integrator(&self, py: Python<'_>) -> Py<PyAny> {
        self.integrator.clone_ref(py)
    }

    /// A copy of the current state.
    fn state(&self, py: Python<'_>) -> PyResult<PyState> {
        Ok(PyState::from_core(self.lock(py)?.state()))
    }

    /// Replaces the current state (from `state()` or a `mote.State`).
    fn set_state(&self, py: Python<'_>, state: &Bound<'_, PyState>) -> PyResult<()> {
        errors::guard(py, "Simulation.set_state", || {
            let state = state.get().to_core();
            self.lock(py)?
                .set_state(state)
                .map_err(|e| errors::step(py, e))
        })
    }

    /// Energy of the current state [J], by kind.
    fn energy(&self, py: Python<'_>) -> PyResult<PyEnergy> {
        errors::guard(py, "Simulation.energy", || {
            Ok(PyEnergy(self.lock(py)?.energy()))
        })
    }

    /// Total linear momentum (3,) [kg m/s].
    fn momentum<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        errors::guard(py, "Simulation.momentum", || {
            Ok(convert::vector_to_numpy(py, &self.lock(py)?.momentum()))
        })
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let sim = self.lock(py)?;
        let s = sim.scene();
        Ok(format!(
            "mote.Simulation({}, {} particles, {} springs, {} colliders, t={} s, step {})",
            sim.integrator().name(),
            s.particle_count(),
            s.spring_count(),
            s.collider_count(),
            sim.state().time(),
            sim.state().step()
        ))
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        errors::guard(py, "Simulation.__reduce__", || {
            let rebuild = py.import("mote._mote")?.getattr("_simulation_from")?;
            let ops = PyList::new(py, self.ops.bind(py).iter())?;
            let controller = self
                .lock(py)?
                .controller()
                .map(|c| (c.next_step, c.last_error));
            let args = (
                ops,
                self.integrator.clone_ref(py),
                self.state(py)?,
                self.stability,
                self.energy_guard,
                self.threads,
                controller,
            );
            (rebuild, args).into_pyobject(py)
        })
    }

    fn __copy__(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let (rebuild, args): (Bound<'_, PyAny>, Bound<'_, PyTuple>) =
            self.__reduce__(py)?.extract()?;
        Ok(rebuild.call1(args)?.unbind())
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        self.__copy__(py)
    }
}

/// Marks the thread stepping a simulation while it lives.
struct Stepping<'a>(&'a Mutex<Option<std::thread::ThreadId>>);

impl<'a> Stepping<'a> {
    fn new(slot: &'a Mutex<Option<std::thread::ThreadId>>) -> Self {
        *slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(std::thread::current().id());
        Stepping(slot)
    }
}

impl Drop for Stepping<'_> {
    fn drop(&mut self) {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }
}

impl PySimulation {
    /// The simulation, once the call in progress (in another thread) has finished: waits
    /// without the GIL, so that call's force callbacks can run.
    fn lock(&self, py: Python<'_>) -> PyResult<MutexGuard<'_, Simulation>> {
        loop {
            match self.sim.try_lock() {
                Ok(guard) => return Ok(guard),
                // Steps write into a scratch state: a panic in one leaves the state whole.
                Err(TryLockError::Poisoned(poisoned)) => return Ok(poisoned.into_inner()),
                Err(TryLockError::WouldBlock) => {
                    let stepping = *self.stepping.lock().unwrap_or_else(PoisonError::into_inner);
                    if stepping == Some(std::thread::current().id()) {
                        return Err(errors::input(
                            py,
                            "Simulation: called from a force callback of its own step, which would wait for itself; use the positions, velocities and time the callback is given".into(),
                        ));
                    }
                    let sim = &self.sim;
                    py.detach(|| drop(sim.lock()));
                    py.check_signals()?;
                }
            }
        }
    }

    /// The warning Rust's stability check kept (stability = "warn"), as a `StabilityWarning`.
    fn warn(&self, py: Python<'_>, sim: &mut Simulation) -> PyResult<()> {
        if let Some(warning) = sim.take_warning() {
            let category = py.import("mote._errors")?.getattr("StabilityWarning")?;
            let message = std::ffi::CString::new(warning.to_string()).expect("no NUL");
            PyErr::warn(py, &category, &message, 1)?;
        }
        Ok(())
    }
}

/// Rebuilds a simulation from its scene's recorded calls, integrator, state and adaptive
/// controller memory (pickling).
#[pyfunction]
#[pyo3(signature = (ops, integrator, state, stability = "warn", energy_guard = None, threads = None, controller = None))]
#[allow(clippy::too_many_arguments)]
pub fn _simulation_from(
    py: Python<'_>,
    ops: &Bound<'_, PyList>,
    integrator: &Bound<'_, PyAny>,
    state: &Bound<'_, PyState>,
    stability: &str,
    energy_guard: Option<Real>,
    threads: Option<usize>,
    controller: Option<(Option<Real>, Real)>,
) -> PyResult<PySimulation> {
    let scene = crate::scene::_scene_from_ops(py, ops)?;
    let sim = PySimulation::new(
        py,
        scene.bind(py),
        Some(integrator),
        stability,
        energy_guard,
        threads,
    )?;
    sim.set_state(py, state)?;
    if let Some((next_step, last_error)) = controller {
        sim.lock(py)?.set_controller(mote_core::ControllerState {
            next_step,
            last_error,
        });
    }
    Ok(sim)
}

/// The frames of a run as numpy arrays: times (F,), positions and velocities (F, N, 3),
/// total energies (F,).
fn trajectory_to_py(py: Python<'_>, trajectory: Trajectory, n: usize) -> PyResult<PyTrajectory> {
    let f = trajectory.times.len();
    let flat = |v: &[Vec3]| v.iter().flat_map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>();
    let energies: Vec<Real> = trajectory.energies.iter().map(|e| e.total()).collect();
    Ok(PyTrajectory {
        times: PyArray1::from_vec(py, trajectory.times).into_any().unbind(),
        positions: PyArray1::from_vec(py, flat(&trajectory.positions))
            .reshape([f, n, 3])?
            .into_any()
            .unbind(),
        velocities: PyArray1::from_vec(py, flat(&trajectory.velocities))
            .reshape([f, n, 3])?
            .into_any()
            .unbind(),
        energies: PyArray1::from_vec(py, energies).into_any().unbind(),
        stats: Py::new(
            py,
            PyStepStats {
                inner: trajectory.stats,
            },
        )?,
    })
}

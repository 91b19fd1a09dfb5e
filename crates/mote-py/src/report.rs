//! The built-in accuracy problems and one work-precision measurement, for `mote report`.

use mote_core::report::{self, Reference};
use mote_core::{Real, Vec3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::integrators;
use crate::signals;

/// A built-in accuracy problem (`mote._mote.Problem(name)`); its truth (exact, or the RK4
/// reference with its self-convergence) is computed once, on first use.
#[pyclass(name = "Problem", module = "mote._mote")]
pub struct PyProblem {
    problem: report::Problem,
    truth: Option<(Vec<Vec<Vec3>>, Option<Reference>)>,
}

#[pymethods]
impl PyProblem {
    #[new]
    fn new(py: Python<'_>, name: &str) -> PyResult<Self> {
        errors::guard(py, "Problem", || {
            let problem = report::problem(name).ok_or_else(|| {
                errors::input(
                    py,
                    format!(
                        "problem: unknown {name:?}; expected one of {:?}",
                        report::PROBLEMS
                    ),
                )
            })?;
            Ok(PyProblem {
                problem,
                truth: None,
            })
        })
    }

    /// The names of the built-in problems.
    #[staticmethod]
    fn names() -> Vec<&'static str> {
        report::PROBLEMS.to_vec()
    }

    #[getter]
    fn name(&self) -> &'static str {
        self.problem.name
    }

    /// Simulated time [s].
    #[getter]
    fn duration(&self) -> f64 {
        self.problem.duration
    }

    /// The length errors are relative to [m].
    #[getter]
    fn length(&self) -> f64 {
        self.problem.length
    }

    #[getter]
    fn conserves_energy(&self) -> bool {
        self.problem.conserves_energy
    }

    #[getter]
    fn has_exact(&self) -> bool {
        self.problem.has_exact()
    }

    /// Sample intervals per run (errors are measured at their ends).
    #[getter]
    fn samples(&self) -> usize {
        report::SAMPLES
    }

    /// `None` for an exact problem, else (reference dt [s], self-convergence bound).
    fn reference(&mut self, py: Python<'_>) -> PyResult<Option<(f64, f64)>> {
        errors::guard(py, "Problem.reference", || {
            self.ensure_truth(py)?;
            let reference = self.truth.as_ref().and_then(|(_, r)| r.as_ref());
            Ok(reference.map(|r| (r.dt, r.agreement)))
        })
    }

    /// One run at `per_sample` steps per sample interval (an adaptive integrator takes its own
    /// steps and samples by dense output), the fastest of `repeats` after a warm-up
    /// (`repeats=0`: one run, no warm-up); a dict of the Rust `report::Run`.
    #[pyo3(signature = (integrator, per_sample, repeats = 3))]
    fn measure<'py>(
        &mut self,
        py: Python<'py>,
        integrator: &Bound<'py, PyAny>,
        per_sample: usize,
        repeats: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (spec, _) = integrators::resolve(integrator)?;
        // A run counts at most 2^53 steps (an f64 time tells them apart); a count past it
        // wrapped and ran forever.
        let steps = (per_sample as Real) * (report::SAMPLES as Real);
        if steps > 9_007_199_254_740_992.0 {
            return Err(errors::input(
                py,
                format!(
                    "per_sample: {per_sample} steps per sample make {steps:e} steps, more than a run can count (2^53)"
                ),
            ));
        }
        if repeats > 1000 {
            return Err(errors::input(
                py,
                format!("repeats: at most 1000, got {repeats}"),
            ));
        }
        self.ensure_truth(py)?;
        let (truth, _) = self.truth.as_ref().expect("computed above");
        let problem = &self.problem;
        let (run, interrupt) = signals::interruptible(py, |keep_going| {
            errors::catch_panic(|| {
                let make = || spec.build();
                report::measure_while(
                    problem,
                    &make,
                    per_sample.max(1),
                    repeats,
                    truth,
                    keep_going,
                )
            })
        });
        let run = run.map_err(|panic| errors::internal(py, "Problem.measure", panic))?;
        let Some(run) = run else {
            return Err(interrupt.unwrap_or_else(|| {
                errors::internal(py, "Problem.measure", "stopped without a signal".into())
            }));
        };
        let d = PyDict::new(py);
        d.set_item("problem", run.problem)?;
        d.set_item("integrator", run.integrator)?;
        d.set_item("dt", run.dt)?;
        d.set_item("steps", run.steps)?;
        d.set_item("rejected_steps", run.rejected_steps)?;
        d.set_item("final_error", run.final_error)?;
        d.set_item("max_error", run.max_error)?;
        d.set_item("energy_drift", run.energy_drift)?;
        d.set_item("wall", run.wall.as_secs_f64())?;
        d.set_item("force_evaluations", run.force_evaluations)?;
        d.set_item("newton_iterations", run.newton_iterations)?;
        d.set_item("failure", run.failure)?;
        d.set_item("failed_at", run.failed_at)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "mote._mote.Problem({:?}, duration={} s)",
            self.problem.name, self.problem.duration
        )
    }
}

impl PyProblem {
    fn ensure_truth(&mut self, py: Python<'_>) -> PyResult<()> {
        if self.truth.is_none() {
            let problem = &self.problem;
            let (truth, interrupt) = signals::interruptible(py, |keep_going| {
                errors::catch_panic(|| problem.truth_while(keep_going))
            });
            let truth = truth
                .map_err(|panic| errors::internal(py, "Problem.truth", panic))?
                .map_err(|e| interrupt.unwrap_or_else(|| errors::step(py, e)))?;
            self.truth = Some(truth);
        }
        Ok(())
    }
}

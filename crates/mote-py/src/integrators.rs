//! Integrators as Python classes with keyword options; a plain name also works.

use mote_core::integrate::INTEGRATORS;
use mote_core::{AdaptiveOptions, Hessian, LinearSolver, NewtonOptions, Real, Tolerance};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::errors;

/// What to build: the method and its options (the core's).
pub use mote_core::integrate::IntegratorSpec as Spec;

/// Names accepted in place of an integrator object: the core's registry.
fn names() -> Vec<&'static str> {
    INTEGRATORS.iter().map(|i| i.name).collect()
}

/// The integrators of the core's registry: (name, label, implicit, adaptive) in its order.
#[pyfunction]
pub fn integrators() -> Vec<(&'static str, &'static str, bool, bool)> {
    INTEGRATORS
        .iter()
        .map(|i| (i.name, i.label, i.implicit, i.adaptive))
        .collect()
}

/// The integrator object for `obj`: an integrator instance, or its name.
pub fn resolve<'py>(obj: &Bound<'py, PyAny>) -> PyResult<(Spec, Bound<'py, PyAny>)> {
    let py = obj.py();
    if let Ok(name) = obj.extract::<String>() {
        let Some(spec) = Spec::by_name(&name) else {
            return Err(errors::input(
                py,
                format!(
                    "integrator: unknown name {name:?}; expected one of {:?}",
                    names()
                ),
            ));
        };
        let instance = object(py, spec)?;
        return resolve(&instance);
    }
    let spec = if obj.cast::<PyForwardEuler>().is_ok() {
        Spec::ForwardEuler
    } else if obj.cast::<PySymplecticEuler>().is_ok() {
        Spec::SymplecticEuler
    } else if obj.cast::<PyVelocityVerlet>().is_ok() {
        Spec::VelocityVerlet
    } else if obj.cast::<PyRk4>().is_ok() {
        Spec::Rk4
    } else if let Ok(be) = obj.cast::<PyBackwardEuler>() {
        Spec::BackwardEuler(be.get().0)
    } else if let Ok(im) = obj.cast::<PyImplicitMidpoint>() {
        Spec::ImplicitMidpoint(im.get().0)
    } else if let Ok(m) = obj.cast::<PyTsit5>() {
        Spec::Tsit5(m.get().0)
    } else if let Ok(m) = obj.cast::<PyDop853>() {
        Spec::Dop853(m.get().0)
    } else if let Ok(m) = obj.cast::<PyTrBdf2>() {
        Spec::TrBdf2(m.get().0, m.get().1)
    } else if let Ok(m) = obj.cast::<PyKenCarp4>() {
        Spec::KenCarp4(m.get().0, m.get().1)
    } else {
        return Err(errors::input(
            py,
            format!(
                "integrator: expected an integrator (mote.BackwardEuler(), ...) or one of {:?}, got {}",
                names(),
                obj.get_type().name()?
            ),
        ));
    };
    Ok((spec, obj.clone()))
}

/// The Python integrator object of `spec`.
pub fn object(py: Python<'_>, spec: Spec) -> PyResult<Bound<'_, PyAny>> {
    Ok(match spec {
        Spec::ForwardEuler => Bound::new(py, PyForwardEuler)?.into_any(),
        Spec::SymplecticEuler => Bound::new(py, PySymplecticEuler)?.into_any(),
        Spec::VelocityVerlet => Bound::new(py, PyVelocityVerlet)?.into_any(),
        Spec::Rk4 => Bound::new(py, PyRk4)?.into_any(),
        Spec::BackwardEuler(n) => Bound::new(py, PyBackwardEuler(n))?.into_any(),
        Spec::ImplicitMidpoint(n) => Bound::new(py, PyImplicitMidpoint(n))?.into_any(),
        Spec::Tsit5(o) => Bound::new(py, PyTsit5(o))?.into_any(),
        Spec::Dop853(o) => Bound::new(py, PyDop853(o))?.into_any(),
        Spec::TrBdf2(o, n) => Bound::new(py, PyTrBdf2(o, n))?.into_any(),
        Spec::KenCarp4(o, n) => Bound::new(py, PyKenCarp4(o, n))?.into_any(),
    })
}

macro_rules! explicit {
    ($py:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "mote", frozen)]
        #[derive(Clone)]
        pub struct $py;

        #[pymethods]
        impl $py {
            #[new]
            fn new() -> Self {
                $py
            }

            fn __repr__(&self) -> String {
                format!("mote.{}()", $name)
            }

            fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                (PyTuple::empty(py), PyDict::new(py)).into_pyobject(py)
            }

            /// Whether the method solves a system each step (False).
            #[getter]
            fn is_implicit(&self) -> bool {
                false
            }

            /// Whether the method chooses its own steps (False: fixed steps of dt).
            #[getter]
            fn is_adaptive(&self) -> bool {
                false
            }
        }
    };
}

explicit!(
    PyForwardEuler,
    "ForwardEuler",
    "Forward Euler: x' = x + dt v, v' = v + dt f(x, v)/m."
);
explicit!(
    PySymplecticEuler,
    "SymplecticEuler",
    "Symplectic (semi-implicit) Euler: v' = v + dt f(x, v)/m, x' = x + dt v'."
);
explicit!(
    PyVelocityVerlet,
    "VelocityVerlet",
    "Velocity Verlet (leapfrog): second order, symplectic, one force evaluation per step."
);
explicit!(PyRk4, "Rk4", "Classical fourth-order Runge-Kutta.");

/// How the Newton matrix treats compressed springs (Rust's `Hessian`).
#[pyclass(name = "Hessian", module = "mote", eq, eq_int, frozen, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub enum PyHessian {
    /// The full spring stiffness first; where the matrix is then indefinite, Newton-CG
    /// preconditioned by the projected matrix's factor (the default).
    ExactWithFallback,
    /// Always the projected (positive semidefinite) spring blocks: quasi-Newton.
    Projected,
}

#[pymethods]
impl PyHessian {
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let name = match self {
            PyHessian::ExactWithFallback => "ExactWithFallback",
            PyHessian::Projected => "Projected",
        };
        let getattr = py.import("builtins")?.getattr("getattr")?;
        let cls = py.get_type::<PyHessian>();
        (getattr, (cls, name)).into_pyobject(py)
    }
}

impl From<PyHessian> for Hessian {
    fn from(h: PyHessian) -> Self {
        match h {
            PyHessian::ExactWithFallback => Hessian::ExactWithFallback,
            PyHessian::Projected => Hessian::Projected,
        }
    }
}

impl From<Hessian> for PyHessian {
    fn from(h: Hessian) -> Self {
        match h {
            Hessian::ExactWithFallback => PyHessian::ExactWithFallback,
            Hessian::Projected => PyHessian::Projected,
        }
    }
}

/// The linear solver for Newton's correction (Rust's `LinearSolver`):
/// `LinearSolver.cholesky()` (faer's sparse Cholesky, the default),
/// `LinearSolver.mixed_precision_cholesky()` (factorised in single precision, solves refined
/// in double) or `LinearSolver.conjugate_gradient(tolerance=1e-6, max_iterations=500)`.
#[pyclass(name = "LinearSolver", module = "mote", frozen, eq, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyLinearSolver(pub LinearSolver);

#[pymethods]
impl PyLinearSolver {
    /// faer's sparse Cholesky, symbolic factorisation reused across steps.
    #[staticmethod]
    fn cholesky() -> Self {
        PyLinearSolver(LinearSolver::Cholesky)
    }

    /// faer's sparse Cholesky factorised in single precision, each solve Newton's direction
    /// rests on refined in double precision; a matrix single precision does not resolve is
    /// factorised again in double. On cloth-100 a linearised step takes about 0.7 times the
    /// time of `cholesky()`; the converged iteration's counts can grow on buckling steps.
    #[staticmethod]
    fn mixed_precision_cholesky() -> Self {
        PyLinearSolver(LinearSolver::MixedPrecisionCholesky)
    }

    /// faer's conjugate gradients with a 3x3 block-Jacobi preconditioner, to the relative
    /// residual `tolerance` (> 0) within `max_iterations` (>= 1) per solve.
    #[staticmethod]
    #[pyo3(signature = (tolerance = 1e-6, max_iterations = 500))]
    fn conjugate_gradient(
        py: Python<'_>,
        tolerance: Real,
        max_iterations: usize,
    ) -> PyResult<Self> {
        if !(tolerance.is_finite() && tolerance > 0.0) {
            return Err(errors::input(
                py,
                format!("tolerance: must be finite and > 0, got {tolerance}"),
            ));
        }
        if max_iterations == 0 {
            return Err(errors::input(
                py,
                "max_iterations: must be >= 1, got 0".into(),
            ));
        }
        Ok(PyLinearSolver(LinearSolver::ConjugateGradient {
            tolerance,
            max_iterations,
        }))
    }

    fn __repr__(&self) -> String {
        match self.0 {
            LinearSolver::Cholesky => "mote.LinearSolver.cholesky()".into(),
            LinearSolver::MixedPrecisionCholesky => {
                "mote.LinearSolver.mixed_precision_cholesky()".into()
            }
            LinearSolver::ConjugateGradient {
                tolerance,
                max_iterations,
            } => format!(
                "mote.LinearSolver.conjugate_gradient(tolerance={tolerance:e}, max_iterations={max_iterations})"
            ),
        }
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let cls = py.get_type::<PyLinearSolver>();
        match self.0 {
            LinearSolver::Cholesky => {
                (cls.getattr("cholesky")?, PyTuple::empty(py)).into_pyobject(py)
            }
            LinearSolver::MixedPrecisionCholesky => {
                (cls.getattr("mixed_precision_cholesky")?, PyTuple::empty(py)).into_pyobject(py)
            }
            LinearSolver::ConjugateGradient {
                tolerance,
                max_iterations,
            } => (
                cls.getattr("conjugate_gradient")?,
                (tolerance, max_iterations),
            )
                .into_pyobject(py),
        }
    }
}

/// Options of the Newton iteration in an implicit step (Rust's `NewtonOptions`): the
/// `position_tolerance` a step may leave, relative to the smallest rest length (the default
/// stopping rule, 1e-6; 0 stops on the residual alone), the relative `tolerance` on the
/// residual (default 0: its round-off floor), `absolute_tolerance` [m/s], `max_iterations` per
/// step, the backtracking `line_search`, the `hessian` and `linear_solver` choices, whether to
/// `accept_unconverged` steps (then `StepStats.converged` is False) instead of raising
/// `ConvergenceError`, whether to `estimate_error` after each step (into
/// `StepStats.error_estimate` [m]), and whether backward Euler may `reuse_factor` across steps
/// (measuring each step's error by conjugate gradients on the held factor; a run resumed from
/// a saved state then differs within the error bound, not bit for bit).
#[pyclass(name = "NewtonOptions", module = "mote", frozen, eq, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyNewtonOptions(pub NewtonOptions);

#[pymethods]
impl PyNewtonOptions {
    #[new]
    #[pyo3(signature = (*, position_tolerance = 1e-6, tolerance = 0.0, absolute_tolerance = 0.0, max_iterations = 2000, line_search = true, hessian = PyHessian::ExactWithFallback, linear_solver = PyLinearSolver(LinearSolver::Cholesky), accept_unconverged = false, estimate_error = false, reuse_factor = false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        position_tolerance: Real,
        tolerance: Real,
        absolute_tolerance: Real,
        max_iterations: usize,
        line_search: bool,
        hessian: PyHessian,
        linear_solver: PyLinearSolver,
        accept_unconverged: bool,
        estimate_error: bool,
        reuse_factor: bool,
    ) -> PyResult<Self> {
        let bad = |name: &str, value: String| errors::input(py, format!("{name}: {value}"));
        if !(position_tolerance.is_finite() && position_tolerance >= 0.0) {
            return Err(bad(
                "position_tolerance",
                format!("must be finite and >= 0, got {position_tolerance}"),
            ));
        }
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(bad(
                "tolerance",
                format!("must be finite and >= 0, got {tolerance}"),
            ));
        }
        if !(absolute_tolerance.is_finite() && absolute_tolerance >= 0.0) {
            return Err(bad(
                "absolute_tolerance",
                format!("must be finite and >= 0, got {absolute_tolerance}"),
            ));
        }
        if max_iterations == 0 {
            return Err(bad("max_iterations", "must be >= 1, got 0".into()));
        }
        Ok(PyNewtonOptions(NewtonOptions {
            position_tolerance,
            tolerance,
            absolute_tolerance,
            max_iterations,
            line_search,
            hessian: hessian.into(),
            linear_solver: linear_solver.0,
            accept_unconverged,
            estimate_error,
            reuse_factor,
        }))
    }

    /// One Newton iteration per step, full step, always accepted: the linearised backward
    /// Euler of Baraff and Witkin (1998).
    #[staticmethod]
    fn linearized() -> Self {
        PyNewtonOptions(NewtonOptions::linearized())
    }

    #[getter]
    fn position_tolerance(&self) -> Real {
        self.0.position_tolerance
    }
    #[getter]
    fn tolerance(&self) -> Real {
        self.0.tolerance
    }
    #[getter]
    fn absolute_tolerance(&self) -> Real {
        self.0.absolute_tolerance
    }
    #[getter]
    fn max_iterations(&self) -> usize {
        self.0.max_iterations
    }
    #[getter]
    fn line_search(&self) -> bool {
        self.0.line_search
    }
    #[getter]
    fn hessian(&self) -> PyHessian {
        self.0.hessian.into()
    }
    #[getter]
    fn linear_solver(&self) -> PyLinearSolver {
        PyLinearSolver(self.0.linear_solver)
    }
    #[getter]
    fn accept_unconverged(&self) -> bool {
        self.0.accept_unconverged
    }
    #[getter]
    fn estimate_error(&self) -> bool {
        self.0.estimate_error
    }
    #[getter]
    fn reuse_factor(&self) -> bool {
        self.0.reuse_factor
    }

    fn __repr__(&self) -> String {
        let o = &self.0;
        format!(
            "mote.NewtonOptions(position_tolerance={:e}, tolerance={:e}, absolute_tolerance={:e}, max_iterations={}, line_search={}, hessian=mote.Hessian.{}, linear_solver={}, accept_unconverged={}, estimate_error={}, reuse_factor={})",
            o.position_tolerance,
            o.tolerance,
            o.absolute_tolerance,
            o.max_iterations,
            if o.line_search { "True" } else { "False" },
            match o.hessian {
                Hessian::ExactWithFallback => "ExactWithFallback",
                Hessian::Projected => "Projected",
            },
            PyLinearSolver(o.linear_solver).__repr__(),
            if o.accept_unconverged {
                "True"
            } else {
                "False"
            },
            if o.estimate_error { "True" } else { "False" },
            if o.reuse_factor { "True" } else { "False" },
        )
    }

    fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let o = &self.0;
        let d = PyDict::new(py);
        d.set_item("position_tolerance", o.position_tolerance)?;
        d.set_item("tolerance", o.tolerance)?;
        d.set_item("absolute_tolerance", o.absolute_tolerance)?;
        d.set_item("max_iterations", o.max_iterations)?;
        d.set_item("line_search", o.line_search)?;
        d.set_item("hessian", PyHessian::from(o.hessian))?;
        d.set_item("linear_solver", PyLinearSolver(o.linear_solver))?;
        d.set_item("accept_unconverged", o.accept_unconverged)?;
        d.set_item("estimate_error", o.estimate_error)?;
        d.set_item("reuse_factor", o.reuse_factor)?;
        (PyTuple::empty(py), d).into_pyobject(py)
    }
}

macro_rules! implicit {
    ($py:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "mote", frozen)]
        pub struct $py(pub NewtonOptions);

        #[pymethods]
        impl $py {
            /// The method with the given Newton options (default `NewtonOptions()`).
            #[new]
            #[pyo3(signature = (options = None))]
            fn new(options: Option<PyNewtonOptions>) -> Self {
                $py(options.map(|o| o.0).unwrap_or_default())
            }

            /// The Newton options.
            #[getter]
            fn options(&self) -> PyNewtonOptions {
                PyNewtonOptions(self.0)
            }

            fn __repr__(&self) -> String {
                format!("mote.{}({})", $name, PyNewtonOptions(self.0).__repr__())
            }

            fn __getnewargs__(&self) -> (PyNewtonOptions,) {
                (PyNewtonOptions(self.0),)
            }

            /// Whether the method solves a system each step (True).
            #[getter]
            fn is_implicit(&self) -> bool {
                true
            }

            /// Whether the method chooses its own steps (False: fixed steps of dt).
            #[getter]
            fn is_adaptive(&self) -> bool {
                false
            }
        }
    };
}

implicit!(
    PyBackwardEuler,
    "BackwardEuler",
    "Backward Euler, M(v' - v) = dt f(x + dt v', v'), solved by Newton's method (first by simplified Newton on the matrix the last step's error measurement factorised)."
);
implicit!(
    PyImplicitMidpoint,
    "ImplicitMidpoint",
    "Implicit midpoint: second order and symplectic, solved by Newton's method."
);

/// The adaptive options from Python's keywords: `atol` a number (positions [m] and
/// velocities [m/s] alike) or a pair (positions, velocities).
fn adaptive_options(
    py: Python<'_>,
    rtol: Real,
    atol: &Bound<'_, PyAny>,
    max_steps: u64,
) -> PyResult<AdaptiveOptions> {
    let bad = |name: &str, value: String| errors::input(py, format!("{name}: {value}"));
    let (position, velocity) = match atol.extract::<Real>() {
        Ok(a) => (a, a),
        Err(_) => atol.extract::<(Real, Real)>().map_err(|_| {
            bad(
                "atol",
                format!(
                    "expected a number or a pair (positions, velocities), got {}",
                    atol.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                ),
            )
        })?,
    };
    for (name, value) in [
        ("rtol", rtol),
        ("atol (positions)", position),
        ("atol (velocities)", velocity),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(bad(name, format!("must be finite and >= 0, got {value}")));
        }
    }
    if rtol == 0.0 && (position == 0.0 || velocity == 0.0) {
        return Err(bad("rtol", "0 needs both absolute tolerances > 0".into()));
    }
    if max_steps == 0 {
        return Err(bad("max_steps", "must be >= 1, got 0".into()));
    }
    Ok(AdaptiveOptions {
        tolerance: Tolerance::new(rtol, position).with_velocity_atol(velocity),
        max_steps,
        fixed_step: false,
    })
}

/// The keyword arguments that rebuild `o` (pickling).
fn adaptive_kwargs<'py>(py: Python<'py>, o: &AdaptiveOptions) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let t = o.tolerance;
    d.set_item("rtol", t.rtol)?;
    if t.atol_position == t.atol_velocity {
        d.set_item("atol", t.atol_position)?;
    } else {
        d.set_item("atol", (t.atol_position, t.atol_velocity))?;
    }
    d.set_item("max_steps", o.max_steps)?;
    Ok(d)
}

/// `rtol=..., atol=..., max_steps=...` of `o`.
fn adaptive_repr(o: &AdaptiveOptions) -> String {
    let t = o.tolerance;
    let atol = if t.atol_position == t.atol_velocity {
        format!("{:e}", t.atol_position)
    } else {
        format!("({:e}, {:e})", t.atol_position, t.atol_velocity)
    };
    format!("rtol={:e}, atol={atol}, max_steps={}", t.rtol, o.max_steps)
}

macro_rules! adaptive_explicit {
    ($py:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "mote", frozen)]
        pub struct $py(pub AdaptiveOptions);

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (rtol = 1e-6, atol = None, *, max_steps = 100_000))]
            fn new(
                py: Python<'_>,
                rtol: Real,
                atol: Option<&Bound<'_, PyAny>>,
                max_steps: u64,
            ) -> PyResult<Self> {
                let default = 1e-9f64.into_pyobject(py)?.into_any();
                Ok($py(adaptive_options(
                    py,
                    rtol,
                    atol.unwrap_or(&default),
                    max_steps,
                )?))
            }

            /// Relative tolerance.
            #[getter]
            fn rtol(&self) -> Real {
                self.0.tolerance.rtol
            }

            /// Absolute tolerances (positions [m], velocities [m/s]).
            #[getter]
            fn atol(&self) -> (Real, Real) {
                (
                    self.0.tolerance.atol_position,
                    self.0.tolerance.atol_velocity,
                )
            }

            /// The most internal steps one step may take.
            #[getter]
            fn max_steps(&self) -> u64 {
                self.0.max_steps
            }

            fn __repr__(&self) -> String {
                format!("mote.{}({})", $name, adaptive_repr(&self.0))
            }

            fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                (PyTuple::empty(py), adaptive_kwargs(py, &self.0)?).into_pyobject(py)
            }

            /// Whether the method solves a system each step (False).
            #[getter]
            fn is_implicit(&self) -> bool {
                false
            }

            /// Whether the method chooses its own steps (True).
            #[getter]
            fn is_adaptive(&self) -> bool {
                true
            }
        }
    };
}

adaptive_explicit!(
    PyTsit5,
    "Tsit5",
    "Tsitouras 5(4): an adaptive explicit fifth-order method with error control to `rtol`, `atol` (a number, or a pair for positions [m] and velocities [m/s]) and a free dense output; `max_steps` bounds the internal steps of one step. A step of `dt` is an output interval, covered by as many steps as the tolerance needs."
);
adaptive_explicit!(
    PyDop853,
    "Dop853",
    "Dormand-Prince 8(5,3): an adaptive explicit eighth-order method for tight tolerances, with a seventh-order dense output; options as Tsit5."
);

macro_rules! adaptive_implicit {
    ($py:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "mote", frozen)]
        pub struct $py(pub AdaptiveOptions, pub NewtonOptions);

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (rtol = 1e-6, atol = None, *, max_steps = 100_000, options = None))]
            fn new(
                py: Python<'_>,
                rtol: Real,
                atol: Option<&Bound<'_, PyAny>>,
                max_steps: u64,
                options: Option<PyNewtonOptions>,
            ) -> PyResult<Self> {
                let default = 1e-9f64.into_pyobject(py)?.into_any();
                Ok($py(
                    adaptive_options(py, rtol, atol.unwrap_or(&default), max_steps)?,
                    options.map(|o| o.0).unwrap_or_default(),
                ))
            }

            /// Relative tolerance.
            #[getter]
            fn rtol(&self) -> Real {
                self.0.tolerance.rtol
            }

            /// Absolute tolerances (positions [m], velocities [m/s]).
            #[getter]
            fn atol(&self) -> (Real, Real) {
                (
                    self.0.tolerance.atol_position,
                    self.0.tolerance.atol_velocity,
                )
            }

            /// The most internal steps one step may take.
            #[getter]
            fn max_steps(&self) -> u64 {
                self.0.max_steps
            }

            /// The Newton options.
            #[getter]
            fn options(&self) -> PyNewtonOptions {
                PyNewtonOptions(self.1)
            }

            fn __repr__(&self) -> String {
                format!(
                    "mote.{}({}, options={})",
                    $name,
                    adaptive_repr(&self.0),
                    PyNewtonOptions(self.1).__repr__()
                )
            }

            fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                let kwargs = adaptive_kwargs(py, &self.0)?;
                kwargs.set_item("options", PyNewtonOptions(self.1))?;
                (PyTuple::empty(py), kwargs).into_pyobject(py)
            }

            /// Whether the method solves a system each step (True).
            #[getter]
            fn is_implicit(&self) -> bool {
                true
            }

            /// Whether the method chooses its own steps (True).
            #[getter]
            fn is_adaptive(&self) -> bool {
                true
            }
        }
    };
}

adaptive_implicit!(
    PyTrBdf2,
    "TrBdf2",
    "TR-BDF2: an adaptive, L-stable, second-order implicit method for stiff scenes (two Newton solves per step, sharing backward Euler's sparse Cholesky, by simplified Newton on one factorisation per step where that converges); `rtol`, `atol` and `max_steps` as Tsit5, and the Newton `options` (their position tolerance an upper bound)."
);
adaptive_implicit!(
    PyKenCarp4,
    "KenCarp4",
    "KenCarp4 (ESDIRK4(3)6L[2]SA): an adaptive, L-stable, fourth-order implicit method (five Newton solves per step); options as TrBdf2."
);

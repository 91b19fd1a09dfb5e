//! Integrators as Python classes with keyword options; a plain name also works.

use mote_core::{
    BackwardEuler, ForwardEuler, Hessian, ImplicitMidpoint, Integrator, LinearSolver,
    NewtonOptions, Real, Rk4, SymplecticEuler, VelocityVerlet,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::errors;

/// What to build: the method and its options.
#[derive(Debug, Clone, Copy)]
pub enum Spec {
    ForwardEuler,
    SymplecticEuler,
    VelocityVerlet,
    Rk4,
    BackwardEuler(NewtonOptions),
    ImplicitMidpoint(NewtonOptions),
}

impl Spec {
    pub fn build(&self) -> Box<dyn Integrator> {
        match *self {
            Spec::ForwardEuler => Box::new(ForwardEuler::new()),
            Spec::SymplecticEuler => Box::new(SymplecticEuler::new()),
            Spec::VelocityVerlet => Box::new(VelocityVerlet::new()),
            Spec::Rk4 => Box::new(Rk4::new()),
            Spec::BackwardEuler(o) => Box::new(BackwardEuler::new(o)),
            Spec::ImplicitMidpoint(o) => Box::new(ImplicitMidpoint::new(o)),
        }
    }
}

/// Names accepted in place of an integrator object.
pub const NAMES: [&str; 6] = [
    "forward_euler",
    "symplectic_euler",
    "velocity_verlet",
    "rk4",
    "backward_euler",
    "implicit_midpoint",
];

/// The integrator object for `obj`: an integrator instance, or its name.
pub fn resolve<'py>(obj: &Bound<'py, PyAny>) -> PyResult<(Spec, Bound<'py, PyAny>)> {
    let py = obj.py();
    if let Ok(name) = obj.extract::<String>() {
        let instance = match name.as_str() {
            "forward_euler" => Bound::new(py, PyForwardEuler)?.into_any(),
            "symplectic_euler" => Bound::new(py, PySymplecticEuler)?.into_any(),
            "velocity_verlet" => Bound::new(py, PyVelocityVerlet)?.into_any(),
            "rk4" => Bound::new(py, PyRk4)?.into_any(),
            "backward_euler" => Bound::new(py, PyBackwardEuler(Newton::default()))?.into_any(),
            "implicit_midpoint" => {
                Bound::new(py, PyImplicitMidpoint(Newton::default()))?.into_any()
            }
            _ => {
                return Err(errors::input(
                    py,
                    format!("integrator: unknown name {name:?}; expected one of {NAMES:?}"),
                ));
            }
        };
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
        Spec::BackwardEuler(be.borrow().0.options)
    } else if let Ok(im) = obj.cast::<PyImplicitMidpoint>() {
        Spec::ImplicitMidpoint(im.borrow().0.options)
    } else {
        return Err(errors::input(
            py,
            format!(
                "integrator: expected an integrator (mote.BackwardEuler(), ...) or one of {NAMES:?}, got {}",
                obj.get_type().name()?
            ),
        ));
    };
    Ok((spec, obj.clone()))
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

/// Newton options shared by the implicit integrators.
#[derive(Debug, Clone, Copy, Default)]
pub struct Newton {
    options: NewtonOptions,
}

impl Newton {
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        tolerance: Real,
        absolute_tolerance: Real,
        max_iterations: usize,
        line_search: bool,
        linear_solver: &str,
        cg_tolerance: Real,
        cg_max_iterations: usize,
        hessian: &str,
        accept_unconverged: bool,
    ) -> PyResult<Self> {
        let bad = |name: &str, value: String| errors::input(py, format!("{name}: {value}"));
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
        let linear_solver = match linear_solver {
            "cholesky" => LinearSolver::Cholesky,
            "cg" => {
                if !(cg_tolerance.is_finite() && cg_tolerance > 0.0) {
                    return Err(bad(
                        "cg_tolerance",
                        format!("must be finite and > 0, got {cg_tolerance}"),
                    ));
                }
                LinearSolver::ConjugateGradient {
                    tolerance: cg_tolerance,
                    max_iterations: cg_max_iterations.max(1),
                }
            }
            other => {
                return Err(bad(
                    "linear_solver",
                    format!("expected 'cholesky' or 'cg', got {other:?}"),
                ));
            }
        };
        let hessian = match hessian {
            "exact" => Hessian::ExactWithFallback,
            "projected" => Hessian::Projected,
            other => {
                return Err(bad(
                    "hessian",
                    format!("expected 'exact' or 'projected', got {other:?}"),
                ));
            }
        };
        Ok(Newton {
            options: NewtonOptions {
                tolerance,
                absolute_tolerance,
                max_iterations,
                line_search,
                hessian,
                linear_solver,
                accept_unconverged,
            },
        })
    }

    fn kwargs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = &self.options;
        let d = PyDict::new(py);
        d.set_item("tolerance", o.tolerance)?;
        d.set_item("absolute_tolerance", o.absolute_tolerance)?;
        d.set_item("max_iterations", o.max_iterations)?;
        d.set_item("line_search", o.line_search)?;
        let (solver, cg_tol, cg_max) = match o.linear_solver {
            LinearSolver::Cholesky => ("cholesky", 1e-6, 500),
            LinearSolver::ConjugateGradient {
                tolerance,
                max_iterations,
            } => ("cg", tolerance, max_iterations),
        };
        d.set_item("linear_solver", solver)?;
        d.set_item("cg_tolerance", cg_tol)?;
        d.set_item("cg_max_iterations", cg_max)?;
        d.set_item(
            "hessian",
            match o.hessian {
                Hessian::ExactWithFallback => "exact",
                Hessian::Projected => "projected",
            },
        )?;
        d.set_item("accept_unconverged", o.accept_unconverged)?;
        Ok(d)
    }

    fn repr(&self, py: Python<'_>, name: &str) -> PyResult<String> {
        let parts: Vec<String> = self
            .kwargs(py)?
            .iter()
            .map(|(k, v)| Ok(format!("{}={}", k.str()?, v.repr()?)))
            .collect::<PyResult<_>>()?;
        Ok(format!("mote.{name}({})", parts.join(", ")))
    }
}

macro_rules! implicit {
    ($py:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "mote", frozen)]
        pub struct $py(pub Newton);

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (tolerance = 1e-8, absolute_tolerance = 0.0, max_iterations = 2000, line_search = true, linear_solver = "cholesky", cg_tolerance = 1e-6, cg_max_iterations = 500, hessian = "exact", accept_unconverged = false))]
            #[allow(clippy::too_many_arguments)]
            fn new(
                py: Python<'_>,
                tolerance: Real,
                absolute_tolerance: Real,
                max_iterations: usize,
                line_search: bool,
                linear_solver: &str,
                cg_tolerance: Real,
                cg_max_iterations: usize,
                hessian: &str,
                accept_unconverged: bool,
            ) -> PyResult<Self> {
                Ok($py(Newton::new(
                    py,
                    tolerance,
                    absolute_tolerance,
                    max_iterations,
                    line_search,
                    linear_solver,
                    cg_tolerance,
                    cg_max_iterations,
                    hessian,
                    accept_unconverged,
                )?))
            }

            /// One Newton iteration per step, full step, always accepted: the linearised
            /// method of Baraff and Witkin (1998).
            #[staticmethod]
            fn linearized() -> Self {
                $py(Newton {
                    options: NewtonOptions::linearized(),
                })
            }

            /// The options as keyword arguments.
            fn options<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                self.0.kwargs(py)
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                self.0.repr(py, $name)
            }

            fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                (PyTuple::empty(py), self.0.kwargs(py)?).into_pyobject(py)
            }

            /// Whether the method solves a system each step (True).
            #[getter]
            fn is_implicit(&self) -> bool {
                true
            }
        }
    };
}

implicit!(
    PyBackwardEuler,
    "BackwardEuler",
    "Backward Euler, M(v' - v) = dt f(x + dt v', v'), solved by Newton's method."
);
implicit!(
    PyImplicitMidpoint,
    "ImplicitMidpoint",
    "Implicit midpoint: second order and symplectic, solved by Newton's method."
);

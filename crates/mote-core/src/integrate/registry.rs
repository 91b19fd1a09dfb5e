//! The one list of integrators: the names Rust, Python, the tests and the reports use.

#[cfg(feature = "implicit")]
use super::{BackwardEuler, ImplicitMidpoint, KenCarp4, TrBdf2};
use super::{Dop853, ForwardEuler, Integrator, Rk4, SymplecticEuler, Tsit5, VelocityVerlet};

/// An integrator's entry in [`INTEGRATORS`].
#[derive(Debug, Clone, Copy)]
pub struct IntegratorInfo {
    /// The name to ask for it by (`"backward_euler"`): Python's, the reports' and the CLI's.
    pub name: &'static str,
    /// Its name in the literature (`"backward Euler"`), as [`Integrator::name`] gives it.
    pub label: &'static str,
    /// Whether it solves a system each step.
    pub implicit: bool,
    /// Whether it chooses its own steps by an error estimate ([`Integrator::is_adaptive`]).
    pub adaptive: bool,
    /// Builds it with its default options.
    pub make: fn() -> Box<dyn Integrator>,
}

/// Every integrator of this build, explicit first, each with its default options (the
/// implicit ones need the `implicit` feature); the adaptive ones (default tolerance
/// `rtol = 1e-6`, `atol = 1e-9`) after the fixed-step ones of their kind.
///
/// ```
/// use mote_core::integrate::{INTEGRATORS, by_name};
/// let names: Vec<_> = INTEGRATORS.iter().map(|i| i.name).collect();
/// assert!(names.contains(&"rk4"));
/// assert_eq!(by_name("rk4").unwrap().name(), "RK4");
/// ```
pub const INTEGRATORS: &[IntegratorInfo] = &[
    IntegratorInfo {
        name: "forward_euler",
        label: "forward Euler",
        implicit: false,
        adaptive: false,
        make: || Box::new(ForwardEuler::new()),
    },
    IntegratorInfo {
        name: "symplectic_euler",
        label: "symplectic Euler",
        implicit: false,
        adaptive: false,
        make: || Box::new(SymplecticEuler::new()),
    },
    IntegratorInfo {
        name: "velocity_verlet",
        label: "velocity Verlet",
        implicit: false,
        adaptive: false,
        make: || Box::new(VelocityVerlet::new()),
    },
    IntegratorInfo {
        name: "rk4",
        label: "RK4",
        implicit: false,
        adaptive: false,
        make: || Box::new(Rk4::new()),
    },
    IntegratorInfo {
        name: "tsit5",
        label: "Tsitouras 5(4)",
        implicit: false,
        adaptive: true,
        make: || Box::new(Tsit5::default()),
    },
    IntegratorInfo {
        name: "dop853",
        label: "Dormand-Prince 8(5,3)",
        implicit: false,
        adaptive: true,
        make: || Box::new(Dop853::default()),
    },
    #[cfg(feature = "implicit")]
    IntegratorInfo {
        name: "backward_euler",
        label: "backward Euler",
        implicit: true,
        adaptive: false,
        make: || Box::new(BackwardEuler::default()),
    },
    #[cfg(feature = "implicit")]
    IntegratorInfo {
        name: "implicit_midpoint",
        label: "implicit midpoint",
        implicit: true,
        adaptive: false,
        make: || Box::new(ImplicitMidpoint::default()),
    },
    #[cfg(feature = "implicit")]
    IntegratorInfo {
        name: "trbdf2",
        label: "TR-BDF2",
        implicit: true,
        adaptive: true,
        make: || Box::new(TrBdf2::default()),
    },
    #[cfg(feature = "implicit")]
    IntegratorInfo {
        name: "kencarp4",
        label: "KenCarp4",
        implicit: true,
        adaptive: true,
        make: || Box::new(KenCarp4::default()),
    },
];

/// The integrator called `name` in [`INTEGRATORS`], with its default options.
pub fn by_name(name: &str) -> Option<Box<dyn Integrator>> {
    INTEGRATORS
        .iter()
        .find(|i| i.name == name)
        .map(|i| (i.make)())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_the_integrators_names() {
        for info in INTEGRATORS {
            let method = (info.make)();
            assert_eq!(method.name(), info.label);
            assert_eq!(method.is_implicit(), info.implicit);
            assert_eq!(method.is_adaptive(), info.adaptive);
        }
    }
}

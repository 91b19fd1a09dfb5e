//! The one list of integrators: the names Rust, Python, the tests and the reports use.

use super::{
    AdaptiveOptions, Dop853, ForwardEuler, Integrator, Rk4, SymplecticEuler, Tsit5, VelocityVerlet,
};
#[cfg(feature = "implicit")]
use super::{BackwardEuler, ImplicitMidpoint, KenCarp4, NewtonOptions, TrBdf2};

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

/// An integrator and its options, as data: what a scene file and Python's integrator objects
/// hold, built into a stepping integrator by [`IntegratorSpec::build`].
///
/// ```
/// use mote_core::integrate::IntegratorSpec;
/// use mote_core::AdaptiveOptions;
/// let spec = IntegratorSpec::Tsit5(AdaptiveOptions::default());
/// assert_eq!((spec.name(), spec.build().name()), ("tsit5", "Tsitouras 5(4)"));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IntegratorSpec {
    /// [`ForwardEuler`].
    ForwardEuler,
    /// [`SymplecticEuler`].
    SymplecticEuler,
    /// [`VelocityVerlet`].
    VelocityVerlet,
    /// [`Rk4`].
    Rk4,
    /// [`Tsit5`] with its tolerance.
    Tsit5(AdaptiveOptions),
    /// [`Dop853`] with its tolerance.
    Dop853(AdaptiveOptions),
    /// [`BackwardEuler`] with its Newton options.
    #[cfg(feature = "implicit")]
    BackwardEuler(NewtonOptions),
    /// [`ImplicitMidpoint`] with its Newton options.
    #[cfg(feature = "implicit")]
    ImplicitMidpoint(NewtonOptions),
    /// [`TrBdf2`] with its tolerance and Newton options.
    #[cfg(feature = "implicit")]
    TrBdf2(AdaptiveOptions, NewtonOptions),
    /// [`KenCarp4`] with its tolerance and Newton options.
    #[cfg(feature = "implicit")]
    KenCarp4(AdaptiveOptions, NewtonOptions),
}

impl IntegratorSpec {
    /// The integrator called `name` in [`INTEGRATORS`], with its default options.
    pub fn by_name(name: &str) -> Option<Self> {
        let adaptive = AdaptiveOptions::default();
        #[cfg(feature = "implicit")]
        let newton = NewtonOptions::default();
        Some(match name {
            "forward_euler" => IntegratorSpec::ForwardEuler,
            "symplectic_euler" => IntegratorSpec::SymplecticEuler,
            "velocity_verlet" => IntegratorSpec::VelocityVerlet,
            "rk4" => IntegratorSpec::Rk4,
            "tsit5" => IntegratorSpec::Tsit5(adaptive),
            "dop853" => IntegratorSpec::Dop853(adaptive),
            #[cfg(feature = "implicit")]
            "backward_euler" => IntegratorSpec::BackwardEuler(newton),
            #[cfg(feature = "implicit")]
            "implicit_midpoint" => IntegratorSpec::ImplicitMidpoint(newton),
            #[cfg(feature = "implicit")]
            "trbdf2" => IntegratorSpec::TrBdf2(adaptive, newton),
            #[cfg(feature = "implicit")]
            "kencarp4" => IntegratorSpec::KenCarp4(adaptive, newton),
            _ => return None,
        })
    }

    /// Its name in [`INTEGRATORS`].
    pub fn name(&self) -> &'static str {
        match self {
            IntegratorSpec::ForwardEuler => "forward_euler",
            IntegratorSpec::SymplecticEuler => "symplectic_euler",
            IntegratorSpec::VelocityVerlet => "velocity_verlet",
            IntegratorSpec::Rk4 => "rk4",
            IntegratorSpec::Tsit5(_) => "tsit5",
            IntegratorSpec::Dop853(_) => "dop853",
            #[cfg(feature = "implicit")]
            IntegratorSpec::BackwardEuler(_) => "backward_euler",
            #[cfg(feature = "implicit")]
            IntegratorSpec::ImplicitMidpoint(_) => "implicit_midpoint",
            #[cfg(feature = "implicit")]
            IntegratorSpec::TrBdf2(..) => "trbdf2",
            #[cfg(feature = "implicit")]
            IntegratorSpec::KenCarp4(..) => "kencarp4",
        }
    }

    /// Its adaptive options, if it is adaptive.
    pub fn adaptive(&self) -> Option<AdaptiveOptions> {
        match *self {
            IntegratorSpec::Tsit5(o) | IntegratorSpec::Dop853(o) => Some(o),
            #[cfg(feature = "implicit")]
            IntegratorSpec::TrBdf2(o, _) | IntegratorSpec::KenCarp4(o, _) => Some(o),
            _ => None,
        }
    }

    /// Its Newton options, if it is implicit.
    #[cfg(feature = "implicit")]
    pub fn newton(&self) -> Option<NewtonOptions> {
        match *self {
            IntegratorSpec::BackwardEuler(n)
            | IntegratorSpec::ImplicitMidpoint(n)
            | IntegratorSpec::TrBdf2(_, n)
            | IntegratorSpec::KenCarp4(_, n) => Some(n),
            _ => None,
        }
    }

    /// The integrator, ready to step.
    pub fn build(&self) -> Box<dyn Integrator> {
        match *self {
            IntegratorSpec::ForwardEuler => Box::new(ForwardEuler::new()),
            IntegratorSpec::SymplecticEuler => Box::new(SymplecticEuler::new()),
            IntegratorSpec::VelocityVerlet => Box::new(VelocityVerlet::new()),
            IntegratorSpec::Rk4 => Box::new(Rk4::new()),
            IntegratorSpec::Tsit5(o) => Box::new(Tsit5::new(o)),
            IntegratorSpec::Dop853(o) => Box::new(Dop853::new(o)),
            #[cfg(feature = "implicit")]
            IntegratorSpec::BackwardEuler(o) => Box::new(BackwardEuler::new(o)),
            #[cfg(feature = "implicit")]
            IntegratorSpec::ImplicitMidpoint(o) => Box::new(ImplicitMidpoint::new(o)),
            #[cfg(feature = "implicit")]
            IntegratorSpec::TrBdf2(o, n) => Box::new(TrBdf2::with_newton(o, n)),
            #[cfg(feature = "implicit")]
            IntegratorSpec::KenCarp4(o, n) => Box::new(KenCarp4::with_newton(o, n)),
        }
    }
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
            let spec = IntegratorSpec::by_name(info.name).unwrap();
            assert_eq!((spec.name(), spec.build().name()), (info.name, info.label));
        }
    }
}

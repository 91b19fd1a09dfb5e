//! The mote particle-system engine: scenes of particles, gravity, drag, springs and dampers;
//! colliders with time-of-impact response; explicit and implicit integrators; energy,
//! momentum, stable-step estimates and work counters for every step; built-in accuracy
//! problems for the reports.
//!
//! Users normally depend on the `mote` crate, which re-exports this one.
//!
//! # Layers
//!
//! Each module uses only modules on floors below its own (checked by a test that reads the
//! sources):
//!
//! ```text
//! 9  report  scenefile                       the accuracy problems, work-precision; scenes
//!                                            as TOML files
//! 8  simulation                              scene + state + integrator, stepped
//! 7  stability                               stable_dt, the frequency estimate
//! 6  integrate/                              Integrator, the registry, the total force,
//!                                            the fused force sweep (threads), explicit
//!                                            methods, implicit driver, newton/
//! 5  diagnostics  contact  problems          energy and momentum; the collision pass (built
//!                                            when an integrator is prepared); ready-made
//!                                            scenes
//! 4  scene                                   plain data: particles, springs, forces,
//!                                            colliders (no derived index)
//! 3  forces/  collision/  linsolve           spring and damper kernels, the Force trait and
//!    ordering                                its Jacobians; shapes, colliders, materials;
//!                                            the block matrix (from a pair list), faer's
//!                                            Cholesky and CG; reverse Cuthill–McKee
//! 2  state                                   t, x, v
//! 1  error  stats  interrupt                 typed errors; work counters; the caller's
//!                                            check that stops a long step
//! 0  math                                    Real, Vec3, Mat3
//! ```

#![warn(missing_docs)]

#[cfg(feature = "collision")]
pub mod collision;
#[cfg(feature = "collision")]
pub(crate) mod contact;
pub mod diagnostics;
pub mod error;
pub mod forces;
pub mod integrate;
pub mod interrupt;
#[cfg(feature = "implicit")]
pub(crate) mod linsolve;
pub mod math;
pub(crate) mod ordering;
pub mod problems;
pub mod report;
pub mod scene;
#[cfg(feature = "files")]
pub mod scenefile;
pub mod simulation;
pub mod stability;
pub mod state;
pub mod stats;

#[cfg(feature = "collision")]
pub use collision::{Collider, Material, Response, Shape};
pub use diagnostics::Energy;
pub use error::{
    ForceError, ForceFault, Quantity, SceneError, SceneFileError, ShapeError, StepError,
};
pub use forces::{Coupling, Force, Jacobian};
pub use integrate::{AdaptiveOptions, ControllerState, Dop853, Tolerance, Tsit5};
#[cfg(feature = "implicit")]
pub use integrate::{
    BackwardEuler, Hessian, ImplicitMidpoint, KenCarp4, LinearSolver, NewtonOptions, TrBdf2,
};
pub use integrate::{ForwardEuler, Integrator, Rk4, SymplecticEuler, VelocityVerlet};
pub use math::{Mat3, Real, Vec3};
pub use scene::{Particle, Scene, Spring};
pub use simulation::{FailedRun, Simulation, StabilityCheck, Trajectory};
pub use stability::FrequencyEstimate;
pub use state::State;
pub use stats::StepStats;

/// The floor of each module in the diagram of the crate docs.
#[cfg(test)]
const FLOORS: [(&str, u32); 20] = [
    ("math", 0),
    ("error", 1),
    ("stats", 1),
    ("interrupt", 1),
    ("state", 2),
    ("forces", 3),
    ("collision", 3),
    ("linsolve", 3),
    ("ordering", 3),
    ("scene", 4),
    ("diagnostics", 5),
    ("contact", 5),
    ("problems", 5),
    ("integrate", 6),
    ("stability", 7),
    ("simulation", 8),
    ("report", 9),
    ("scenefile", 9),
    ("lib", 10),
    ("main", 10),
];

#[cfg(test)]
mod layers {
    use super::FLOORS;
    use std::path::Path;

    fn floor(module: &str) -> Option<u32> {
        FLOORS.iter().find(|(m, _)| *m == module).map(|&(_, f)| f)
    }

    /// Every `crate::module` a source file names outside comments and tests, by file.
    fn uses(dir: &Path, found: &mut Vec<(String, String)>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                uses(&path, found);
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap();
            for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                for (k, _) in line.match_indices("crate::") {
                    let name: String = line[k + 7..]
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    found.push((path.display().to_string(), name));
                }
            }
        }
    }

    /// The diagram in the crate docs matches the code: no module names one on its own floor
    /// or above (so there is no cycle among them).
    #[test]
    fn modules_use_only_lower_floors() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut found = Vec::new();
        uses(&src, &mut found);
        assert!(found.len() > 50, "read the sources");
        for (file, used) in found {
            let relative = Path::new(&file).strip_prefix(&src).unwrap();
            let own = relative.iter().next().unwrap().to_str().unwrap();
            let own = own.trim_end_matches(".rs");
            let Some(used_floor) = floor(&used) else {
                // A name re-exported at the crate root (`crate::Vec3`) hides its floor: only
                // the top floors may use those.
                let own_floor = floor(own).unwrap_or_else(|| panic!("{file}: no floor"));
                assert!(
                    own_floor > 6,
                    "{file} names crate::{used}: use its module's path"
                );
                continue;
            };
            if used == own {
                continue;
            }
            let own_floor = floor(own).unwrap_or_else(|| panic!("{file}: no floor"));
            assert!(
                used_floor < own_floor,
                "{file} (floor {own_floor}) uses crate::{used} (floor {used_floor})"
            );
        }
    }
}

//! The built-in accuracy problems through the Rust report API: exact solutions where there
//! are closed forms, references verified by self-convergence, and the measured orders.
// The lean build (`--no-default-features`) leaves out the tests that need the implicit or
// collision features, and some helpers with them.
#![cfg_attr(not(all(feature = "implicit", feature = "collision")), allow(unused))]

use mote::report::{self, PROBLEMS};
#[cfg(feature = "implicit")]
use mote::{BackwardEuler, ImplicitMidpoint};
use mote::{Integrator, Real, Rk4, SymplecticEuler};

/// Something that makes a fresh integrator.
type Make<'a> = &'a dyn Fn() -> Box<dyn Integrator>;

fn order(name: &str, make: Make<'_>) -> Real {
    let problem = report::problem(name).unwrap();
    let (truth, _) = problem.truth().unwrap();
    let coarse = report::measure(&problem, make, 32, 0, &truth);
    let fine = report::measure(&problem, make, 64, 0, &truth);
    (coarse.final_error / fine.final_error).log2()
}

#[test]
fn every_problem_builds_and_its_truth_is_verified() {
    for name in PROBLEMS {
        let problem = report::problem(name).unwrap();
        let (truth, reference) = problem.truth().unwrap();
        assert_eq!(truth.len(), report::SAMPLES + 1, "{name}");
        assert_eq!(
            truth[0],
            problem.scene.initial_state().positions(),
            "{name}"
        );
        match reference {
            // RK4 at the reference step and at twice it agree far below the errors a report
            // compares (measured 5e-11 on cloth-8, 6e-6 on the stiff chain relative to its 1e-5 m sag, the
            // worst; the
            // reference's own error is about 1/15 of that, fourth order).
            Some(r) => assert!(
                r.agreement < 1e-5,
                "{name}: self-convergence {:e}",
                r.agreement
            ),
            None => assert!(problem.has_exact(), "{name}"),
        }
    }
    assert!(report::problem("no such problem").is_none());
}

#[cfg(feature = "implicit")]
/// Orders on the elastic pendulum (3D, gravity, reference solution), within 0.1.
#[test]
fn measured_orders_on_the_elastic_pendulum() {
    let cases: [(Real, Make<'_>); 4] = [
        (1.0, &|| Box::new(SymplecticEuler::new())),
        (4.0, &|| Box::new(Rk4::new())),
        (1.0, &|| Box::new(BackwardEuler::default())),
        (2.0, &|| Box::new(ImplicitMidpoint::default())),
    ];
    for (expected, make) in cases {
        let measured = order("elastic_pendulum", make);
        assert!(
            (measured - expected).abs() < 0.1,
            "order {measured}, expected {expected}"
        );
    }
}

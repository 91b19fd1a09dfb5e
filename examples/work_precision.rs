//! Error against run time for every built-in problem and integrator: the table that
//! `mote report accuracy` writes, for cargo users.
//!
//! `cargo run --release --example work_precision -- [problem ...]`

use mote::integrate::INTEGRATORS;
use mote::report::{self, PROBLEMS, Run};

/// Steps per sample interval: dt = T / (20 n).
const SWEEP: [usize; 5] = [4, 16, 64, 256, 1024];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let chosen: Vec<String> = std::env::args().skip(1).collect();
    for name in PROBLEMS
        .iter()
        .filter(|n| chosen.is_empty() || chosen.iter().any(|c| c == *n))
    {
        let problem = report::problem(name).expect("a built-in problem");
        let (truth, reference) = problem.truth()?;
        match &reference {
            Some(r) => println!(
                "\n## {name} (reference: RK4 at dt = {:.2e} s, self-convergence {:.1e})",
                r.dt, r.agreement
            ),
            None => println!("\n## {name} (exact solution)"),
        }
        println!(
            "| integrator | dt [s] | final error | max error | energy drift | time [ms] | outcome |"
        );
        println!("|---|---|---|---|---|---|---|");
        for info in INTEGRATORS {
            for per_sample in SWEEP {
                let run: Run = report::measure(&problem, &info.make, per_sample, 1, &truth);
                let outcome = match (&run.failure, run.failed_at) {
                    (Some(_), Some(step)) => format!("diverged at step {step}"),
                    (Some(e), None) => e.clone(),
                    (None, _) => "ok".into(),
                };
                println!(
                    "| {} | {:.2e} | {:.2e} | {:.2e} | {:.1e} | {:.3} | {outcome} |",
                    run.integrator,
                    run.dt,
                    run.final_error,
                    run.max_error,
                    run.energy_drift,
                    run.wall.as_secs_f64() * 1e3,
                );
            }
        }
    }
    Ok(())
}

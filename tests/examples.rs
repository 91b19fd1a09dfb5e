//! The examples still run and end physically sane: each one checks its own result (a chain
//! settled at its static sag, backward Euler not gaining energy, a cloth that converged in
//! every step) and exits non-zero otherwise. `cargo test` builds them beside the tests.

use std::path::PathBuf;
use std::process::Command;

fn example(name: &str) -> PathBuf {
    // target/<profile>/deps/<this test> -> target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().join("examples");
    dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}

fn run(name: &str, args: &[&str]) -> String {
    let path = example(name);
    assert!(
        path.exists(),
        "{} not built (run through cargo test)",
        path.display()
    );
    let out = Command::new(&path).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{name} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn hanging_chain_settles() {
    assert!(run("hanging_chain", &[]).contains("static equilibrium"));
}

#[test]
fn hanging_cloth_converges_every_step() {
    let out = run("hanging_cloth", &["12", "1e4", "0.5"]);
    assert!(out.contains("lowest point"), "{out}");
}

#[test]
fn hanging_block_takes_one_factorisation_with_reuse() {
    let out = run("hanging_block", &["6", "10", "0.2"]);
    assert!(
        out.contains("reuse_factor = true") && out.contains("factorisations 1;"),
        "{out}"
    );
    assert!(out.contains("runs end"), "{out}");
}

#[test]
fn stiff_spring_shows_explicit_divergence_and_implicit_stability() {
    let out = run("stiff_spring", &[]);
    assert!(out.contains("forward Euler: step"), "{out}");
    assert!(out.contains("backward Euler: stable"), "{out}");
}

#[cfg(feature = "collision")]
#[test]
fn cloth_drapes_on_the_sphere_and_reaches_the_ground() {
    let out = run("cloth_on_sphere", &["16", "1e3", "2"]);
    assert!(out.contains("closest to the sphere"), "{out}");
}

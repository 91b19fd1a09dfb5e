//! Convergence order on the harmonic oscillator: the error of each integrator at t = 2 against
//! the exact cosine, at dt and dt/2. The measured order log2(e(dt)/e(dt/2)) must be the
//! method's (1 for the Euler variants, 2 for velocity Verlet and implicit midpoint, 4 for RK4)
//! within 0.15 — the asymptotic range is chosen so higher-order terms shift it by < 0.1.
//! (The adaptive methods' orders, with their steps forced fixed, are in `tests/adaptive.rs`.)

mod common;
use common::{Oscillator, fixed_step, run};

const T_END: f64 = 2.0;
const ORDER_TOLERANCE: f64 = 0.15;

fn error(name: &str, steps: u64) -> f64 {
    let osc = Oscillator::UNIT;
    let sim = run(osc.scene(), name, T_END, steps);
    let x = sim.state().positions()[1].x - osc.l;
    (x - osc.displacement(T_END)).abs()
}

#[test]
fn measured_orders_match_the_methods() {
    for name in fixed_step() {
        let (order, steps) = match name {
            "rk4" => (4.0, 50),
            "velocity_verlet" | "implicit_midpoint" => (2.0, 200),
            _ => (1.0, 2000),
        };
        let (coarse, fine) = (error(name, steps), error(name, 2 * steps));
        let measured = (coarse / fine).log2();
        println!("{name}: e(dt) = {coarse:.3e}, e(dt/2) = {fine:.3e}, order {measured:.3}");
        assert!(
            (measured - order).abs() < ORDER_TOLERANCE,
            "{name}: measured order {measured}, expected {order}"
        );
    }
}

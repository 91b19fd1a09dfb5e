//! Stopping a long step from outside: a check the caller installs on its thread, which the
//! engine's long loops (Newton's iterations, an adaptive method's internal steps) consult.
//! When it says no, the step fails with [`StepError::Interrupted`] and the state is left as
//! it was, as for any failed step. Python installs one that looks for Ctrl-C every 50 ms,
//! so that a Newton solve of many seconds stops when asked.
//!
//! ```
//! use mote_core::interrupt;
//! use mote_core::{BackwardEuler, StepError, problems, Simulation};
//! let mut sim = Simulation::new(problems::cloth(8, 1e3).unwrap(), BackwardEuler::default());
//! {
//!     let _stop = interrupt::Installed::new(Box::new(|| false));
//!     let stopped = sim.step(1.0 / 60.0);
//!     assert!(matches!(stopped, Err(StepError::Interrupted { steps: 0 })));
//!     assert_eq!(sim.state().step(), 0); // the step was not taken
//! }
//! sim.step(1.0 / 60.0).unwrap(); // the check is gone with its guard
//! ```
//!
//! [`StepError::Interrupted`]: crate::StepError::Interrupted

use std::cell::RefCell;

/// A check that says whether to go on.
pub type Check = Box<dyn FnMut() -> bool>;

thread_local! {
    static CHECK: RefCell<Option<Check>> = const { RefCell::new(None) };
}

/// A check installed on this thread until this guard drops (the one installed before then
/// comes back, also when unwinding from a panic).
#[must_use = "the check is removed when the guard drops"]
pub struct Installed {
    previous: Option<Check>,
}

impl Installed {
    /// Installs `check` on this thread.
    pub fn new(check: Check) -> Self {
        Installed {
            previous: CHECK.with(|c| c.borrow_mut().replace(check)),
        }
    }
}

impl Drop for Installed {
    fn drop(&mut self) {
        let previous = self.previous.take();
        CHECK.with(|c| *c.borrow_mut() = previous);
    }
}

/// Whether to go on: the installed check's answer, or true without one. The check is taken
/// out while it runs, so a check that steps a simulation itself does not see itself.
pub(crate) fn keep_going() -> bool {
    let Some(mut check) = CHECK.with(|c| c.borrow_mut().take()) else {
        return true;
    };
    let go_on = check();
    CHECK.with(|c| {
        let mut slot = c.borrow_mut();
        if slot.is_none() {
            *slot = Some(check);
        }
    });
    go_on
}

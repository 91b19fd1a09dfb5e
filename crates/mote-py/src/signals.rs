//! Long calls that Ctrl-C can stop: work runs without the GIL, and a timer thread marks every
//! [`SIGNAL_INTERVAL`] a moment to take the GIL back and check for signals.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use pyo3::prelude::*;

/// How often a long call checks for signals.
pub const SIGNAL_INTERVAL: Duration = Duration::from_millis(50);

/// Runs `work` without the GIL, handing it a `keep_going` check that costs one atomic load,
/// except every [`SIGNAL_INTERVAL`] when it takes the GIL to check for signals and says no if
/// one raised. Returns `work`'s result and the signal's exception, if any.
pub fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&mut dyn FnMut() -> bool) -> T + Send,
) -> (T, Option<PyErr>) {
    let due = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let timer = scope.spawn(|| {
            while !done.load(Ordering::Acquire) {
                std::thread::park_timeout(SIGNAL_INTERVAL);
                due.store(true, Ordering::Release);
            }
        });
        let mut interrupt = None;
        let result = py.detach(|| {
            work(&mut || {
                if !due.swap(false, Ordering::AcqRel) {
                    return true;
                }
                interrupt = Python::attach(|py| py.check_signals().err());
                interrupt.is_none()
            })
        });
        done.store(true, Ordering::Release);
        timer.thread().unpark();
        (result, interrupt)
    })
}

/// Runs `work` on a thread of its own, without the GIL, and checks for signals every
/// [`SIGNAL_INTERVAL`] while it runs: where one raises (Ctrl-C), returns its exception at once
/// and leaves `work` to finish on its thread, its result dropped. For work that cannot check
/// for signals itself (faer's ordering and symbolic factorisation when a simulation of a large
/// scene is made: 8 s for an implicit cloth-700, 70 s for cloth-1500). A panic in `work` is
/// raised again on the caller's thread.
pub fn abandonable<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    use std::sync::mpsc::{RecvTimeoutError, channel};
    let (sender, receiver) = channel();
    std::thread::Builder::new()
        .name("mote-prepare".into())
        .spawn(move || {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
            // The receiver is gone where the caller was interrupted: nothing to hand over.
            let _ = sender.send(result);
        })
        .map_err(|e| {
            pyo3::exceptions::PyRuntimeError::new_err(format!("cannot start a thread: {e}"))
        })?;
    let mut receiver = receiver;
    loop {
        // (The receiver goes into the GIL-free wait and comes back: it is not `Sync`.)
        let (received, back) =
            py.detach(move || (receiver.recv_timeout(SIGNAL_INTERVAL), receiver));
        receiver = back;
        match received {
            Ok(Ok(result)) => return Ok(result),
            Ok(Err(panic)) => std::panic::resume_unwind(panic),
            Err(RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(RecvTimeoutError::Disconnected) => {
                unreachable!("the work's thread sends before it ends")
            }
        }
    }
}

/// The engine's check for a long step (see `mote_core::interrupt`): every [`SIGNAL_INTERVAL`]
/// it takes the GIL and says no if a signal raised (Ctrl-C), so that a Newton solve of many
/// seconds stops within one iteration of being asked. Runs on the thread it is installed on.
pub fn check() -> mote_core::interrupt::Check {
    let mut last = std::time::Instant::now();
    Box::new(move || {
        if last.elapsed() < SIGNAL_INTERVAL {
            return true;
        }
        last = std::time::Instant::now();
        Python::attach(|py| py.check_signals().is_ok())
    })
}

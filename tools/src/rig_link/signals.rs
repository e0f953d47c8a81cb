//! SIGINT / SIGTERM as a flag the loops poll, so that a process on the bus finishes its
//! files and tells its peers before it exits (a SIGKILL, of course, cannot be caught:
//! that is what the amplifiers' command timeout is for).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handlers (idempotent).
pub fn install() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// A stop was requested.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

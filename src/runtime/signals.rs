//! Ctrl-C and SIGTERM, counted from the moment `iziman run` has validated its configuration
//! (before, nothing is written and the default action ends it at once): a signal is never lost
//! and never kills the process by its default action, whatever it is doing. The launcher and the
//! in-process bus look at [`count`]; a second signal asks the stop ladder to hurry.

use std::sync::Once;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNT: AtomicU32 = AtomicU32::new(0);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(_: libc::c_int) {
    // Async-signal-safe: one atomic add.
    COUNT.fetch_add(1, Ordering::SeqCst);
}

/// Installs the handler for SIGINT and SIGTERM (once per process).
pub fn install() {
    INSTALL.call_once(|| {
        for sig in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction with a handler that only touches an atomic; SA_RESTART so
            // that interrupted system calls carry on.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
                sa.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut());
            }
        }
    });
}

/// How many SIGINT and SIGTERM this process received since [`install`].
pub fn count() -> u32 {
    COUNT.load(Ordering::SeqCst)
}

/// True once a stop was asked.
pub fn interrupted() -> bool {
    count() > 0
}

//! SIGTERM / SIGINT handling shared by the binaries: the handler only sets a flag, which loops
//! poll. No allocation or locking in the handler.

use std::sync::atomic::{AtomicBool, Ordering};

static SHUTDOWN: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    SHUTDOWN.store(true, Ordering::SeqCst);
}

/// Installs the handlers.
pub fn install() -> std::io::Result<()> {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: the handler is async-signal-safe (a single atomic store).
        let r = unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
        if r == libc::SIG_ERR {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// True once a termination signal arrived.
pub fn requested() -> bool {
    SHUTDOWN.load(Ordering::SeqCst)
}

/// The flag itself, for loops that take their stop flag as a parameter instead of reading this
/// module (the daemon's servo loop).
pub fn flag() -> &'static AtomicBool {
    &SHUTDOWN
}

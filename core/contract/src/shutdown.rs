//! SIGTERM / SIGINT handling shared by the binaries (`handeyed`, `sim-plant`, `handeyectl
//! record` and `collect`, the hardware-adapter template): the handler, registered through
//! `signal-hook`, only sets one process-wide flag, which loops poll or receive as a parameter.
//! No allocation or locking in the handler (an atomic store); the handler is installed with
//! `SA_RESTART`, as `libc::signal` installed it before, so that blocking calls elsewhere are
//! resumed rather than failed with `EINTR`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

/// The signals that request a clean shutdown.
pub const SIGNALS: [i32; 2] = [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT];

static SHUTDOWN: AtomicBool = AtomicBool::new(false);
static INSTALLED: Once = Once::new();

/// Installs the handlers of [`SIGNALS`]; a later call does nothing (the first call's result
/// stands: handlers that failed to install are an error the caller already saw).
pub fn install() -> std::io::Result<()> {
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        for sig in SIGNALS {
            if let Err(e) = signal_hook::flag::register(sig, &SHUTDOWN) {
                result = Err(std::io::Error::new(
                    e.kind(),
                    format!("cannot install the handler for signal {sig}: {e}"),
                ));
                return;
            }
        }
    });
    result
}

/// True once a termination signal arrived.
pub fn requested() -> bool {
    SHUTDOWN.load(Ordering::SeqCst)
}

/// The flag itself, for loops that take their stop flag as a parameter instead of reading this
/// module (the daemon's servo loop, the plant's loops).
pub fn flag() -> &'static AtomicBool {
    &SHUTDOWN
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A SIGTERM sent to this process sets the flag instead of ending the process. (The only test
    /// in this crate that raises a signal, so no other test sees the flag set.)
    #[test]
    fn sigterm_sets_the_flag() {
        install().unwrap();
        install().unwrap();
        assert!(!requested());
        signal_hook::low_level::raise(signal_hook::consts::SIGTERM).unwrap();
        assert!(requested());
        assert!(flag().load(Ordering::SeqCst));
    }
}

//! Time sources and timed waits. The daemon and plant use CLOCK_MONOTONIC nanoseconds everywhere
//! (the wire contract's time base); tests use [`MockClock`] so that timing-dependent logic is
//! deterministic.
//!
//! The real-time loops of both processes sleep to absolute deadlines with [`sleep_until_ns`]
//! (`clock_nanosleep(TIMER_ABSTIME)`), and the daemon's frame-event wait sleeps on a descriptor
//! with [`poll_readable`] (`ppoll`); these are the only wrappers of those calls, so that both
//! loops handle interruptions the same way. None of them allocates.

use std::io;
use std::os::fd::RawFd;
use std::sync::atomic::{AtomicU64, Ordering};

/// Nanoseconds in a second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// A source of monotonic nanoseconds.
pub trait Clock {
    /// Current time in nanoseconds on this clock.
    fn now_ns(&self) -> u64;
}

/// CLOCK_MONOTONIC, the time base of every timestamp on the wire.
#[derive(Debug, Default, Clone, Copy)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// Reads CLOCK_MONOTONIC in nanoseconds (no allocation, vDSO call).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * NS_PER_S + ts.tv_nsec as u64
}

/// `ns` nanoseconds as a `timespec` (a CLOCK_MONOTONIC instant, or a duration).
pub fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / NS_PER_S) as libc::time_t,
        tv_nsec: (ns % NS_PER_S) as libc::c_long,
    }
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns`
/// (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`); returns at once when it has passed.
///
/// A signal that interrupts the sleep (`EINTR`) does not end it: the sleep is resumed to the
/// same absolute deadline, so the caller never wakes early and checks its own stop flag after
/// the deadline (at most one period later). Any other error is returned (`EINVAL` or
/// `ENOTSUP`, which a valid deadline on CLOCK_MONOTONIC does not produce on Linux); the caller
/// must not treat it as a completed sleep.
pub fn sleep_until_ns(deadline_ns: u64) -> io::Result<()> {
    let ts = timespec(deadline_ns);
    loop {
        // SAFETY: ts is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            e => return Err(io::Error::from_raw_os_error(e)),
        }
    }
}

/// Sleeps until descriptor `fd` is readable or `timeout_ns` has passed (`ppoll`, no signal
/// mask). Returns whether it is readable; an interruption by a signal (`EINTR`) returns
/// `Ok(false)`, since callers re-check their condition and wait again. A descriptor that is not
/// open is `EBADF`; other errors are returned as they are.
pub fn poll_readable(fd: RawFd, timeout_ns: u64) -> io::Result<bool> {
    let ts = timespec(timeout_ns);
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, a valid timespec, a null signal mask.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r > 0 && pfd.revents & libc::POLLNVAL != 0 {
        return Err(io::Error::from_raw_os_error(libc::EBADF));
    }
    if r >= 0 {
        return Ok(r > 0);
    }
    let e = io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EINTR) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// A clock that only moves when told to; for deterministic tests.
#[derive(Debug, Default)]
pub struct MockClock {
    now: AtomicU64,
}

impl MockClock {
    /// A mock clock starting at `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self {
            now: AtomicU64::new(start_ns),
        }
    }
    /// Moves the clock forward by `dt_ns`.
    pub fn advance(&self, dt_ns: u64) {
        self.now.fetch_add(dt_ns, Ordering::SeqCst);
    }
    /// Sets the clock to `t_ns`.
    pub fn set(&self, t_ns: u64) {
        self.now.store(t_ns, Ordering::SeqCst);
    }
}

impl Clock for MockClock {
    fn now_ns(&self) -> u64 {
        self.now.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timespec_splits_seconds_and_nanoseconds() {
        let ts = timespec(3 * NS_PER_S + 250);
        assert_eq!((ts.tv_sec, ts.tv_nsec), (3, 250));
        let ts = timespec(999_999_999);
        assert_eq!((ts.tv_sec, ts.tv_nsec), (0, 999_999_999));
    }

    #[test]
    fn sleep_until_reaches_the_deadline_and_returns_at_once_when_it_has_passed() {
        let deadline = monotonic_ns() + 2_000_000;
        sleep_until_ns(deadline).unwrap();
        assert!(monotonic_ns() >= deadline);
        // A deadline in the past (1 s after boot) returns immediately without error.
        sleep_until_ns(NS_PER_S).unwrap();
    }

    #[test]
    fn poll_readable_sees_data_and_times_out_without_it() {
        let mut fds = [0; 2];
        // SAFETY: pipe writes two descriptors into the array.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        let t0 = monotonic_ns();
        assert!(!poll_readable(fds[0], 1_000_000).unwrap());
        assert!(monotonic_ns() - t0 >= 1_000_000);
        // SAFETY: one byte from a valid buffer into the pipe's write end.
        assert_eq!(unsafe { libc::write(fds[1], [1u8].as_ptr().cast(), 1) }, 1);
        assert!(poll_readable(fds[0], NS_PER_S).unwrap());
        // SAFETY: closing the descriptors this test opened.
        unsafe {
            libc::close(fds[0]);
            libc::close(fds[1]);
        }
        // A descriptor that is not open (far above any limit, so no other test's) is an error.
        let e = poll_readable(1 << 30, 0).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::EBADF));
    }
}

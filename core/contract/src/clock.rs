//! Time sources and timed waits. The daemon and plant use CLOCK_MONOTONIC nanoseconds everywhere
//! (the wire contract's time base); tests use [`MockClock`] so that timing-dependent logic is
//! deterministic.
//!
//! The real-time loops of both processes sleep to absolute deadlines with [`sleep_until_ns`]
//! (`clock_nanosleep(TIMER_ABSTIME)`), and the daemon's frame-event wait sleeps on a descriptor
//! with [`poll_readable`] (`ppoll`); these are the only wrappers of those calls, so that both
//! loops handle interruptions the same way. None of them allocates. The system calls go through
//! `rustix` (raw system calls on Linux, the vDSO for the clock), not hand-written `libc` calls.

use rustix::event::{PollFd, PollFlags};
use rustix::time::{ClockId, Timespec};
use std::io;
use std::os::fd::BorrowedFd;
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
    let ts = rustix::time::clock_gettime(ClockId::Monotonic);
    ts.tv_sec as u64 * NS_PER_S + ts.tv_nsec as u64
}

/// `ns` nanoseconds as a `timespec` (a CLOCK_MONOTONIC instant, or a duration).
pub fn timespec(ns: u64) -> Timespec {
    Timespec {
        tv_sec: (ns / NS_PER_S) as i64,
        tv_nsec: (ns % NS_PER_S) as i64,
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
        match rustix::thread::clock_nanosleep_absolute(ClockId::Monotonic, &ts) {
            Ok(()) => return Ok(()),
            Err(rustix::io::Errno::INTR) => continue,
            Err(e) => return Err(e.into()),
        }
    }
}

/// Sleeps until descriptor `fd` is readable or `timeout_ns` has passed (`ppoll`, no signal
/// mask). Returns whether it is readable; an interruption by a signal (`EINTR`) returns
/// `Ok(false)`, since callers re-check their condition and wait again. A descriptor that is not
/// open (`POLLNVAL`) is `EBADF`; other errors are returned as they are.
pub fn poll_readable(fd: BorrowedFd<'_>, timeout_ns: u64) -> io::Result<bool> {
    let ts = timespec(timeout_ns);
    let mut fds = [PollFd::from_borrowed_fd(fd, PollFlags::IN)];
    match rustix::event::poll(&mut fds, Some(&ts)) {
        Ok(0) => Ok(false),
        Ok(_) if fds[0].revents().contains(PollFlags::NVAL) => Err(rustix::io::Errno::BADF.into()),
        Ok(_) => Ok(true),
        Err(rustix::io::Errno::INTR) => Ok(false),
        Err(e) => Err(e.into()),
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
    use std::os::fd::AsFd;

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
        let (rd, wr) = rustix::pipe::pipe().unwrap();
        let t0 = monotonic_ns();
        assert!(!poll_readable(rd.as_fd(), 1_000_000).unwrap());
        assert!(monotonic_ns() - t0 >= 1_000_000);
        assert_eq!(rustix::io::write(&wr, &[1u8]).unwrap(), 1);
        assert!(poll_readable(rd.as_fd(), NS_PER_S).unwrap());
        // A descriptor that is not open (far above any limit, so no other test's) is an error.
        // SAFETY: ppoll only passes the number to the kernel, which reports it as not open; no
        // I/O is done on it and the borrow ends with the call.
        let closed = unsafe { BorrowedFd::borrow_raw(1 << 30) };
        let e = poll_readable(closed, 0).unwrap_err();
        assert_eq!(
            e.raw_os_error(),
            Some(rustix::io::Errno::BADF.raw_os_error())
        );
    }
}

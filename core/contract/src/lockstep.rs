//! Lockstep: the plant, the daemon and a driver advance together, one physics step at a time,
//! on the plant's simulated clock, instead of against CLOCK_MONOTONIC.
//!
//! The protocol (docs/ipc.md §6): a driver publishes [`crate::ipc::Permit`]s (run steps below
//! `until_step`); for each step the plant publishes a [`crate::ipc::Tick`], the daemon runs one
//! cycle with the tick's `time_ns` as its clock and answers with the [`crate::ipc::Command`]
//! whose `send_time_ns` equals it; only then does the plant simulate the step and publish its
//! frames and ground truth. After the last permitted step the plant publishes a `Permit` on
//! `lockstep_done`. Every message is idempotent (absolute step numbers), so a lost or early one
//! is repaired by resending it; nothing depends on wall-clock timing, so two runs of one
//! scenario are identical.
//!
//! This module holds what the three parties share: the virtual time line and a [`Backoff`]
//! for waiting on a peer without monopolising one of two cores.

use crate::clock::monotonic_ns;

/// Simulated time of step 0 on the lockstep time line (ns). Fixed, so that two runs produce
/// bit-identical time stamps; non-zero, so that "0 = none" stays unambiguous on the wire.
pub const EPOCH_NS: u64 = 1_000_000_000;

/// A waiter resends its message (tick, permit) after this much wall time without an answer.
pub const RESEND_NS: u64 = 50_000_000;

/// Simulated time of `step` for physics period `period_ns`.
pub fn step_time_ns(step: u64, period_ns: u64) -> u64 {
    EPOCH_NS + step * period_ns
}

/// Waiting for a peer: spins for the first [`Backoff::SPIN_NS`], then sleeps
/// [`Backoff::SLEEP_US`] at a time. Spinning keeps a hand-off in the microseconds when the peer
/// answers at once; sleeping leaves the core to the peer (this machine has two) when it does
/// not. No allocation.
#[derive(Debug, Default, Clone, Copy)]
pub struct Backoff {
    since: u64,
}

impl Backoff {
    /// Spin phase length, ns.
    pub const SPIN_NS: u64 = 20_000;
    /// Sleep per snooze after the spin phase, µs.
    pub const SLEEP_US: u64 = 20;

    /// A fresh waiter.
    pub fn new() -> Self {
        Self { since: 0 }
    }

    /// Waits a little. Returns the wall time (CLOCK_MONOTONIC ns) since the first snooze of
    /// this wait.
    pub fn snooze(&mut self) -> u64 {
        let now = monotonic_ns();
        if self.since == 0 {
            self.since = now;
        }
        let waited = now - self.since;
        if waited < Self::SPIN_NS {
            std::hint::spin_loop();
        } else {
            std::thread::sleep(std::time::Duration::from_micros(Self::SLEEP_US));
        }
        waited
    }

    /// Starts a new wait.
    pub fn reset(&mut self) {
        self.since = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_line_and_backoff() {
        assert_eq!(step_time_ns(0, 1_000_000), EPOCH_NS);
        assert_eq!(step_time_ns(3, 1_000_000), EPOCH_NS + 3_000_000);
        let mut b = Backoff::new();
        assert_eq!(b.snooze(), 0);
        let t0 = monotonic_ns();
        while b.snooze() < 2 * Backoff::SPIN_NS {}
        assert!(monotonic_ns() - t0 >= 2 * Backoff::SPIN_NS);
        b.reset();
        assert_eq!(b.snooze(), 0);
    }
}

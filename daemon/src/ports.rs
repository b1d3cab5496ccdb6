//! What the servo loop needs from the outside world, as small traits: its clock
//! ([`ServoClock`]), the plant's streams ([`ServoPorts`]), and the source that starts a cycle in
//! each wait mode ([`WaitMode`], with [`FrameEvent`] and [`TickSource`]). The daemon implements
//! them with CLOCK_MONOTONIC and iceoryx2 (`crate::iox`); the unit tests with a mock clock and
//! scripted ports, so that the loop's timing logic is tested without real time or IPC.
//!
//! Implementations are called inside the real-time cycle: they must not allocate, lock, log or
//! block, except for the waits whose purpose is to block (sleeping to a deadline, on the frame
//! event, or between polls for a lockstep tick).

use handeye_config::daemon::Trigger;
use handeye_contract::ipc::{Command, FeatureSample, HandState, Tick};
use handeye_contract::lockstep::Backoff;
use std::io;

/// The loop's time.
pub trait ServoClock {
    /// The current time, ns (CLOCK_MONOTONIC in the daemon).
    fn now_ns(&self) -> u64;
    /// Sleeps until the absolute time `deadline_ns`; returns at once when it has passed. An
    /// error means the clock cannot sleep; the loop then brings the arm to rest and ends.
    fn sleep_until(&self, deadline_ns: u64) -> io::Result<()>;
    /// One turn of a busy wait for a frame (frame mode, polling).
    fn spin(&self);
    /// One turn of waiting for a lockstep peer ([`Backoff::snooze`] in the daemon).
    fn snooze(&self, backoff: &mut Backoff);
}

/// The plant's streams the loop reads and writes every cycle.
pub trait ServoPorts {
    /// Receives every queued feature sample and returns the newest (None when none arrived).
    fn take_feature(&mut self) -> Option<FeatureSample>;
    /// Sends a command. A failure (no room) is not retried: the next cycle sends a newer one.
    fn send(&mut self, cmd: &Command);
    /// Receives every queued hand state and returns the newest (None when none arrived, or
    /// when the daemon does not read the hand state: the default).
    fn take_hand_state(&mut self) -> Option<HandState> {
        None
    }
}

/// Frame mode, event: the plant's notification after each feature sample it publishes.
pub trait FrameEvent {
    /// Sleeps until a notification arrives or `timeout_ns` has passed, then consumes the
    /// notifications; may return early (the loop re-checks for a sample and the deadline). An
    /// error means the notification cannot be waited for; the loop then brings the arm to rest
    /// and ends.
    fn wait(&mut self, timeout_ns: u64) -> io::Result<()>;
}

/// Lockstep: the plant's ticks.
pub trait TickSource {
    /// The next queued tick, in order of arrival (None when none is queued).
    fn next_tick(&mut self) -> Option<Tick>;
}

/// What starts a cycle, chosen once at set-up from `servo.trigger` and `servo.frame_wait`
/// ([`Trigger`]); each mode owns exactly what it waits on, so that no combination of optional
/// ports has to be checked in the loop.
pub enum WaitMode<E, T> {
    /// The absolute deadline, every period.
    FixedRate,
    /// A new feature sample, noticed through the frame event; the period is a watchdog.
    FrameEvent(E),
    /// A new feature sample, noticed by polling the feature stream; the period is a watchdog.
    FramePoll,
    /// A tick from a lockstep plant, on its simulated clock.
    Lockstep(T),
}

impl<E, T> WaitMode<E, T> {
    /// The configured trigger this mode implements.
    pub fn trigger(&self) -> Trigger {
        match self {
            Self::FixedRate => Trigger::FixedRate,
            Self::FrameEvent(_) => Trigger::FrameEvent,
            Self::FramePoll => Trigger::FramePoll,
            Self::Lockstep(_) => Trigger::Lockstep,
        }
    }

    /// The wire value ([`handeye_contract::ipc::trigger`]) reported in `Status::trigger`.
    pub fn code(&self) -> u32 {
        self.trigger().code()
    }
}

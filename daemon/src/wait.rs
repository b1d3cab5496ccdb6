//! How a servo cycle starts, one function per [`WaitMode`](crate::ports::WaitMode):
//!
//! - [`fixed_rate`]: sleep until the absolute deadline;
//! - [`frame_event`]: a new feature sample, noticed by sleeping on the plant's frame event, or
//!   the deadline (the watchdog), whichever comes first;
//! - [`frame_poll`]: the same, noticed by polling the feature stream;
//! - [`tick`]: the next lockstep tick, resending the last command whenever the plant repeats
//!   the tick it answered.
//!
//! Each returns a [`Wake`]; the skip policy and the next deadline are the cycle's business
//! (`crate::cycle`). Nothing here allocates.

use crate::ports::{FrameEvent, ServoClock, ServoPorts, TickSource};
use crossbeam::channel::Sender;
use handeye_contract::ipc::{Command, FeatureSample, Status, Tick};
use handeye_contract::lockstep::Backoff;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};

/// How a cycle was started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wake {
    /// Start time of the cycle.
    pub at: u64,
    /// A new sample found while waiting (frame mode).
    pub sample: Option<FeatureSample>,
    /// Started by a frame (not by the deadline).
    pub by_frame: bool,
}

impl Wake {
    /// Started at `at` by the deadline (or a tick), with no sample in hand.
    pub fn at(at: u64) -> Self {
        Self {
            at,
            sample: None,
            by_frame: false,
        }
    }
}

/// Fixed rate: sleeps until `deadline`.
pub fn fixed_rate<C: ServoClock>(clock: &C, deadline: u64) -> io::Result<Wake> {
    clock.sleep_until(deadline)?;
    Ok(Wake::at(clock.now_ns()))
}

/// One check of the frame-mode wait: a new sample (woken by the frame), or the deadline has
/// passed (woken by the watchdog); otherwise `Err(now)`.
fn frame_or_deadline<C: ServoClock, P: ServoPorts>(
    clock: &C,
    ports: &mut P,
    deadline: u64,
) -> Result<Wake, u64> {
    if let Some(f) = ports.take_feature() {
        return Ok(Wake {
            at: clock.now_ns(),
            sample: Some(f),
            by_frame: true,
        });
    }
    let now = clock.now_ns();
    if now >= deadline {
        return Ok(Wake::at(now));
    }
    Err(now)
}

/// Frame mode, event: sleeps on the frame event until a new sample is there or `deadline`.
pub fn frame_event<C: ServoClock, P: ServoPorts, E: FrameEvent>(
    clock: &C,
    ports: &mut P,
    event: &mut E,
    deadline: u64,
) -> io::Result<Wake> {
    loop {
        match frame_or_deadline(clock, ports, deadline) {
            Ok(wake) => return Ok(wake),
            Err(now) => event.wait(deadline - now)?,
        }
    }
}

/// Frame mode, poll: spins on the feature stream until a new sample is there or `deadline`.
pub fn frame_poll<C: ServoClock, P: ServoPorts>(clock: &C, ports: &mut P, deadline: u64) -> Wake {
    loop {
        if let Ok(wake) = frame_or_deadline(clock, ports, deadline) {
            return wake;
        }
        clock.spin();
    }
}

/// What the lockstep wait needs from the loop's state.
pub struct TickWait<'s> {
    /// The step of the last tick answered (None before the first).
    pub last_step: Option<u64>,
    /// The command that answered it.
    pub last_cmd: &'s Command,
    /// The status channel, to retry a snapshot that found it full.
    pub status: &'s Sender<Status>,
    /// That snapshot.
    pub pending: &'s mut Option<Status>,
    /// Set when the daemon is to stop.
    pub stop: &'s AtomicBool,
}

/// Lockstep: waits for a tick with a step after `w.last_step`, resending `w.last_cmd` whenever
/// the tick of `last_step` comes again (the plant missed the answer) and ignoring older ones.
/// None once `w.stop` is set. A status snapshot that found the channel full is retried while
/// waiting (the run may end with it, and no further cycle would send it).
pub fn tick<C: ServoClock, P: ServoPorts, T: TickSource>(
    clock: &C,
    ports: &mut P,
    ticks: &mut T,
    w: TickWait<'_>,
) -> Option<Tick> {
    let mut backoff = Backoff::new();
    loop {
        if let Some(st) = *w.pending {
            if w.status.try_send(st).is_ok() {
                *w.pending = None;
            }
        }
        while let Some(t) = ticks.next_tick() {
            match w.last_step {
                Some(s) if t.step == s => ports.send(w.last_cmd),
                Some(s) if t.step < s => {}
                _ => return Some(t),
            }
        }
        if w.stop.load(Ordering::Relaxed) {
            return None;
        }
        clock.snooze(&mut backoff);
    }
}

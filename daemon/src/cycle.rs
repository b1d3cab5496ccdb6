//! The servo loop itself, independent of real time and IPC: [`Servo`] holds the loop's state and
//! runs one cycle per [`Servo::cycle`] call, over the traits of [`crate::ports`].
//!
//! Each cycle only: waits for its start ([`crate::wait`], by the [`WaitMode`] chosen at set-up),
//! applies the skip policy, drains client requests from a bounded channel, takes the newest
//! feature and hand state, ticks the controller, sends the command, records its latencies into preallocated
//! histograms, and hands status, samples and full histogram sets to the other threads through
//! bounded channels (`try_send`, never waiting). It reads no global: the stop flag is passed in.
//!
//! Timing by mode:
//! - **fixed-rate**: absolute deadlines, `next += period`. Overruns use the skip policy: a cycle
//!   that starts more than one period after its deadline jumps to the next future slot and
//!   counts the whole periods missed as deadline misses (and one late wake-up).
//! - **frame** (event or poll): a new sample starts the cycle; without one, the deadline does
//!   (the watchdog), so staleness is detected and rest is commanded. The next deadline is one
//!   period after this cycle's start.
//! - **lockstep**: a tick starts the cycle, whose clock is the tick's simulated time (the
//!   command's `send_time_ns`); wake-up, period and deadline figures do not apply.
//!
//! Once the stop flag is set (or the clock or frame event fails), every cycle commands rest;
//! after 20 such cycles (one in lockstep, where no further tick may come) the loop ends.

use crate::links::{ServoRequest, ServoSide};
use crate::ports::{FrameEvent, ServoClock, ServoPorts, TickSource, WaitMode};
use crate::wait::{self, TickWait, Wake};
use handeye_contract::ipc::{histogram, rest_reason, Command, CommandMode, Status};
use handeye_contract::latency::{LoopRecorder, LoopSet};
use handeye_control::controller::Controller;
use handeye_control::mapping::Mapping;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};

/// Cycles that command rest after the stop flag is set, before the loop ends.
pub const SHUTDOWN_CYCLES: u32 = 20;

/// Status snapshots go to the control thread about this often (it publishes the status topic
/// at its own rate), ns.
pub const STATUS_EVERY_NS: u64 = 5_000_000;

/// The real-time measures in force, reported in every status snapshot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtStatus {
    /// `Status::rt_flags`.
    pub flags: u32,
    /// `Status::rt_priority`.
    pub priority: u32,
    /// `Status::rt_cpu`.
    pub cpu: i32,
}

/// Everything the loop runs on, built at set-up.
pub struct Parts<'a, C, P, E, T> {
    /// Its time.
    pub clock: C,
    /// The feature and command streams.
    pub ports: P,
    /// What starts a cycle.
    pub wait: WaitMode<E, T>,
    /// The controller.
    pub controller: Controller<Mapping>,
    /// The channels to the control thread.
    pub side: ServoSide,
    /// The latency histograms.
    pub recorder: LoopRecorder,
    /// Set when the daemon is to stop (SIGTERM/SIGINT in the daemon).
    pub stop: &'a AtomicBool,
    /// Loop period, ns (> 0).
    pub period_ns: u64,
    /// For the status snapshots.
    pub rt: RtStatus,
}

/// What the loop counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Cycles run (= commands sent, resends aside).
    pub cycles: u64,
    /// Deadlines missed (whole periods skipped by late wake-ups).
    pub deadline_misses: u64,
    /// Training samples dropped because the samples channel was full.
    pub dropped_samples: u64,
}

/// The servo loop's state between cycles.
pub struct Servo<'a, C, P, E, T> {
    clock: C,
    ports: P,
    wait: WaitMode<E, T>,
    ctl: Controller<Mapping>,
    side: ServoSide,
    rec: LoopRecorder,
    stop: &'a AtomicBool,
    period: u64,
    status_every: u64,
    rt: RtStatus,
    counts: Counts,
    /// The next deadline.
    next: u64,
    prev_start: u64,
    prev_feature_seq: u64,
    shutdown_cycles: u32,
    last_tick: Option<u64>,
    tick_time: u64,
    last_cmd: Command,
    pending_status: Option<Status>,
    fault: Option<io::Error>,
}

impl<'a, C, P, E, T> Servo<'a, C, P, E, T>
where
    C: ServoClock,
    P: ServoPorts,
    E: FrameEvent,
    T: TickSource,
{
    /// The loop, ready to run: marks the servo side ready and starts the schedule now (the first
    /// deadline is one period from now, and so is the first histogram interval's start).
    pub fn new(p: Parts<'a, C, P, E, T>) -> Self {
        assert!(p.period_ns > 0, "the servo period must be positive");
        let mut rec = p.recorder;
        p.side.ready();
        let next = p.clock.now_ns() + p.period_ns;
        rec.set().start_ns = next - p.period_ns;
        Self {
            clock: p.clock,
            ports: p.ports,
            wait: p.wait,
            ctl: p.controller,
            side: p.side,
            rec,
            stop: p.stop,
            period: p.period_ns,
            status_every: (STATUS_EVERY_NS / p.period_ns).max(1),
            rt: p.rt,
            counts: Counts::default(),
            next,
            prev_start: 0,
            prev_feature_seq: 0,
            shutdown_cycles: 0,
            last_tick: None,
            tick_time: 0,
            last_cmd: Command::default(),
            pending_status: None,
            fault: None,
        }
    }

    /// Runs cycles until the loop ends (see [`Servo::cycle`]), then hands the last histogram set
    /// over. Returns the clock's or frame event's error if one ended the loop.
    pub fn run(mut self) -> io::Result<()> {
        while self.cycle() {}
        self.finish()
    }

    /// After the last cycle: hands the last, partial histogram set over; returns the error that
    /// ended the loop, if any.
    pub fn finish(self) -> io::Result<()> {
        self.rec.finish(self.clock.now_ns());
        self.fault.map_or(Ok(()), Err)
    }

    /// What the loop counted so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// The histogram set being recorded into.
    pub fn loop_set(&mut self) -> &LoopSet {
        self.rec.set()
    }

    /// The next deadline (fixed rate: the next slot; frame: the watchdog).
    pub fn next_deadline(&self) -> u64 {
        self.next
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// The ports.
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Waits for the cycle's start, by the wait mode.
    fn await_start(&mut self) -> Wake {
        let woke = match &mut self.wait {
            WaitMode::FixedRate => wait::fixed_rate(&self.clock, self.next),
            WaitMode::FrameEvent(e) => {
                wait::frame_event(&self.clock, &mut self.ports, e, self.next)
            }
            WaitMode::FramePoll => Ok(wait::frame_poll(&self.clock, &mut self.ports, self.next)),
            WaitMode::Lockstep(ticks) => {
                let w = TickWait {
                    last_step: self.last_tick,
                    last_cmd: &self.last_cmd,
                    status: &self.side.status,
                    pending: &mut self.pending_status,
                    stop: self.stop,
                };
                if let Some(t) = wait::tick(&self.clock, &mut self.ports, ticks, w) {
                    self.last_tick = Some(t.step);
                    self.tick_time = t.time_ns;
                }
                Ok(Wake::at(self.clock.now_ns()))
            }
        };
        woke.unwrap_or_else(|e| {
            self.fault = Some(e);
            Wake::at(self.clock.now_ns())
        })
    }

    /// Runs one cycle. Returns false when the loop is to end: after [`SHUTDOWN_CYCLES`] rest
    /// cycles once stopping (one in lockstep).
    pub fn cycle(&mut self) -> bool {
        let period = self.period;
        let lockstep = matches!(self.wait, WaitMode::Lockstep(_));
        let frame = matches!(self.wait, WaitMode::FrameEvent(_) | WaitMode::FramePoll);
        let wake = self.await_start();
        let woke = wake.at;
        let set = self.rec.set();
        if lockstep {
            // Neither wake-up, period nor deadlines exist on the simulated clock.
        } else if wake.by_frame {
            set.frame_cycles += 1;
        } else {
            set.record(histogram::WAKEUP, woke.saturating_sub(self.next));
            if woke > self.next + period {
                // Skip policy: jump to the next future slot, count the slots missed.
                let late = (woke - self.next) / period;
                self.counts.deadline_misses += late;
                set.deadline_misses += late;
                set.late_wakeups += 1;
                self.next += late * period;
            }
        }
        if self.prev_start != 0 && !lockstep {
            set.record(histogram::PERIOD, woke.saturating_sub(self.prev_start));
        }
        self.prev_start = woke;
        self.next = if frame {
            woke + period
        } else {
            self.next + period
        };

        while let Ok(req) = self.side.requests.try_recv() {
            match req {
                ServoRequest::SetTarget(t) => self.ctl.set_target(t),
                ServoRequest::Stop => self.ctl.stop(),
                ServoRequest::Collect { count, seed } => self.ctl.start_collect(count, seed),
                ServoRequest::ResetAdaptation => {
                    self.ctl.reset_adaptation();
                }
            }
        }
        let shutting_down = self.stop.load(Ordering::Relaxed) || self.fault.is_some();
        if shutting_down {
            self.ctl.stop();
        }
        let read_at = self.clock.now_ns();
        let newest = self.ports.take_feature().or(wake.sample);
        if let Some(h) = self.ports.take_hand_state() {
            self.ctl.hand_state(&h);
        }
        let now = if lockstep {
            self.tick_time
        } else {
            self.clock.now_ns()
        };
        let out = self.ctl.tick(now, newest.as_ref());
        let (accel, mode) = if shutting_down {
            ([0.0; 3], CommandMode::Rest)
        } else {
            (out.accel, out.mode)
        };
        let cmd = Command {
            seq: self.counts.cycles + 1,
            feature_seq: out.feature_seq,
            feature_capture_time_ns: out.feature_capture_time_ns,
            send_time_ns: now,
            accel,
            mode: mode as u32,
            regime: out.regime,
            input_seq: out.input_seq,
            target: out.target.unwrap_or([0.0; 3]),
            target_set: u32::from(out.target.is_some()),
            hand_seq: out.hand_seq,
        };
        self.ports.send(&cmd);
        self.last_cmd = cmd;
        let sent = self.clock.now_ns();
        let set = self.rec.set();
        set.record(histogram::COMPUTE, sent.saturating_sub(read_at));
        if out.feature_seq != self.prev_feature_seq && out.feature_seq != 0 {
            set.record(
                histogram::FEATURE_AGE,
                now.saturating_sub(out.feature_capture_time_ns),
            );
            // The part of that age the bridge link added (contract 9; 0 from a local plant,
            // which leaves the histogram empty).
            if let Some(f) = newest
                .as_ref()
                .filter(|f| f.seq == out.feature_seq && f.link_latency_ns != 0)
            {
                set.record(histogram::LINK, u64::from(f.link_latency_ns));
            }
            self.prev_feature_seq = out.feature_seq;
        }
        self.counts.cycles += 1;
        set.cycles += 1;
        let cycles = self.counts.cycles;
        self.side.heartbeat.store(cycles, Ordering::Relaxed);
        if let Some(s) = out.sample {
            if self.side.samples.try_send(s).is_err() {
                self.counts.dropped_samples += 1;
            }
        }
        if cycles.is_multiple_of(self.status_every)
            || shutting_down
            || self.pending_status.is_some()
        {
            let mut st = self.ctl.status();
            st.cycles = cycles;
            st.deadline_misses = self.counts.deadline_misses;
            st.rt_flags = self.rt.flags;
            st.rt_priority = self.rt.priority;
            st.rt_cpu = self.rt.cpu;
            st.trigger = self.wait.code();
            st.dropped = self.counts.dropped_samples;
            if shutting_down {
                st.rest_reason = rest_reason::SHUTDOWN;
            }
            // A full channel (the control thread is behind) keeps the snapshot for a retry:
            // snapshots supersede each other, so only the newest matters.
            self.pending_status = self.side.status.try_send(st).err().map(|e| e.into_inner());
        }
        self.rec.end_cycle(sent);
        if shutting_down {
            self.shutdown_cycles += 1;
            // In lockstep no further tick may come: one rest command is the last word.
            if self.shutdown_cycles >= SHUTDOWN_CYCLES || lockstep {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests;

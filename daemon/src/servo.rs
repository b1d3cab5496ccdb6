//! The servo thread: the real-time loop.
//!
//! Setup (real-time measures, node, ports, controller, histograms) happens before the loop. Each
//! cycle then only: waits for its start (see below), drains client requests from a bounded
//! channel, takes the newest feature, ticks the controller, sends the command, records its
//! latencies into preallocated histograms, and hands status, samples and full histogram sets
//! to the other threads through bounded channels (`try_send`, never waiting).
//!
//! What starts a cycle (`servo.trigger`):
//! - **fixed-rate**: the absolute CLOCK_MONOTONIC deadline (`clock_nanosleep` TIMER_ABSTIME,
//!   `next += period`). Overruns use the skip policy: jump to the next future slot, count the
//!   missed slots as deadline misses.
//! - **frame**: a new feature sample, noticed by sleeping on the plant's `frame_event`
//!   notification (`frame_wait = "event"`, `ppoll` on the listener's file descriptor with a
//!   timeout) or by busy-polling the subscriber (`"poll"`). The period stays as a watchdog: when
//!   no frame arrives within one period of the previous cycle's start, a cycle runs anyway, so
//!   staleness is detected and rest is commanded.
//! - **lockstep**: a [`Tick`] from a lockstep plant (`sim-plant --lockstep`). The cycle's clock
//!   is the tick's simulated time, the command answers it (`send_time_ns = tick.time_ns`), and a
//!   repeated tick makes the loop resend its last command. Deterministic, for scenario runs and
//!   replays (`handeye_contract::lockstep`); wake-up, period and deadline figures do not apply.

use crate::control::{ServoRequest, ServoSide};
use crate::rt;
use anyhow::Context;
use handeye_config::daemon::{DaemonConfig, FrameWait, Trigger};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, histogram, qos, rest_reason, service, Command, CommandMode, FeatureSample, Tick,
};
use handeye_contract::latency::LoopRecorder;
use handeye_contract::lockstep::Backoff;
use handeye_contract::shutdown as signals;
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::mapping::Mapping;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::sync::atomic::Ordering;

type FeatureSub = Subscriber<ipc::IoxService, FeatureSample, ()>;
type TickSub = Subscriber<ipc::IoxService, Tick, ()>;
type CommandPub = iceoryx2::port::publisher::Publisher<ipc::IoxService, Command, ()>;

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns`.
fn sleep_until(t_ns: u64) {
    let ts = timespec(t_ns);
    loop {
        // SAFETY: valid timespec; null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

/// How a cycle was started.
struct Wake {
    /// Start time of the cycle.
    at: u64,
    /// A new sample found while waiting (frame mode).
    sample: Option<FeatureSample>,
    /// Started by a frame (not by the deadline).
    by_frame: bool,
}

/// One check of the frame-mode wait: a new sample (woken by the frame), or the deadline has
/// passed (woken by the watchdog); otherwise `Err(now)`.
fn frame_or_deadline(sub: &FeatureSub, deadline: u64) -> Result<Wake, u64> {
    if let Some(f) = ipc::take_newest(sub) {
        return Ok(Wake {
            at: monotonic_ns(),
            sample: Some(f),
            by_frame: true,
        });
    }
    let now = monotonic_ns();
    if now >= deadline {
        return Ok(Wake {
            at: now,
            sample: None,
            by_frame: false,
        });
    }
    Err(now)
}

/// Frame mode, event: sleeps on the listener until a new sample is there or `deadline`.
fn wait_event(
    listener: &Listener<ipc::IoxService>,
    fd: i32,
    sub: &FeatureSub,
    deadline: u64,
) -> Wake {
    loop {
        let now = match frame_or_deadline(sub, deadline) {
            Ok(wake) => return wake,
            Err(now) => now,
        };
        let ts = timespec(deadline - now);
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if r > 0 {
            // Drain the notifications; the sample itself is taken at the top of the loop.
            let _ = listener.try_wait(|_| {});
        }
    }
}

/// Frame mode, poll: spins on the subscriber until a new sample is there or `deadline`.
fn wait_poll(sub: &FeatureSub, deadline: u64) -> Wake {
    loop {
        if let Ok(wake) = frame_or_deadline(sub, deadline) {
            return wake;
        }
        std::hint::spin_loop();
    }
}

/// Lockstep: waits for a tick with a step after `last_step`, resending `last_cmd` whenever the
/// tick of `last_step` comes again (the plant missed the answer). None once shutdown is
/// requested.
/// A status snapshot that found the channel full is retried while waiting (the run may end
/// with it, and no further cycle would send it).
fn wait_tick(
    ticks: &TickSub,
    publisher: &CommandPub,
    last_step: Option<u64>,
    last_cmd: &Command,
    side: &ServoSide,
    pending: &mut Option<handeye_contract::ipc::Status>,
) -> Option<Tick> {
    let mut backoff = Backoff::new();
    loop {
        if let Some(st) = *pending {
            if side.status.try_send(st).is_ok() {
                *pending = None;
            }
        }
        while let Ok(Some(t)) = ticks.receive() {
            let t = *t;
            match last_step {
                Some(s) if t.step == s => {
                    let _ = publisher.send_copy(*last_cmd);
                }
                Some(s) if t.step < s => {}
                _ => return Some(t),
            }
        }
        if signals::requested() {
            return None;
        }
        backoff.snooze();
    }
}

/// Runs the loop until shutdown is requested. `process_rt_flags` are the process-wide
/// real-time measures in force (memory lock, DMA latency).
pub fn run(
    cfg: DaemonConfig,
    net: Option<Mapping>,
    side: ServoSide,
    mut rec: LoopRecorder,
    process_rt_flags: u32,
) -> anyhow::Result<()> {
    let thread_rt = rt::setup_servo_thread(&cfg.rt);
    let rt_flags = process_rt_flags | thread_rt.flags;
    eprintln!(
        "handeyed: servo thread: {}; trigger {}",
        rt::describe(rt_flags, thread_rt.priority, thread_rt.cpu),
        ipc::trigger::name(cfg.trigger.code())
    );
    let node = cfg.ipc.node("handeyed_servo").context("servo node")?;
    let features =
        ipc::open_stream::<FeatureSample>(&node, &cfg.ipc, service::FEATURES, qos::LATEST_BUFFER)?;
    let commands =
        ipc::open_stream::<Command>(&node, &cfg.ipc, service::COMMANDS, qos::LATEST_BUFFER)?;
    let sub = features
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .map_err(|e| anyhow::anyhow!("feature subscriber: {e:?}"))?;
    let publisher = commands
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("command publisher: {e:?}"))?;
    let listener = match cfg.trigger {
        Trigger::Frame(FrameWait::Event) => Some(
            ipc::open_frame_event(&node, &cfg.ipc)?
                .listener_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("frame event listener: {e:?}"))?,
        ),
        _ => None,
    };
    let ticks = match cfg.trigger {
        Trigger::Lockstep => Some(
            ipc::open_stream::<Tick>(&node, &cfg.ipc, service::LOCKSTEP_TICK, qos::LATEST_BUFFER)?
                .subscriber_builder()
                .buffer_size(qos::OBSERVER_BUFFER)
                .create()
                .map_err(|e| anyhow::anyhow!("lockstep tick subscriber: {e:?}"))?,
        ),
        _ => None,
    };
    // SAFETY: the descriptor stays valid while the listener lives (to the end of this function).
    let listener_fd = listener
        .as_ref()
        .map(|l| unsafe { l.file_descriptor().native_handle() });
    let mut ctl = Controller::new(ControllerParams::from(&cfg), net);
    let period = cfg.period_ns;
    let trigger = cfg.trigger;
    // Snapshots to the control thread every ~5 ms (it publishes the status topic at its own rate).
    let status_every = (5_000_000 / period).max(1);
    let mut cycles: u64 = 0;
    let mut misses: u64 = 0;
    let mut seq: u64 = 0;
    let mut dropped: u64 = 0;
    let mut shutdown_cycles: u32 = 0;
    let mut prev_start: u64 = 0;
    let mut prev_feature_seq: u64 = 0;
    let lockstep = trigger == Trigger::Lockstep;
    let mut last_tick: Option<u64> = None;
    let mut tick_time: u64 = 0;
    let mut last_cmd = Command::default();
    let mut pending_status = None;
    side.ready();
    let mut next = monotonic_ns() + period;
    rec.set().start_ns = next - period;
    loop {
        let wake = match (trigger, listener.as_ref(), listener_fd, ticks.as_ref()) {
            (Trigger::Lockstep, _, _, Some(t)) => {
                if let Some(tick) = wait_tick(
                    t,
                    &publisher,
                    last_tick,
                    &last_cmd,
                    &side,
                    &mut pending_status,
                ) {
                    last_tick = Some(tick.step);
                    tick_time = tick.time_ns;
                }
                Wake {
                    at: monotonic_ns(),
                    sample: None,
                    by_frame: false,
                }
            }
            (Trigger::Frame(FrameWait::Event), Some(l), Some(fd), _) => {
                wait_event(l, fd, &sub, next)
            }
            (Trigger::Frame(_), _, _, _) => wait_poll(&sub, next),
            _ => {
                sleep_until(next);
                Wake {
                    at: monotonic_ns(),
                    sample: None,
                    by_frame: false,
                }
            }
        };
        let woke = wake.at;
        let set = rec.set();
        if lockstep {
            // Neither wake-up, period nor deadlines exist on the simulated clock.
        } else if wake.by_frame {
            set.frame_cycles += 1;
        } else {
            set.record(histogram::WAKEUP, woke.saturating_sub(next));
            if woke > next + period {
                let late = (woke - next) / period;
                misses += late;
                set.deadline_misses += late;
                set.late_wakeups += 1;
                next += late * period;
            }
        }
        if prev_start != 0 && !lockstep {
            set.record(histogram::PERIOD, woke.saturating_sub(prev_start));
        }
        prev_start = woke;
        next = match trigger {
            Trigger::FixedRate | Trigger::Lockstep => next + period,
            Trigger::Frame(_) => woke + period,
        };

        while let Ok(req) = side.requests.try_recv() {
            match req {
                ServoRequest::SetTarget(t) => ctl.set_target(t),
                ServoRequest::Stop => ctl.stop(),
                ServoRequest::Collect { count, seed } => ctl.start_collect(count, seed),
            }
        }
        let shutting_down = signals::requested();
        if shutting_down {
            ctl.stop();
        }
        let read_at = monotonic_ns();
        let newest = ipc::take_newest(&sub).or(wake.sample);
        let now = if lockstep { tick_time } else { monotonic_ns() };
        let out = ctl.tick(now, newest.as_ref());
        seq += 1;
        let (accel, mode) = if shutting_down {
            ([0.0; 3], CommandMode::Rest)
        } else {
            (out.accel, out.mode)
        };
        let cmd = Command {
            seq,
            feature_seq: out.feature_seq,
            feature_capture_time_ns: out.feature_capture_time_ns,
            send_time_ns: now,
            accel,
            mode: mode as u32,
            regime: out.regime,
            input_seq: out.input_seq,
            target: out.target.unwrap_or([0.0; 3]),
            target_set: u32::from(out.target.is_some()),
            reserved: 0,
        };
        // A failed send (no room) is not retried: the next cycle sends a newer command.
        let _ = publisher.send_copy(cmd);
        last_cmd = cmd;
        let sent = monotonic_ns();
        let set = rec.set();
        set.record(histogram::COMPUTE, sent.saturating_sub(read_at));
        if out.feature_seq != prev_feature_seq && out.feature_seq != 0 {
            set.record(
                histogram::FEATURE_AGE,
                now.saturating_sub(out.feature_capture_time_ns),
            );
            prev_feature_seq = out.feature_seq;
        }
        cycles += 1;
        set.cycles += 1;
        side.heartbeat.store(cycles, Ordering::Relaxed);
        if let Some(s) = out.sample {
            if side.samples.try_send(s).is_err() {
                dropped += 1;
            }
        }
        if cycles.is_multiple_of(status_every) || shutting_down || pending_status.is_some() {
            let mut st = ctl.status();
            st.cycles = cycles;
            st.deadline_misses = misses;
            st.rt_flags = rt_flags;
            st.rt_priority = thread_rt.priority;
            st.rt_cpu = thread_rt.cpu;
            st.trigger = trigger.code();
            st.dropped = dropped;
            if shutting_down {
                st.rest_reason = rest_reason::SHUTDOWN;
            }
            // A full channel (the control thread is behind) keeps the snapshot for a retry:
            // snapshots supersede each other, so only the newest matters.
            pending_status = side.status.try_send(st).err().map(|e| e.into_inner());
        }
        rec.end_cycle(sent);
        if shutting_down {
            shutdown_cycles += 1;
            // In lockstep no further tick may come: one rest command is the last word.
            if shutdown_cycles >= 20 || lockstep {
                break;
            }
        }
    }
    rec.finish(monotonic_ns());
    Ok(())
}

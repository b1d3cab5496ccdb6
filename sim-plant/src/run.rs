//! The real-time loop: IPC set-up, the fixed-rate physics schedule and publishing.
//!
//! Timing: the loop sleeps to absolute CLOCK_MONOTONIC deadlines with
//! `clock_nanosleep(TIMER_ABSTIME)` and advances them by `next += period`, so it never drifts.
//! Each physics step is stamped with its own deadline (the simulated instant on the monotonic
//! time line), so capture times are exact like a hardware-triggered camera's, whatever the wake-up
//! jitter of this process. The simulated world does not pause when the process is late: overdue
//! steps are run back to back to catch up (up to [`MAX_CATCH_UP`] at once); only beyond that are
//! slots skipped and counted as deadline misses.
//!
//! The plant reads nothing from the daemon but [`Command`]s. After publishing each feature sample
//! it notifies the `frame_event` service (which wakes a daemon in frame-triggered mode). It
//! measures the end-to-end latency of each answered frame (capture → command received, see
//! [`crate::latency`]) and publishes it once a second on `plant_latency` from a reporting
//! thread. Nothing in the loop allocates or prints.

use crate::latency::E2e;
use crate::sim::Plant;
use anyhow::{anyhow, Context, Result};
use handeye_core::clock::{monotonic_ns, Clock};
use handeye_core::config::plant::PlantConfig;
use handeye_core::ipc::{self, qos, service, Command, FeatureSample, GroundTruth};
use std::sync::atomic::{AtomicBool, Ordering};

/// Most overdue steps simulated back to back before slots are skipped instead.
pub const MAX_CATCH_UP: u64 = 200;

/// The simulated instant of the step being run, on the CLOCK_MONOTONIC time line.
struct StepClock(u64);

impl Clock for StepClock {
    fn now_ns(&self) -> u64 {
        self.0
    }
}

/// What a run did, reported on exit.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunStats {
    /// Physics steps simulated.
    pub steps: u64,
    /// Camera frames captured.
    pub frames: u64,
    /// Physics slots skipped because the loop fell more than [`MAX_CATCH_UP`] steps behind.
    pub deadline_misses: u64,
    /// Steps run late (caught up back to back after a late wake-up).
    pub late_steps: u64,
    /// Commands refused as malformed.
    pub rejected_commands: u64,
    /// Frames lost from a full latency ring (always 0 unless the ring is mis-sized).
    pub dropped_frames: u64,
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns`; returns early if `stop` is set
/// by a signal. Returns immediately when the deadline has passed.
fn sleep_until(deadline_ns: u64, stop: &AtomicBool) -> Result<()> {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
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
            libc::EINTR if stop.load(Ordering::Relaxed) => return Ok(()),
            libc::EINTR => continue,
            e => {
                return Err(std::io::Error::from_raw_os_error(e))
                    .context("clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) failed")
            }
        }
    }
}

/// Runs the plant until `stop` is set or `duration_ns` (wall clock) has passed.
pub fn run(cfg: &PlantConfig, stop: &AtomicBool, duration_ns: Option<u64>) -> Result<RunStats> {
    let settings = &cfg.ipc;
    let node = settings.node("sim-plant")?;
    let features =
        ipc::open_stream::<FeatureSample>(&node, settings, service::FEATURES, qos::LATEST_BUFFER)?;
    let truth = ipc::open_stream::<GroundTruth>(
        &node,
        settings,
        service::GROUND_TRUTH,
        qos::LATEST_BUFFER,
    )?;
    let commands =
        ipc::open_stream::<Command>(&node, settings, service::COMMANDS, qos::LATEST_BUFFER)?;
    let feature_pub = features
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot create the features publisher: {e:?}"))?;
    let truth_pub = truth
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot create the ground-truth publisher: {e:?}"))?;
    let command_sub = commands
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .map_err(|e| anyhow!("cannot create the commands subscriber: {e:?}"))?;
    let frame_notifier = ipc::open_frame_event(&node, settings)?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("cannot create the frame-event notifier: {e:?}"))?;
    let (mut e2e, e2e_peer) = E2e::new(monotonic_ns());
    let reporter = crate::latency::spawn_reporter(settings.clone(), e2e_peer)?;

    let mut plant = Plant::new(cfg);
    eprintln!(
        "sim-plant: serving on prefix {} at {} Hz physics, {} Hz camera",
        settings.service_prefix, cfg.physics.rate_hz, cfg.camera.rate_hz
    );

    let start = monotonic_ns();
    let end = duration_ns.map(|d| start.saturating_add(d));
    let period = cfg.physics.period_ns();
    let mut next = start;
    let mut misses = 0u64;
    let mut late_steps = 0u64;
    'outer: while !stop.load(Ordering::Relaxed) {
        sleep_until(next, stop)?;
        let now = monotonic_ns();
        if stop.load(Ordering::Relaxed) || end.is_some_and(|e| now >= e) {
            break;
        }
        let overdue = now.saturating_sub(next) / period;
        if overdue > MAX_CATCH_UP {
            let skip = overdue - MAX_CATCH_UP;
            misses += skip;
            next += skip * period;
        }
        // Run every step whose deadline has passed, each stamped with its own deadline.
        let mut ran = 0u64;
        while next <= now {
            // Newest command wins; each one received is checked for end-to-end latency.
            let mut command = None;
            let receipt = monotonic_ns();
            while let Ok(Some(c)) = command_sub.receive() {
                e2e.on_command(&c, receipt);
                command = Some(*c);
            }
            if let Some(gt) = plant.step(&StepClock(next), command.as_ref()) {
                truth_pub
                    .send_copy(gt)
                    .map_err(|e| anyhow!("cannot publish ground truth: {e:?}"))?;
            }
            while let Some(f) = plant.pop_due() {
                feature_pub
                    .send_copy(f)
                    .map_err(|e| anyhow!("cannot publish a feature sample: {e:?}"))?;
                // A daemon that waits for frames wakes now; without listeners this is a no-op.
                let _ = frame_notifier.notify();
            }
            next += period;
            ran += 1;
            if stop.load(Ordering::Relaxed) {
                break 'outer;
            }
        }
        late_steps += ran.saturating_sub(1);
        e2e.end_step(monotonic_ns());
    }
    e2e.finish(monotonic_ns());
    match reporter.join() {
        Ok(r) => r?,
        Err(_) => return Err(anyhow!("the latency reporting thread panicked")),
    }

    Ok(RunStats {
        steps: plant.steps(),
        frames: plant.camera.frames(),
        deadline_misses: misses,
        late_steps,
        rejected_commands: plant.watchdog.rejected(),
        dropped_frames: plant.camera.queue().dropped(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_the_past_returns_at_once() {
        let stop = AtomicBool::new(false);
        let t0 = monotonic_ns();
        sleep_until(t0.saturating_sub(1_000_000), &stop).unwrap();
        sleep_until(t0 + 2_000_000, &stop).unwrap();
        let dt = monotonic_ns() - t0;
        assert!((2_000_000..200_000_000).contains(&dt), "{dt}");
    }
}

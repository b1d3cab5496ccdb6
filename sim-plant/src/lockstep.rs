//! Lockstep mode (`sim-plant --lockstep`): the plant advances one physics step only when the
//! daemon's command for that step has arrived, on a simulated clock, as fast as the two
//! processes can exchange messages. Same plant code as the real-time loop ([`crate::sim::Plant`]),
//! same daemon code; only the clock differs. The protocol is in [`handeye_contract::lockstep`] and
//! docs/ipc.md §6.
//!
//! Per step `k` (simulated time `EPOCH + k·dt`):
//! 1. wait until a driver's [`Permit`] allows step `k` (unless `free`);
//! 2. every `every` steps: publish [`Tick`] `k`, wait for the [`Command`] with
//!    `send_time_ns` equal to its time (resending the tick every [`RESEND_NS`] of wall time);
//! 3. simulate the step with that command, publish the ground truth and the frames due;
//! 4. after the last permitted step, publish `Permit { until_step: k + 1 }` on `lockstep_done`.
//!
//! A frame captured at step `k` is published after step `k`, so the daemon first sees it in
//! the cycle of step `k + 1` (plus the configured camera latency).

use crate::run::RunStats;
use crate::sim::Plant;
use anyhow::{anyhow, Context, Result};
use handeye_config::plant::PlantConfig;
use handeye_contract::clock::{monotonic_ns, Clock};
use handeye_contract::ipc::{
    self, qos, service, Command, FeatureSample, GroundTruth, HandState, Permit, Tick,
};
use handeye_contract::lockstep::{step_time_ns, Backoff, RESEND_NS};
use std::sync::atomic::{AtomicBool, Ordering};

/// How the lockstep plant is paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Ask the daemon for a command every this many physics steps (physics rate / daemon rate).
    pub every: u64,
    /// Run without a driver: every step is permitted.
    pub free: bool,
    /// Stop after this many steps (None: until stopped).
    pub max_steps: Option<u64>,
}

struct SimClock(u64);

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.0
    }
}

/// Runs the plant in lockstep until `stop` is set or `opts.max_steps` have run.
pub fn run(cfg: &PlantConfig, stop: &AtomicBool, opts: Options) -> Result<RunStats> {
    if opts.every == 0 {
        return Err(anyhow!("--lockstep-every must be at least 1"));
    }
    let settings = &cfg.ipc;
    let node = settings.node("sim-plant")?;
    let feature_pub =
        ipc::open_stream::<FeatureSample>(&node, settings, service::FEATURES, qos::LATEST_BUFFER)?
            .publisher_builder()
            .create()
            .context("cannot create the features publisher")?;
    let truth_pub = ipc::open_stream::<GroundTruth>(
        &node,
        settings,
        service::GROUND_TRUTH,
        qos::LATEST_BUFFER,
    )?
    .publisher_builder()
    .create()
    .context("cannot create the ground-truth publisher")?;
    let hand_pub =
        ipc::open_stream::<HandState>(&node, settings, service::HAND_STATE, qos::LATEST_BUFFER)?
            .publisher_builder()
            .create()
            .context("cannot create the hand-state publisher")?;
    let command_sub =
        ipc::open_stream::<Command>(&node, settings, service::COMMANDS, qos::LATEST_BUFFER)?
            .subscriber_builder()
            .buffer_size(qos::OBSERVER_BUFFER)
            .create()
            .context("cannot create the commands subscriber")?;
    let tick_pub =
        ipc::open_stream::<Tick>(&node, settings, service::LOCKSTEP_TICK, qos::LATEST_BUFFER)?
            .publisher_builder()
            .create()
            .context("cannot create the tick publisher")?;
    let permit_sub = ipc::open_stream::<Permit>(
        &node,
        settings,
        service::LOCKSTEP_PERMIT,
        qos::LATEST_BUFFER,
    )?
    .subscriber_builder()
    .buffer_size(qos::LATEST_BUFFER)
    .create()
    .context("cannot create the permit subscriber")?;
    let done_pub =
        ipc::open_stream::<Permit>(&node, settings, service::LOCKSTEP_DONE, qos::LATEST_BUFFER)?
            .publisher_builder()
            .create()
            .context("cannot create the done publisher")?;

    let mut plant = Plant::new(cfg);
    let period = cfg.physics.period_ns();
    eprintln!(
        "sim-plant: lockstep on prefix {} at {} Hz physics (a command every {} steps), {} Hz camera{}",
        settings.service_prefix,
        cfg.physics.rate_hz,
        opts.every,
        cfg.camera.rate_hz,
        if opts.free { ", free-running" } else { ", paced by a driver" }
    );
    let mut until: u64 = if opts.free { u64::MAX } else { 0 };
    let mut k: u64 = 0;
    let mut backoff = Backoff::new();
    'steps: while !stop.load(Ordering::Relaxed) && opts.max_steps.is_none_or(|m| k < m) {
        // 1. Permission.
        backoff.reset();
        while k >= until {
            while let Ok(Some(p)) = permit_sub.receive() {
                until = until.max(p.until_step);
            }
            if k < until {
                break;
            }
            if stop.load(Ordering::Relaxed) {
                break 'steps;
            }
            backoff.snooze();
        }
        let t = step_time_ns(k, period);
        // The arm's state at the start of the step, before the tick, so that the daemon's
        // cycle for this step sees it (contract 6).
        if let Some(h) = crate::hardware::ArmSide::hand_state(&mut plant, t) {
            hand_pub
                .send_copy(h)
                .context("cannot publish the hand state")?;
        }
        // 2. The command for this step.
        let command = if k.is_multiple_of(opts.every) {
            let tick = Tick {
                step: k,
                time_ns: t,
            };
            tick_pub.send_copy(tick).context("cannot publish a tick")?;
            let mut sent_at = monotonic_ns();
            backoff.reset();
            loop {
                let mut found = None;
                while let Ok(Some(c)) = command_sub.receive() {
                    if c.send_time_ns == t {
                        found = Some(*c);
                    }
                }
                if found.is_some() {
                    break found;
                }
                if stop.load(Ordering::Relaxed) {
                    break 'steps;
                }
                backoff.snooze();
                if monotonic_ns() - sent_at > RESEND_NS {
                    let _ = tick_pub.send_copy(tick);
                    sent_at = monotonic_ns();
                }
            }
        } else {
            None
        };
        // 3. The step itself.
        if let Some(gt) = plant.step(&SimClock(t), command.as_ref()) {
            truth_pub
                .send_copy(gt)
                .context("cannot publish ground truth")?;
        }
        while let Some(f) = plant.pop_due() {
            feature_pub
                .send_copy(f)
                .context("cannot publish a feature sample")?;
        }
        k += 1;
        // 4. Progress.
        if k == until {
            done_pub
                .send_copy(Permit {
                    until_step: k,
                    time_ns: step_time_ns(k, period),
                })
                .context("cannot publish lockstep progress")?;
        }
    }
    Ok(RunStats {
        steps: plant.steps(),
        frames: plant.camera.frames(),
        deadline_misses: 0,
        late_steps: 0,
        rejected_commands: plant.watchdog.rejected(),
        dropped_frames: plant.camera.queue().dropped(),
        lost_frames: plant.camera.lost(),
        answer_probe: None,
    })
}

//! The real-time loop: IPC set-up, the fixed-rate schedule and publishing, generic over the
//! hardware boundary of [`crate::hardware`].
//!
//! Timing: the loop sleeps to absolute CLOCK_MONOTONIC deadlines with
//! `clock_nanosleep(TIMER_ABSTIME)` and advances them by `next += period`, so it never drifts.
//! Each control cycle is stamped with its own deadline (for the simulation, the simulated instant
//! on the monotonic time line), so capture times are exact like a hardware-triggered camera's,
//! whatever the wake-up jitter of this process. The simulated world does not pause when the
//! process is late: overdue cycles are run back to back to catch up (up to [`MAX_CATCH_UP`] at
//! once); only beyond that are slots skipped and counted as deadline misses. A real rig sets
//! [`LoopParams::max_catch_up`] to 0: after a late wake-up it runs one cycle and counts the
//! slots it skipped.
//!
//! The plant reads nothing from the daemon but [`Command`]s. After publishing each feature sample
//! it notifies the `frame_event` service (which wakes a daemon in frame-triggered mode). It
//! measures the end-to-end latency of each answered frame (capture → command received, see
//! [`crate::latency`]) and publishes it once a second on `plant_latency` from a reporting
//! thread. Nothing in the loop allocates or prints.
//!
//! [`run`] runs the simulation ([`Plant`]); [`run_rig`] runs any `ArmSide + CameraSide`. The
//! loop itself ([`serve`]) is generic over its ports ([`Wire`]) and its time ([`Timer`]) too, so
//! that its logic is unit-tested with a mock rig and a mock clock.

use crate::answer_probe::{AnswerProbe, ProbeSummary};
use crate::hardware::{ArmSide, CameraSide};
use crate::latency::E2e;
use crate::sim::Plant;
use anyhow::{anyhow, Context, Result};
use handeye_config::plant::PlantConfig;
use handeye_contract::clock::{monotonic_ns, sleep_until_ns};
use handeye_contract::ipc::{
    self, qos, service, Command, FeatureSample, GroundTruth, HandState, IoxService, IpcSettings,
};
use std::sync::atomic::{AtomicBool, Ordering};

/// Most overdue steps simulated back to back before slots are skipped instead.
pub const MAX_CATCH_UP: u64 = 200;

/// What a run did, reported on exit.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunStats {
    /// Physics steps simulated (control cycles run, for any plant).
    pub steps: u64,
    /// Camera frames captured.
    pub frames: u64,
    /// Slots skipped because the loop fell more than the catch-up limit ([`MAX_CATCH_UP`] for
    /// the simulation) behind.
    pub deadline_misses: u64,
    /// Steps run late (caught up back to back after a late wake-up).
    pub late_steps: u64,
    /// Commands refused as malformed.
    pub rejected_commands: u64,
    /// Frames lost before publication (the simulation: from a full latency ring, always 0
    /// unless the ring is mis-sized).
    pub dropped_frames: u64,
    /// Frames the simulated camera lost on purpose (drops, bursts, dropouts; 0 for hardware).
    pub lost_frames: u64,
    /// The publication → answer probe's percentiles, when [`LoopParams::answer_probe_ns`] is set.
    pub answer_probe: Option<ProbeSummary>,
}

/// The schedule of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopParams {
    /// Control-cycle period, ns (> 0).
    pub period_ns: u64,
    /// Most overdue cycles run back to back after a late wake-up before slots are skipped:
    /// [`MAX_CATCH_UP`] for a simulation (its world keeps pace with the clock), 0 for real
    /// hardware (a late wake-up runs one cycle, the skipped slots are deadline misses).
    pub max_catch_up: u64,
    /// Stop after this much wall-clock time, ns (None: until `stop`).
    pub duration_ns: Option<u64>,
    /// Benchmarks only: after publishing each frame, spin up to this long for the command
    /// answering it ([`crate::answer_probe`]). None for every real run.
    pub answer_probe_ns: Option<u64>,
}

/// Where the loop meets the outside world: the iceoryx2 ports in [`run_rig`], a recorder in the
/// tests. Implementations must not allocate or block.
pub trait Wire {
    /// Receives every queued command and returns the newest (None if none arrived).
    fn newest_command(&mut self) -> Option<Command>;
    /// Publishes ground truth.
    fn ground_truth(&mut self, gt: &GroundTruth) -> Result<()>;
    /// Publishes a feature sample and notifies `frame_event`.
    fn feature(&mut self, f: &FeatureSample) -> Result<()>;
    /// Publishes the hand's state (contract 6; the default drops it).
    fn hand_state(&mut self, h: &HandState) -> Result<()> {
        let _ = h;
        Ok(())
    }
    /// After each wake-up's cycles, at `now_ns`.
    fn end_wake(&mut self, now_ns: u64);
}

/// The loop's time: CLOCK_MONOTONIC in [`run_rig`], a mock in the tests.
pub trait Timer {
    /// The current time, ns.
    fn now_ns(&self) -> u64;
    /// Sleeps until the absolute time `deadline_ns`; may return early if `stop` is set.
    fn sleep_until(&self, deadline_ns: u64, stop: &AtomicBool) -> Result<()>;
}

/// CLOCK_MONOTONIC and `clock_nanosleep(TIMER_ABSTIME)` ([`sleep_until_ns`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl Timer for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
    /// Does not sleep when `stop` is already set. A signal that arrives during the sleep does
    /// not end it (the sleep resumes to the same deadline, at most one physics period); the loop
    /// checks `stop` when it wakes.
    fn sleep_until(&self, deadline_ns: u64, stop: &AtomicBool) -> Result<()> {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        sleep_until_ns(deadline_ns)
            .context("clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) failed")
    }
}

/// What [`serve`] counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopCounts {
    /// Control cycles run.
    pub cycles: u64,
    /// Slots skipped beyond the catch-up limit.
    pub deadline_misses: u64,
    /// Cycles run late, back to back after a late wake-up.
    pub late_cycles: u64,
}

/// The loop: from `timer.now_ns()` on, one control cycle per `params.period_ns` on absolute
/// deadlines, until `stop` is set, the duration has passed or an error occurs; then
/// [`ArmSide::rest`] once. Returns the counts, or the first error (the loop's own before the
/// rest's).
pub fn serve<H, W, T>(
    hw: &mut H,
    wire: &mut W,
    timer: &T,
    params: &LoopParams,
    stop: &AtomicBool,
) -> Result<LoopCounts>
where
    H: ArmSide + CameraSide,
    W: Wire,
    T: Timer,
{
    let mut counts = LoopCounts::default();
    let result = cycles(hw, wire, timer, params, stop, &mut counts);
    let rest = hw
        .rest()
        .context("cannot bring the arm to rest at the end of the run");
    result.and(rest).map(|()| counts)
}

fn cycles<H, W, T>(
    hw: &mut H,
    wire: &mut W,
    timer: &T,
    params: &LoopParams,
    stop: &AtomicBool,
    counts: &mut LoopCounts,
) -> Result<()>
where
    H: ArmSide + CameraSide,
    W: Wire,
    T: Timer,
{
    let period = params.period_ns;
    if period == 0 {
        return Err(anyhow!("the loop period must be positive"));
    }
    let start = timer.now_ns();
    let end = params.duration_ns.map(|d| start.saturating_add(d));
    let mut next = start;
    'outer: while !stop.load(Ordering::Relaxed) {
        timer.sleep_until(next, stop)?;
        let now = timer.now_ns();
        if stop.load(Ordering::Relaxed) || end.is_some_and(|e| now >= e) {
            break;
        }
        let overdue = now.saturating_sub(next) / period;
        if overdue > params.max_catch_up {
            let skip = overdue - params.max_catch_up;
            counts.deadline_misses += skip;
            next += skip * period;
        }
        // Run every cycle whose deadline has passed, each stamped with its own deadline.
        let mut ran = 0u64;
        while next <= now {
            // Newest command wins.
            let command = wire.newest_command();
            if let Some(h) = hw.hand_state(next) {
                wire.hand_state(&h)?;
            }
            if let Some(gt) = hw.cycle(next, command.as_ref())? {
                wire.ground_truth(&gt)?;
            }
            while let Some(f) = hw.next_frame()? {
                wire.feature(&f)?;
            }
            next += period;
            ran += 1;
            counts.cycles += 1;
            if stop.load(Ordering::Relaxed) {
                break 'outer;
            }
        }
        counts.late_cycles += ran.saturating_sub(1);
        wire.end_wake(timer.now_ns());
    }
    Ok(())
}

/// The iceoryx2 side of the loop: publishers, the command subscriber, the frame-event notifier
/// and the end-to-end latency recorder.
struct Ports {
    feature_pub: iceoryx2::port::publisher::Publisher<IoxService, FeatureSample, ()>,
    truth_pub: iceoryx2::port::publisher::Publisher<IoxService, GroundTruth, ()>,
    hand_pub: iceoryx2::port::publisher::Publisher<IoxService, HandState, ()>,
    command_sub: iceoryx2::port::subscriber::Subscriber<IoxService, Command, ()>,
    frame_notifier: iceoryx2::port::notifier::Notifier<IoxService>,
    e2e: E2e,
    /// `--answer-probe` only.
    probe: Option<AnswerProbe>,
    /// A command the probe received, for the next physics step.
    pending: Option<Command>,
}

impl Wire for Ports {
    #[inline]
    fn newest_command(&mut self) -> Option<Command> {
        // Each command received is checked for end-to-end latency.
        let mut command = self.pending.take();
        let receipt = monotonic_ns();
        while let Ok(Some(c)) = self.command_sub.receive() {
            self.e2e.on_command(&c, receipt);
            if c.feature_seq != 0 {
                if let Some(p) = self.probe.as_mut() {
                    p.arm();
                }
            }
            command = Some(*c);
        }
        command
    }

    #[inline]
    fn ground_truth(&mut self, gt: &GroundTruth) -> Result<()> {
        self.truth_pub
            .send_copy(*gt)
            .context("cannot publish ground truth")?;
        Ok(())
    }

    #[inline]
    fn hand_state(&mut self, h: &HandState) -> Result<()> {
        self.hand_pub
            .send_copy(*h)
            .context("cannot publish the hand state")?;
        Ok(())
    }

    #[inline]
    fn feature(&mut self, f: &FeatureSample) -> Result<()> {
        let published = monotonic_ns();
        self.feature_pub
            .send_copy(*f)
            .context("cannot publish a feature sample")?;
        // A daemon that waits for frames wakes now; without listeners this is a no-op.
        let _ = self.frame_notifier.notify();
        if let Some(probe) = self.probe.as_mut().filter(|p| p.armed()) {
            let (sub, e2e, pending) = (&self.command_sub, &mut self.e2e, &mut self.pending);
            probe.await_answer(
                published,
                || {
                    let mut answer = None;
                    while let Ok(Some(c)) = sub.receive() {
                        let receipt = monotonic_ns();
                        e2e.on_command(&c, receipt);
                        if c.feature_seq == f.seq && answer.is_none() {
                            answer = Some(receipt);
                        }
                        *pending = Some(*c);
                    }
                    answer
                },
                monotonic_ns,
            );
        }
        Ok(())
    }

    #[inline]
    fn end_wake(&mut self, now_ns: u64) {
        self.e2e.end_step(now_ns);
    }
}

/// Runs the simulated plant until `stop` is set or `duration_ns` (wall clock) has passed.
///
/// `answer_probe_ns`: benchmarks only, see [`LoopParams::answer_probe_ns`].
pub fn run(
    cfg: &PlantConfig,
    stop: &AtomicBool,
    duration_ns: Option<u64>,
    answer_probe_ns: Option<u64>,
) -> Result<RunStats> {
    let mut plant = Plant::new(cfg);
    let params = LoopParams {
        period_ns: cfg.physics.period_ns(),
        max_catch_up: MAX_CATCH_UP,
        duration_ns,
        answer_probe_ns,
    };
    run_rig(&mut plant, &cfg.ipc, "sim-plant", &params, stop, || {
        eprintln!(
            "sim-plant: serving on prefix {} at {} Hz physics, {} Hz camera",
            cfg.ipc.service_prefix, cfg.physics.rate_hz, cfg.camera.rate_hz
        )
    })
}

/// Runs any plant `hw` (the simulation, or a camera and arm driver in a
/// [`Rig`](crate::hardware::Rig)) on the iceoryx2 instance `settings` as node `node_name`, until
/// `stop` is set, `params.duration_ns` has passed or either side fails; the arm is brought to
/// rest at the end in every case. `on_ready` runs once the ports exist, just before the first
/// cycle.
pub fn run_rig<H>(
    hw: &mut H,
    settings: &IpcSettings,
    node_name: &str,
    params: &LoopParams,
    stop: &AtomicBool,
    on_ready: impl FnOnce(),
) -> Result<RunStats>
where
    H: ArmSide + CameraSide,
{
    let node = settings.node(node_name)?;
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
    let hand_pub =
        ipc::open_stream::<HandState>(&node, settings, service::HAND_STATE, qos::LATEST_BUFFER)?
            .publisher_builder()
            .create()
            .context("cannot create the hand-state publisher")?;
    let feature_pub = features
        .publisher_builder()
        .create()
        .context("cannot create the features publisher")?;
    let truth_pub = truth
        .publisher_builder()
        .create()
        .context("cannot create the ground-truth publisher")?;
    let command_sub = commands
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .context("cannot create the commands subscriber")?;
    let frame_notifier = ipc::open_frame_event(&node, settings)?
        .notifier_builder()
        .create()
        .context("cannot create the frame-event notifier")?;
    let (e2e, e2e_peer) = E2e::new(monotonic_ns());
    let reporter = crate::latency::spawn_reporter(settings.clone(), e2e_peer)?;
    let hk_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let housekeeping = crate::housekeeping::spawn(settings.clone(), hk_stop.clone())?;
    let mut ports = Ports {
        feature_pub,
        truth_pub,
        hand_pub,
        command_sub,
        frame_notifier,
        e2e,
        probe: params.answer_probe_ns.map(AnswerProbe::new),
        pending: None,
    };

    on_ready();
    let counts = serve(hw, &mut ports, &Monotonic, params, stop);
    ports.e2e.finish(monotonic_ns());
    let joined = reporter.join();
    hk_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    // The housekeeping's own failure (say, its node) does not fail the run.
    if let Ok(Err(e)) = housekeeping.join() {
        eprintln!("sim-plant: iceoryx2 housekeeping: {e:#}");
    }
    let counts = counts?;
    match joined {
        Ok(r) => r?,
        Err(_) => return Err(anyhow!("the latency reporting thread panicked")),
    }

    Ok(RunStats {
        steps: counts.cycles,
        frames: hw.frames_captured(),
        deadline_misses: counts.deadline_misses,
        late_steps: counts.late_cycles,
        rejected_commands: hw.watchdog().rejected(),
        dropped_frames: hw.frames_dropped(),
        lost_frames: hw.frames_lost(),
        answer_probe: ports.probe.as_ref().map(AnswerProbe::summary),
    })
}

#[cfg(test)]
mod tests;

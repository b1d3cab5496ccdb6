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

use crate::hardware::{ArmSide, CameraSide};
use crate::latency::E2e;
use crate::sim::Plant;
use anyhow::{anyhow, Context, Result};
use handeye_core::clock::monotonic_ns;
use handeye_core::config::plant::PlantConfig;
use handeye_core::ipc::{
    self, qos, service, Command, FeatureSample, GroundTruth, IoxService, IpcSettings,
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
    /// After each wake-up's cycles, at `now_ns`.
    fn end_wake(&mut self, now_ns: u64);
}

/// The loop's time: CLOCK_MONOTONIC in [`run_rig`], a mock in the tests.
pub trait Timer {
    /// The current time, ns.
    fn now_ns(&self) -> u64;
    /// Sleeps until the absolute time `deadline_ns`; returns early if `stop` is set.
    fn sleep_until(&self, deadline_ns: u64, stop: &AtomicBool) -> Result<()>;
}

/// CLOCK_MONOTONIC and `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl Timer for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
    fn sleep_until(&self, deadline_ns: u64, stop: &AtomicBool) -> Result<()> {
        sleep_until(deadline_ns, stop)
    }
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
    command_sub: iceoryx2::port::subscriber::Subscriber<IoxService, Command, ()>,
    frame_notifier: iceoryx2::port::notifier::Notifier<IoxService>,
    e2e: E2e,
}

impl Wire for Ports {
    #[inline]
    fn newest_command(&mut self) -> Option<Command> {
        // Each command received is checked for end-to-end latency.
        let mut command = None;
        let receipt = monotonic_ns();
        while let Ok(Some(c)) = self.command_sub.receive() {
            self.e2e.on_command(&c, receipt);
            command = Some(*c);
        }
        command
    }

    #[inline]
    fn ground_truth(&mut self, gt: &GroundTruth) -> Result<()> {
        self.truth_pub
            .send_copy(*gt)
            .map_err(|e| anyhow!("cannot publish ground truth: {e:?}"))?;
        Ok(())
    }

    #[inline]
    fn feature(&mut self, f: &FeatureSample) -> Result<()> {
        self.feature_pub
            .send_copy(*f)
            .map_err(|e| anyhow!("cannot publish a feature sample: {e:?}"))?;
        // A daemon that waits for frames wakes now; without listeners this is a no-op.
        let _ = self.frame_notifier.notify();
        Ok(())
    }

    #[inline]
    fn end_wake(&mut self, now_ns: u64) {
        self.e2e.end_step(now_ns);
    }
}

/// Runs the simulated plant until `stop` is set or `duration_ns` (wall clock) has passed.
pub fn run(cfg: &PlantConfig, stop: &AtomicBool, duration_ns: Option<u64>) -> Result<RunStats> {
    let mut plant = Plant::new(cfg);
    let params = LoopParams {
        period_ns: cfg.physics.period_ns(),
        max_catch_up: MAX_CATCH_UP,
        duration_ns,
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
    let (e2e, e2e_peer) = E2e::new(monotonic_ns());
    let reporter = crate::latency::spawn_reporter(settings.clone(), e2e_peer)?;
    let mut ports = Ports {
        feature_pub,
        truth_pub,
        command_sub,
        frame_notifier,
        e2e,
    };

    on_ready();
    let counts = serve(hw, &mut ports, &Monotonic, params, stop);
    ports.e2e.finish(monotonic_ns());
    let joined = reporter.join();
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
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hardware::{feature_sample, HardwareError};
    use crate::watchdog::Watchdog;
    use handeye_core::ipc::CommandMode;
    use handeye_core::vec3::V3;
    use std::cell::Cell;

    const MS: u64 = 1_000_000;
    const T0: u64 = 1_000 * MS;

    /// A rig that captures a frame every `frame_every` cycles, stamped with the cycle's instant,
    /// returns ground truth at each frame, and fails at cycle `fail_at` if set.
    struct MockRig {
        watchdog: Watchdog,
        frame_every: u64,
        fail_at: Option<u64>,
        fail_rest: bool,
        cycles: Vec<(u64, Option<V3>)>,
        pending: Option<FeatureSample>,
        frames: u64,
        rests: u32,
    }

    impl MockRig {
        fn new() -> Self {
            Self {
                watchdog: Watchdog::new(50 * MS),
                frame_every: 3,
                fail_at: None,
                fail_rest: false,
                cycles: Vec::new(),
                pending: None,
                frames: 0,
                rests: 0,
            }
        }
        fn stamps(&self) -> Vec<u64> {
            self.cycles.iter().map(|c| (c.0 - T0) / MS).collect()
        }
    }

    impl ArmSide for MockRig {
        fn watchdog(&self) -> &Watchdog {
            &self.watchdog
        }
        fn watchdog_mut(&mut self) -> &mut Watchdog {
            &mut self.watchdog
        }
        fn apply(
            &mut self,
            now_ns: u64,
            accel: Option<V3>,
        ) -> Result<Option<GroundTruth>, HardwareError> {
            let k = self.cycles.len() as u64;
            if self.fail_at == Some(k) {
                return Err(HardwareError::Fault(
                    "the arm controller reports an overcurrent",
                ));
            }
            self.cycles.push((now_ns, accel));
            if !k.is_multiple_of(self.frame_every) {
                return Ok(None);
            }
            self.frames += 1;
            self.pending = Some(feature_sample(self.frames, now_ns, Some([0.0, 0.0, 0.1])));
            Ok(Some(GroundTruth {
                step: k,
                time_ns: now_ns,
                ..Default::default()
            }))
        }
        fn rest(&mut self) -> Result<(), HardwareError> {
            self.rests += 1;
            if self.fail_rest {
                Err(HardwareError::Missing("no arm to rest"))
            } else {
                Ok(())
            }
        }
    }

    impl CameraSide for MockRig {
        fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError> {
            Ok(self.pending.take())
        }
        fn frames_captured(&self) -> u64 {
            self.frames
        }
    }

    /// What the loop published, in order.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Out {
        Truth(u64),
        Frame(u64, u64),
        EndWake,
    }

    /// Commands by call index; records everything published.
    #[derive(Default)]
    struct RecWire {
        commands: Vec<Option<Command>>,
        calls: usize,
        out: Vec<Out>,
    }

    impl Wire for RecWire {
        fn newest_command(&mut self) -> Option<Command> {
            let c = self.commands.get(self.calls).copied().flatten();
            self.calls += 1;
            c
        }
        fn ground_truth(&mut self, gt: &GroundTruth) -> Result<()> {
            self.out.push(Out::Truth(gt.step));
            Ok(())
        }
        fn feature(&mut self, f: &FeatureSample) -> Result<()> {
            self.out.push(Out::Frame(f.seq, f.capture_time_ns));
            Ok(())
        }
        fn end_wake(&mut self, _now_ns: u64) {
            self.out.push(Out::EndWake);
        }
    }

    /// Mock time: each sleep wakes exactly at its deadline, plus the lateness scripted for that
    /// sleep (by index); `stop_at` sets the stop flag at that sleep.
    struct MockTimer<'a> {
        now: Cell<u64>,
        sleeps: Cell<usize>,
        late: &'a [(usize, u64)],
        stop_at: Option<usize>,
    }

    impl<'a> MockTimer<'a> {
        fn new(late: &'a [(usize, u64)]) -> Self {
            Self {
                now: Cell::new(T0),
                sleeps: Cell::new(0),
                late,
                stop_at: None,
            }
        }
    }

    impl Timer for MockTimer<'_> {
        fn now_ns(&self) -> u64 {
            self.now.get()
        }
        fn sleep_until(&self, deadline_ns: u64, stop: &AtomicBool) -> Result<()> {
            let i = self.sleeps.get();
            self.sleeps.set(i + 1);
            if self.stop_at == Some(i) {
                stop.store(true, Ordering::Relaxed);
                return Ok(());
            }
            let late = self.late.iter().find(|l| l.0 == i).map_or(0, |l| l.1);
            self.now.set(self.now.get().max(deadline_ns) + late);
            Ok(())
        }
    }

    fn params(max_catch_up: u64, duration_ms: u64) -> LoopParams {
        LoopParams {
            period_ns: MS,
            max_catch_up,
            duration_ns: Some(duration_ms * MS),
        }
    }

    fn track(seq: u64) -> Option<Command> {
        Some(Command {
            seq,
            accel: [0.1, 0.0, 0.0],
            mode: CommandMode::Track as u32,
            ..Default::default()
        })
    }

    #[test]
    fn cycles_on_deadlines_publish_truth_then_frames_and_rest_at_the_end() {
        let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
        let mut wire = RecWire {
            commands: vec![None, track(1), None, None],
            ..Default::default()
        };
        let counts = serve(
            &mut rig,
            &mut wire,
            &MockTimer::new(&[]),
            &params(200, 7),
            &stop,
        )
        .unwrap();
        assert_eq!(
            counts,
            LoopCounts {
                cycles: 7,
                deadline_misses: 0,
                late_cycles: 0
            }
        );
        assert_eq!(rig.stamps(), vec![0, 1, 2, 3, 4, 5, 6]);
        // The watchdog's verdict, not the raw command: none, then the Track command while fresh.
        assert_eq!(rig.cycles[0].1, None);
        assert!(rig.cycles[1..].iter().all(|c| c.1 == Some([0.1, 0.0, 0.0])));
        assert_eq!(rig.watchdog.last_applied_seq(), 1);
        use Out::*;
        let f = |seq, ms: u64| Frame(seq, T0 + ms * MS);
        assert_eq!(
            wire.out,
            vec![
                Truth(0),
                f(1, 0),
                EndWake,
                EndWake,
                EndWake,
                Truth(3),
                f(2, 3),
                EndWake,
                EndWake,
                EndWake,
                Truth(6),
                f(3, 6),
                EndWake,
            ]
        );
        assert_eq!(rig.rests, 1);
    }

    #[test]
    fn a_late_wake_up_catches_up_back_to_back_on_the_missed_deadlines() {
        let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
        let mut wire = RecWire::default();
        // The third sleep (deadline +2 ms) wakes 4.5 ms late.
        let timer = MockTimer::new(&[(2, 4 * MS + MS / 2)]);
        let counts = serve(&mut rig, &mut wire, &timer, &params(200, 10), &stop).unwrap();
        assert_eq!(rig.stamps(), (0..10).collect::<Vec<_>>(), "no slot lost");
        assert_eq!(counts.cycles, 10);
        assert_eq!(counts.late_cycles, 4, "cycles 3..=6 ran late");
        assert_eq!(counts.deadline_misses, 0);
        // Every frame keeps its own deadline as capture time, however late it was taken.
        let frames: Vec<u64> = wire
            .out
            .iter()
            .filter_map(|o| match o {
                Out::Frame(_, t) => Some((t - T0) / MS),
                _ => None,
            })
            .collect();
        assert_eq!(frames, vec![0, 3, 6, 9]);
    }

    #[test]
    fn beyond_the_catch_up_limit_slots_are_skipped_and_counted() {
        for (max_catch_up, stamps, misses, late) in [
            // Woken at +5.5 ms for the +2 ms deadline: 3 slots overdue; the oldest are skipped.
            (2, vec![0, 1, 3, 4, 5, 6, 7, 8, 9], 1, 2),
            (0, vec![0, 1, 5, 6, 7, 8, 9], 3, 0),
        ] {
            let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
            let timer = MockTimer::new(&[(2, 3 * MS + MS / 2)]);
            let counts = serve(
                &mut rig,
                &mut RecWire::default(),
                &timer,
                &params(max_catch_up, 10),
                &stop,
            )
            .unwrap();
            assert_eq!(rig.stamps(), stamps, "max_catch_up {max_catch_up}");
            assert_eq!(counts.deadline_misses, misses);
            assert_eq!(counts.late_cycles, late);
            assert_eq!(counts.cycles, stamps.len() as u64);
        }
    }

    #[test]
    fn an_error_stops_the_loop_and_the_arm_is_still_brought_to_rest() {
        let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
        rig.fail_at = Some(4);
        let mut wire = RecWire::default();
        let e = serve(
            &mut rig,
            &mut wire,
            &MockTimer::new(&[]),
            &params(200, 100),
            &stop,
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "the arm controller reports an overcurrent");
        assert_eq!(rig.stamps(), vec![0, 1, 2, 3]);
        assert_eq!(rig.rests, 1);
        // A failure to rest is reported too, after the loop's own error.
        let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
        rig.fail_rest = true;
        let e = serve(
            &mut rig,
            &mut wire,
            &MockTimer::new(&[]),
            &params(200, 3),
            &stop,
        )
        .unwrap_err();
        assert!(
            format!("{e:#}").contains("rest") && format!("{e:#}").contains("no arm"),
            "{e:#}"
        );
        let mut rig = MockRig::new();
        (rig.fail_at, rig.fail_rest) = (Some(1), true);
        let e = serve(
            &mut rig,
            &mut wire,
            &MockTimer::new(&[]),
            &params(200, 3),
            &stop,
        )
        .unwrap_err();
        assert!(e.to_string().contains("overcurrent"), "{e}");
    }

    #[test]
    fn a_stop_request_ends_the_loop_at_the_next_wake_up() {
        let (mut rig, stop) = (MockRig::new(), AtomicBool::new(false));
        let mut timer = MockTimer::new(&[]);
        timer.stop_at = Some(5);
        let counts = serve(
            &mut rig,
            &mut RecWire::default(),
            &timer,
            &LoopParams {
                duration_ns: None,
                ..params(200, 0)
            },
            &stop,
        )
        .unwrap();
        assert_eq!(counts.cycles, 5);
        assert_eq!(rig.rests, 1);
        let e = serve(
            &mut rig,
            &mut RecWire::default(),
            &MockTimer::new(&[]),
            &LoopParams {
                period_ns: 0,
                ..params(200, 1)
            },
            &AtomicBool::new(false),
        )
        .unwrap_err();
        assert!(e.to_string().contains("period"), "{e}");
    }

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

//! Unit tests of the plant's real-time loop, with a mock rig, wire and timer.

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
        answer_probe_ns: None,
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
            answer_probe_ns: None,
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
fn the_monotonic_timer_sleeps_to_its_deadline_and_not_once_stop_is_set() {
    let stop = AtomicBool::new(false);
    let t0 = monotonic_ns();
    Monotonic
        .sleep_until(t0.saturating_sub(1_000_000), &stop)
        .unwrap();
    Monotonic.sleep_until(t0 + 2_000_000, &stop).unwrap();
    let dt = monotonic_ns() - t0;
    assert!((2_000_000..200_000_000).contains(&dt), "{dt}");
    // Stop already set: a sleep of an hour returns at once.
    stop.store(true, Ordering::Relaxed);
    let t1 = monotonic_ns();
    Monotonic
        .sleep_until(t1 + 3_600_000_000_000, &stop)
        .unwrap();
    assert!(monotonic_ns() - t1 < 1_000_000_000);
}

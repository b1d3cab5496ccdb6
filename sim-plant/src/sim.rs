//! One physics step of the whole plant, free of IPC and sleeping so that it can be tested.
//!
//! The plant obeys only fresh, well-formed commands: the command watchdog records when each
//! command arrived (by the plant's own clock) and lets the arm apply its acceleration only while
//! it is younger than `arm.command_timeout_ms` and in Track or Collect mode. Everything else
//! (no command yet, a stale one, a Rest command, an unknown mode, a non-finite acceleration)
//! brings the arm to rest. Simulation time is `step · dt`; the clock only stamps receipts and
//! captures.

use crate::arm::Arm;
use crate::camera::Camera;
use crate::geometry::{Geometry, Scene};
use crate::object::Trajectory;
use handeye_core::clock::Clock;
use handeye_core::config::plant::PlantConfig;
use handeye_core::ipc::{Command, CommandMode, FeatureSample, GroundTruth};
use handeye_core::vec3::{self, V3};

/// The newest command received, as judged on receipt.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Received {
    seq: u64,
    /// The acceleration to apply, or None when the command asks for (or forces) rest.
    accel: Option<V3>,
    received_ns: u64,
}

/// Judges incoming commands and decides, each step, whether an acceleration is applied.
#[derive(Debug, Clone, PartialEq)]
pub struct Watchdog {
    timeout_ns: u64,
    newest: Option<Received>,
    last_applied_seq: u64,
    rejected: u64,
}

impl Watchdog {
    /// A watchdog with the given command timeout.
    pub fn new(timeout_ns: u64) -> Self {
        Self {
            timeout_ns,
            newest: None,
            last_applied_seq: 0,
            rejected: 0,
        }
    }

    /// Records a newly received command at `now_ns`. A command with a new `seq` replaces the
    /// earlier one, even when it is malformed (a malformed newest command means rest); a repeat
    /// of the current `seq` is ignored, so a resent command cannot keep itself fresh. Any other
    /// `seq`, lower ones included, counts as new, so that a restarted daemon is obeyed.
    pub fn receive(&mut self, cmd: &Command, now_ns: u64) {
        if self.newest.is_some_and(|n| n.seq == cmd.seq) {
            return;
        }
        let accel = match CommandMode::from_u32(cmd.mode) {
            Some(CommandMode::Track | CommandMode::Collect) if vec3::is_finite(cmd.accel) => {
                Some(cmd.accel)
            }
            Some(CommandMode::Rest) => None,
            _ => {
                self.rejected += 1;
                None
            }
        };
        self.newest = Some(Received {
            seq: cmd.seq,
            accel,
            received_ns: now_ns,
        });
    }

    /// The acceleration to apply at `now_ns`, or None to brake to rest.
    pub fn decide(&mut self, now_ns: u64) -> Option<V3> {
        let r = self.newest?;
        let accel = r.accel?;
        if now_ns.saturating_sub(r.received_ns) > self.timeout_ns {
            return None;
        }
        self.last_applied_seq = r.seq;
        Some(accel)
    }

    /// `seq` of the last command whose acceleration was applied (0: none).
    pub fn last_applied_seq(&self) -> u64 {
        self.last_applied_seq
    }

    /// Commands refused as malformed (unknown mode or non-finite acceleration).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// The simulated plant: arm, object, camera and watchdog, advanced one physics step at a time.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The arm.
    pub arm: Arm,
    /// The object's trajectory.
    pub trajectory: Trajectory,
    /// The camera geometry.
    pub geometry: Geometry,
    /// The camera timing, noise and latency.
    pub camera: Camera,
    /// The command watchdog.
    pub watchdog: Watchdog,
    dt: f64,
    stop_after_s: f64,
    /// Index of the next step to run.
    step: u64,
}

impl Plant {
    /// A plant at its start state.
    pub fn new(cfg: &PlantConfig) -> Self {
        Self {
            arm: Arm::new(&cfg.arm),
            trajectory: Trajectory::new(&cfg.object),
            geometry: Geometry::new(&cfg.camera, &cfg.object),
            camera: Camera::new(&cfg.camera, &cfg.physics),
            watchdog: Watchdog::new(cfg.arm.command_timeout_ns()),
            dt: cfg.physics.dt(),
            stop_after_s: cfg.camera.stop_after_s,
            step: 0,
        }
    }

    /// Steps run so far (the index of the next step).
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Simulation time of the current state, s.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// Runs one physics step from the state at t = step·dt: takes in `received` (the newest
    /// command, if one arrived since the last step), decides the acceleration, captures a frame
    /// if one is due at this step (returning the ground truth of that instant), then integrates
    /// the arm to t + dt. Publish what [`Plant::pop_due`] yields afterwards.
    pub fn step(&mut self, clock: &impl Clock, received: Option<&Command>) -> Option<GroundTruth> {
        let now = clock.now_ns();
        if let Some(cmd) = received {
            self.watchdog.receive(cmd, now);
        }
        let accel = self.watchdog.decide(now);
        let k = self.step;
        let mut truth = None;
        if self.camera.is_frame(k) {
            let scene = Scene {
                hand: self.arm.p,
                object: self.trajectory.position(k as f64 * self.dt),
            };
            let capture_time_ns = clock.now_ns();
            let feature = self.geometry.project(&scene);
            if self.stop_after_s <= 0.0 || (k as f64 * self.dt) < self.stop_after_s {
                self.camera.capture(k, feature, capture_time_ns);
            }
            truth = Some(GroundTruth {
                step: k,
                time_ns: capture_time_ns,
                hand_pos: scene.hand,
                hand_vel: self.arm.v,
                object_pos: scene.object,
                last_command_seq: self.watchdog.last_applied_seq(),
                resting: u32::from(accel.is_none()),
                reserved: 0,
            });
        }
        self.arm.step(self.dt, accel);
        self.step += 1;
        truth
    }

    /// The next feature sample due for publication after the step just run, oldest first.
    pub fn pop_due(&mut self) -> Option<FeatureSample> {
        self.camera.pop_due(self.step.saturating_sub(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_core::clock::MockClock;
    use handeye_core::config::plant::PlantConfig;
    use handeye_core::ipc::validity;

    const MS: u64 = 1_000_000;

    fn plant(toml: &str) -> Plant {
        Plant::new(&PlantConfig::from_toml_str(toml, "t", &Default::default()).unwrap())
    }

    fn cmd(seq: u64, mode: u32, accel: V3) -> Command {
        Command {
            seq,
            accel,
            mode,
            ..Default::default()
        }
    }

    #[test]
    fn watchdog_rules() {
        let mut w = Watchdog::new(50 * MS);
        assert_eq!(w.decide(0), None, "no command yet");
        w.receive(&cmd(1, CommandMode::Track as u32, [1.0, 0.0, 0.0]), 10 * MS);
        assert_eq!(w.decide(10 * MS), Some([1.0, 0.0, 0.0]));
        assert_eq!(
            w.decide(60 * MS),
            Some([1.0, 0.0, 0.0]),
            "exactly at the timeout"
        );
        assert_eq!(w.last_applied_seq(), 1);
        assert_eq!(w.decide(60 * MS + 1), None, "stale");
        w.receive(
            &cmd(2, CommandMode::Collect as u32, [0.0, 2.0, 0.0]),
            70 * MS,
        );
        assert_eq!(w.decide(71 * MS), Some([0.0, 2.0, 0.0]));
        w.receive(&cmd(3, CommandMode::Rest as u32, [5.0, 0.0, 0.0]), 72 * MS);
        assert_eq!(w.decide(72 * MS), None, "rest ignores accel");
        w.receive(&cmd(4, 9, [1.0, 0.0, 0.0]), 73 * MS);
        assert_eq!(w.decide(73 * MS), None, "unknown mode");
        w.receive(
            &cmd(5, CommandMode::Track as u32, [f64::NAN, 0.0, 0.0]),
            74 * MS,
        );
        assert_eq!(w.decide(74 * MS), None, "non-finite");
        assert_eq!(w.rejected(), 2);
        assert_eq!(w.last_applied_seq(), 2);
        // A restarted daemon (seq back to 1) is obeyed; a resent seq does not refresh.
        w.receive(&cmd(1, CommandMode::Track as u32, [0.5, 0.0, 0.0]), 80 * MS);
        assert_eq!(w.decide(80 * MS), Some([0.5, 0.0, 0.0]));
        w.receive(
            &cmd(1, CommandMode::Track as u32, [0.5, 0.0, 0.0]),
            120 * MS,
        );
        assert_eq!(w.decide(131 * MS), None, "stale despite the resend");
        assert_eq!(w.last_applied_seq(), 1);
    }

    #[test]
    fn frames_ground_truth_and_sequence() {
        let mut p = plant("");
        let clock = MockClock::new(1_000 * MS);
        let mut features = Vec::new();
        let mut truths = Vec::new();
        for _ in 0..100 {
            if let Some(t) = p.step(&clock, None) {
                truths.push(t);
            }
            while let Some(f) = p.pop_due() {
                features.push(f);
            }
            clock.advance(MS);
        }
        assert_eq!(features.len(), 10);
        assert_eq!(truths.len(), 10);
        for (i, (f, t)) in features.iter().zip(&truths).enumerate() {
            assert_eq!(f.seq, i as u64 + 1);
            assert_eq!(f.valid, validity::VALID);
            assert_eq!(f.capture_time_ns, t.time_ns);
            assert_eq!(t.step, 10 * i as u64);
            assert_eq!(t.resting, 1);
            assert_eq!(t.last_command_seq, 0);
            assert!(f.feature[0].abs() < 1e-12 && (f.feature[2] - 0.1).abs() < 1e-12);
        }
        assert_eq!(p.steps(), 100);
    }

    #[test]
    fn fresh_commands_move_the_arm_and_stale_ones_stop_it() {
        let mut p = plant("");
        let clock = MockClock::new(0);
        let c = cmd(1, CommandMode::Track as u32, [1.0, 0.0, 0.0]);
        p.step(&clock, Some(&c));
        clock.advance(MS);
        for _ in 0..49 {
            p.step(&clock, None);
            clock.advance(MS);
        }
        // 50 steps at 1 m/s²: v = 0.05 m/s.
        assert!((p.arm.v[0] - 0.05).abs() < 1e-9, "{:?}", p.arm.v);
        assert_eq!(p.watchdog.last_applied_seq(), 1);
        // From 51 ms after receipt on, the arm brakes at 3 m/s²: stopped within 17 steps.
        let mut truth = None;
        for _ in 0..30 {
            truth = p.step(&clock, None).or(truth);
            clock.advance(MS);
        }
        assert!(p.arm.at_rest(), "{:?}", p.arm.v);
        assert_eq!(truth.unwrap().resting, 1);
        assert_eq!(truth.unwrap().last_command_seq, 1);
    }

    #[test]
    fn latency_and_invalid_frames() {
        // An object that leaves the view quickly.
        let mut p = plant(
            "[camera]\nlatency_ms = 20.0\n[object]\nmotion = \"constant-velocity\"\n\
             velocity = [10.0, 0.0, 0.0]\n",
        );
        let clock = MockClock::new(0);
        let mut out = Vec::new();
        for k in 0..300u64 {
            p.step(&clock, None);
            while let Some(f) = p.pop_due() {
                out.push((k, f));
            }
            clock.advance(MS);
        }
        // Frames at 0, 10, ..., 270 published 20 steps later (frames 280 and 290 still queued).
        assert_eq!(out.len(), 28);
        for (i, (k, f)) in out.iter().enumerate() {
            assert_eq!(f.seq, i as u64 + 1);
            assert_eq!(*k, 10 * i as u64 + 20);
            assert_eq!(f.capture_time_ns, 10 * i as u64 * MS);
        }
        assert_eq!(out[0].1.valid, validity::VALID);
        assert_eq!(
            out.last().unwrap().1.valid,
            validity::INVALID,
            "object left the view"
        );
    }

    #[test]
    fn runs_are_deterministic() {
        let run = || {
            let mut p = plant("[camera]\nnoise_std = 0.002\n[object]\nmotion = \"sinusoidal\"\n");
            let clock = MockClock::new(0);
            let mut v = Vec::new();
            for k in 0..2000u64 {
                let c = cmd(k + 1, CommandMode::Track as u32, [0.1, -0.2, 0.05]);
                p.step(&clock, Some(&c));
                while let Some(f) = p.pop_due() {
                    v.push(f.feature);
                }
                clock.advance(MS);
            }
            (v, p.arm.p)
        };
        assert_eq!(run(), run());
    }
}

//! One physics step of the whole plant, free of IPC and sleeping so that it can be tested.
//!
//! The plant obeys only fresh, well-formed commands: the command [`Watchdog`] records when each
//! command arrived (by the plant's own clock) and lets the arm apply its acceleration only while
//! it is at most `arm.command_timeout_ms` old and in Track or Collect mode. Everything else
//! (no command yet, a stale one, a Rest command, an unknown mode, a non-finite acceleration)
//! brings the arm to rest. Simulation time is `step · dt`; the clock only stamps receipts and
//! captures.
//!
//! [`Plant`] is the simulation's implementation of the hardware boundary
//! ([`crate::hardware`]): one value is both the [`ArmSide`] and the [`CameraSide`], because the
//! simulated camera sees the simulated hand. Its [`ArmSide::apply`] runs the whole physics step
//! (the frame due at that step is captured there, before the arm moves on), and
//! [`CameraSide::next_frame`] is [`Plant::pop_due`]. Driven through
//! [`ArmSide::cycle`]`(t, cmd)`, it does exactly what [`Plant::step`] does with a clock reading
//! t (the simulation overrides `cycle` for that: its process stalls withhold commands before
//! they reach the same watchdog).
//!
//! Between the watchdog and the arm stand the arm's own controller ([`ArmInput`]: control
//! rate, command rule, jitter) and, around the whole step, the plant-process stalls
//! ([`Stalls`]); with the default `[arm]` keys both do nothing and the arm is the ideal one.

use crate::arm::{ArmInput, SimArm};
use crate::camera::Camera;
use crate::geometry::{Geometry, Scene};
use crate::hardware::{ArmSide, CameraSide, HardwareError};
use crate::object::Trajectory;
use crate::stall::Stalls;
use handeye_config::plant::PlantConfig;
use handeye_contract::clock::Clock;
use handeye_contract::ipc::{Command, FeatureSample, GroundTruth, HandState};
use handeye_contract::vec3::V3;

/// The command watchdog (it lives in [`crate::watchdog`], shared with hardware drivers).
pub use crate::watchdog::Watchdog;

/// The simulated plant: arm, object, camera and watchdog, advanced one physics step at a time.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The arm (its true state: [`SimArm::position`], [`SimArm::velocity`]).
    pub arm: SimArm,
    /// The arm's own controller (control rate, command rule, jitter).
    pub input: ArmInput,
    /// The plant-process stalls.
    pub stalls: Stalls,
    /// The object's trajectory.
    pub trajectory: Trajectory,
    /// The camera geometry.
    pub geometry: Geometry,
    /// The camera timing, noise and latency.
    pub camera: Camera,
    /// The command watchdog.
    pub watchdog: Watchdog,
    /// The hand state published (contract 6).
    pub hand: crate::hand_state::HandStatePublisher,
    dt: f64,
    stop_after_s: f64,
    /// Index of the next step to run.
    step: u64,
}

impl Plant {
    /// A plant at its start state.
    pub fn new(cfg: &PlantConfig) -> Self {
        Self {
            arm: SimArm::new(&cfg.arm),
            input: ArmInput::new(&cfg.arm, cfg.physics.rate_hz),
            stalls: Stalls::new(&cfg.arm, cfg.physics.rate_hz),
            trajectory: Trajectory::new(&cfg.object),
            geometry: Geometry::new(&cfg.camera, &cfg.object),
            camera: Camera::with_hold(&cfg.camera, &cfg.physics, cfg.arm.longest_stall_s()),
            watchdog: Watchdog::new(cfg.arm.command_timeout_ns()),
            hand: crate::hand_state::HandStatePublisher::new(&cfg.hand_state),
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
    /// command, if one arrived since the last step; withheld while the process is stalled),
    /// decides the acceleration (the watchdog, then the arm's controller), captures a frame if
    /// one is due at this step (returning the ground truth of that instant), then integrates
    /// the arm to t + dt. Publish what [`Plant::pop_due`] yields afterwards.
    pub fn step(&mut self, clock: &impl Clock, received: Option<&Command>) -> Option<GroundTruth> {
        let now = clock.now_ns();
        if let Some(cmd) = self.stalls.filter(self.step, received) {
            self.watchdog.receive(&cmd, now);
        }
        let decision = self.watchdog.decide(now);
        self.advance(clock, decision)
    }

    /// The rest of [`Plant::step`] once the watchdog has decided: `decision` is its verdict (the
    /// acceleration to apply, or None to brake), which the arm's controller turns into what
    /// the servo applies.
    fn advance(&mut self, clock: &impl Clock, decision: Option<V3>) -> Option<GroundTruth> {
        let k = self.step;
        let accel = self.input.next(k, decision);
        let mut truth = None;
        if self.camera.readout_step().is_some_and(|r| r <= k) {
            // Rolling shutter: the feature point's row of the frame being read is read now.
            let scene = Scene {
                hand: self.arm.p,
                object: self.trajectory.position(k as f64 * self.dt),
            };
            self.camera.read_out(k, self.geometry.project(&scene));
        }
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

    /// The next feature sample due for publication after the step just run, oldest first
    /// (none while the process is stalled).
    pub fn pop_due(&mut self) -> Option<FeatureSample> {
        if self.stalls.stalled() {
            return None;
        }
        self.camera.pop_due(self.step.saturating_sub(1))
    }
}

/// A clock that reads one fixed instant: the deadline of the step being run.
struct At(u64);

impl Clock for At {
    #[inline]
    fn now_ns(&self) -> u64 {
        self.0
    }
}

impl ArmSide for Plant {
    fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    fn watchdog_mut(&mut self) -> &mut Watchdog {
        &mut self.watchdog
    }

    /// One physics step stamped `now_ns` with the watchdog's verdict `accel`: captures the
    /// frame due at this step (with the ground truth of that instant), then integrates the arm.
    /// Never fails. (The loop calls [`ArmSide::cycle`], which this plant overrides to model its
    /// process stalls; called directly, `apply` knows no stalls.)
    #[inline]
    fn apply(
        &mut self,
        now_ns: u64,
        accel: Option<V3>,
    ) -> Result<Option<GroundTruth>, HardwareError> {
        Ok(self.advance(&At(now_ns), accel))
    }

    /// Nothing: the simulation just stops (`docs/plant.md` §5, SIGTERM).
    fn rest(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }

    /// The arm's state at the start of the step about to run ([`crate::hand_state`]).
    #[inline]
    fn hand_state(&mut self, now_ns: u64) -> Option<HandState> {
        self.hand.measure(self.step, now_ns, &self.arm)
    }

    /// [`Plant::step`] stamped `now_ns`: the provided `cycle` with the plant-process stalls in
    /// front of the same watchdog (a stalled process takes in no command).
    #[inline]
    fn cycle(
        &mut self,
        now_ns: u64,
        newest: Option<&Command>,
    ) -> Result<Option<GroundTruth>, HardwareError> {
        Ok(self.step(&At(now_ns), newest))
    }
}

impl CameraSide for Plant {
    #[inline]
    fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError> {
        Ok(self.pop_due())
    }

    fn frames_captured(&self) -> u64 {
        self.camera.frames()
    }

    fn frames_dropped(&self) -> u64 {
        self.camera.queue().dropped()
    }

    fn frames_lost(&self) -> u64 {
        self.camera.lost()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_config::plant::PlantConfig;
    use handeye_contract::clock::MockClock;
    use handeye_contract::ipc::{validity, CommandMode};
    use handeye_contract::vec3;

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
    fn the_hardware_traits_drive_the_plant_exactly_as_step_does() {
        let toml = "[camera]\nnoise_std = 0.002\nlatency_ms = 7.0\nrate_hz = 60.0\n\
                    [object]\nmotion = \"sinusoidal\"\n";
        let (mut a, mut b) = (plant(toml), plant(toml));
        let clock = MockClock::new(5_000 * MS);
        let (mut out_a, mut out_b) = (Vec::new(), Vec::new());
        for k in 0..3000u64 {
            // Commands in bursts with gaps past the timeout, a Rest and a malformed one.
            let c = match k % 400 {
                0..=199 => Some(cmd(k + 1, CommandMode::Track as u32, [0.3, -0.2, 0.1])),
                250 => Some(cmd(k + 1, CommandMode::Rest as u32, [0.0; 3])),
                260 => Some(cmd(k + 1, 7, [1.0; 3])),
                _ => None,
            };
            let t = clock.now_ns();
            out_a.push((a.step(&clock, c.as_ref()), None));
            while let Some(f) = a.pop_due() {
                out_a.push((None, Some(f)));
            }
            out_b.push((b.cycle(t, c.as_ref()).unwrap(), None));
            while let Some(f) = b.next_frame().unwrap() {
                out_b.push((None, Some(f)));
            }
            clock.advance(MS);
        }
        assert_eq!(out_a, out_b);
        assert_eq!((a.arm, a.steps()), (b.arm, b.steps()));
        assert_eq!(a.watchdog, b.watchdog);
        assert_eq!(b.frames_captured(), a.camera.frames());
        assert_eq!(ArmSide::watchdog(&b).rejected(), 7);
        assert!(b.rest().is_ok());
    }

    #[test]
    fn runs_are_deterministic() {
        for toml in [
            "[camera]\nnoise_std = 0.002\n[object]\nmotion = \"sinusoidal\"\n",
            "[camera]\nnoise_std = 0.002\nrate_hz = 30.0\nframe_jitter_ms = 3.0\nlatency_ms = 40.0\n\
             latency_jitter_ms = 10.0\ndrop_probability = 0.05\nburst_probability = 0.02\n\
             rolling_shutter_ms = 20.0\nquantise = true\nunits = \"pixels\"\n\
             dropouts = [[0.5, 0.15]]\n[object]\nmotion = \"sinusoidal\"\n\
             phase_deg = [90.0, 0.0, 0.0]\nfrequency_hz = [0.2, 0.2, 0.1]\n",
        ] {
            deterministic(toml);
        }
    }

    #[test]
    fn the_rolling_shutter_reads_the_scene_after_the_time_stamp() {
        // An object moving fast along base x, seen near the image centre: the measured x is the
        // projection of the scene (y + 1)/2 · 20 ms after each frame's time stamp.
        let toml = "[camera]\nrolling_shutter_ms = 20.0\nrate_hz = 25.0\n\
                    [object]\nmotion = \"constant-velocity\"\nvelocity = [0.2, 0.0, 0.0]\n";
        let mut p = plant(toml);
        let clock = MockClock::new(0);
        let mut out = Vec::new();
        for _ in 0..1000u64 {
            p.step(&clock, None);
            while let Some(f) = p.pop_due() {
                out.push(f);
            }
            clock.advance(MS);
        }
        assert_eq!(out.len(), 25);
        for f in &out {
            let k = f.capture_time_ns / MS;
            let at = |k: u64| {
                let scene = Scene {
                    hand: [0.0; 3],
                    object: p.trajectory.position(k as f64 * 1e-3),
                };
                p.geometry.project(&scene).unwrap()
            };
            let row = (at(k)[1] + 1.0) / 2.0;
            let delay = (row * 20.0 - 1e-6).ceil() as u64;
            assert!((9..=11).contains(&delay), "{delay}");
            assert_eq!(f.feature, at(k + delay));
            assert_ne!(f.feature, at(k));
        }
    }

    #[test]
    fn a_stalled_plant_takes_in_no_command_and_publishes_late() {
        // A 40 ms stall from t = 100 ms: steps 100 ..= 139.
        let mut p = plant("[arm]\nstalls = [[0.1, 0.04]]\n");
        let clock = MockClock::new(0);
        let mut frames = Vec::new();
        for k in 0..300u64 {
            // A new command every step: +x before the stall, -x from step 100 on.
            let a = if k < 100 {
                [1.0, 0.0, 0.0]
            } else {
                [-1.0, 0.0, 0.0]
            };
            p.step(&clock, Some(&cmd(k + 1, CommandMode::Track as u32, a)));
            assert_eq!(p.stalls.stalled(), (100..140).contains(&k), "step {k}");
            while let Some(f) = p.pop_due() {
                frames.push((k, f));
            }
            if k == 139 {
                // Through the stall the arm kept applying the last command taken in (step 99's):
                // 140 ms at +1 m/s².
                assert!((p.arm.v[0] - 0.14).abs() < 1e-9, "{:?}", p.arm.v);
                assert_eq!(p.watchdog.last_applied_seq(), 100);
            }
            if k == 140 {
                // The stall's end takes in the newest command (this step's), not a held one.
                assert_eq!(p.watchdog.last_applied_seq(), 141);
            }
            clock.advance(MS);
        }
        assert_eq!(p.stalls.stalled_steps(), 40);
        // Frames of steps 100, 110, 120, 130 were captured on time and published at step 140.
        let late: Vec<_> = frames
            .iter()
            .filter(|(k, _)| *k == 140)
            .map(|(_, f)| f.capture_time_ns / MS)
            .collect();
        assert_eq!(late, vec![100, 110, 120, 130, 140]);
        assert_eq!(
            frames.len(),
            30,
            "no frame lost: the queue holds the stall's frames"
        );
        assert_eq!(p.camera.queue().dropped(), 0);
    }

    #[test]
    fn a_stall_longer_than_the_watchdog_brakes_the_arm() {
        let mut p = plant("[arm]\nstalls = [[0.05, 0.2]]\n");
        let clock = MockClock::new(0);
        for k in 0..200u64 {
            p.step(
                &clock,
                Some(&cmd(k + 1, CommandMode::Track as u32, [1.0, 0.0, 0.0])),
            );
            clock.advance(MS);
        }
        // Accelerated until step 49 + 50 ms of timeout, then braked at 3 m/s²: at rest.
        assert!(p.arm.at_rest(), "{:?}", p.arm.v);
    }

    #[test]
    fn random_stalls_are_deterministic_and_as_frequent_as_configured() {
        let toml = "[arm]\nstall_rate_hz = 2.0\nstall_ms = 40.0\nseed = 3\n";
        let run = || {
            let mut p = plant(toml);
            let clock = MockClock::new(0);
            let mut stalled = Vec::new();
            for k in 0..60_000u64 {
                p.step(
                    &clock,
                    Some(&cmd(k + 1, CommandMode::Track as u32, [0.0; 3])),
                );
                stalled.push(p.stalls.stalled());
                clock.advance(MS);
            }
            stalled
        };
        let a = run();
        assert_eq!(a, run());
        let starts = a.windows(2).filter(|w| !w[0] && w[1]).count();
        // 60 s at 2 per second outside the stalls (92 % of the time): about 110 stalls.
        assert!((80..=140).contains(&starts), "{starts} stalls");
        // Each stall is 40 steps long (the last may be cut by the end of the run; two may
        // follow back to back and count as one start here).
        assert!(a.iter().filter(|s| **s).count() >= (starts - 1) * 40);
    }

    #[test]
    fn a_realistic_arm_keeps_its_limits_and_runs_identically_through_the_traits() {
        let toml = "[arm]\nvelocity_lag_ms = 10.0\naccel_gain_error = 0.1\nbraking_accel = 6.0\n\
                    control_rate_hz = 500.0\ncommand_rule = \"average\"\ncommand_jitter_ms = 3.0\n\
                    stalls = [[0.5, 0.04]]\nstall_rate_hz = 1.0\n\
                    [object]\nmotion = \"sinusoidal\"\n";
        let (mut a, mut b) = (plant(toml), plant(toml));
        let clock = MockClock::new(5_000 * MS);
        for k in 0..3000u64 {
            let c = match k % 400 {
                0..=199 => Some(cmd(k + 1, CommandMode::Track as u32, [2.0, -2.0, 1.0])),
                250 => Some(cmd(k + 1, CommandMode::Rest as u32, [0.0; 3])),
                _ => None,
            };
            let t = clock.now_ns();
            let ga = a.step(&clock, c.as_ref());
            let gb = b.cycle(t, c.as_ref()).unwrap();
            assert_eq!(ga, gb);
            assert_eq!(a.pop_due(), b.next_frame().unwrap());
            assert!(vec3::norm(a.arm.v) <= 0.5 + 1e-12 && vec3::norm(a.arm.v_ref) <= 0.5 + 1e-12);
            assert!(vec3::is_finite(a.arm.p) && vec3::is_finite(a.arm.v));
            clock.advance(MS);
        }
        assert_eq!(a.arm, b.arm);
    }

    fn deterministic(toml: &str) {
        let run = || {
            let mut p = plant(toml);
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

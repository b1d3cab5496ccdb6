//! The hardware boundary of a plant: what the real-time loop ([`crate::run`]) needs from a
//! camera ([`CameraSide`]) and from an arm ([`ArmSide`]).
//!
//! The loop knows nothing else about the plant, so a driver for a real camera and arm plugs in
//! here and gets the iceoryx2 ports, the absolute-deadline schedule, the frame event, the
//! end-to-end latency reports and the command watchdog for free. The simulation
//! ([`crate::sim::Plant`]) is one implementation of both traits; `sim-plant/examples/
//! hardware_adapter.rs` is the template of another, for real devices (`docs/plant.md` §10).
//!
//! The loop is generic over `H: ArmSide + CameraSide` (static dispatch; nothing here allocates).
//! One value implements both sides because a simulated world couples them (the simulated camera
//! sees the simulated hand); separate camera and arm drivers are combined with [`Rig`]. At each
//! control-cycle deadline t (CLOCK_MONOTONIC ns) the loop:
//!
//! 1. receives every queued [`Command`] and keeps the newest (None if none arrived), and
//!    publishes the [`ArmSide::hand_state`] due, if any;
//! 2. calls [`ArmSide::cycle`]`(t, newest)`, which feeds the arm's [`Watchdog`] and passes its
//!    verdict to [`ArmSide::apply`]; publishes the [`GroundTruth`] that returns, if any;
//! 3. calls [`CameraSide::next_frame`] until it returns None, publishing each [`FeatureSample`]
//!    and notifying `frame_event` after it.
//!
//! When the loop ends, by a stop request, `--duration` or an error from either side, it calls
//! [`ArmSide::rest`] once, then returns (the error, if any).

use crate::watchdog::Watchdog;
use handeye_contract::ipc::{validity, Command, FeatureSample, GroundTruth, HandState};
use handeye_contract::vec3::V3;

/// A failure at the hardware boundary. The loop stops on any of them and brings the arm to rest.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    /// No driver behind this call: the adapter template's stubs, or a device not present.
    #[error("{0}")]
    Missing(&'static str),
    /// The device reported a fault or refused an operation (the text says which).
    #[error("{0}")]
    Fault(&'static str),
    /// An operating-system error while talking to the device; `what` names the operation.
    #[error("{what}: {source}")]
    Io {
        /// The operation that failed.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The camera side: frames, each with its capture time, validity and feature triple.
///
/// The contract (`docs/plant.md` §3, §4):
/// - `seq` is 1 for the first frame captured after start and +1 for every captured frame,
///   valid or not (a frame lost before publication leaves a gap and counts in
///   [`frames_dropped`](CameraSide::frames_dropped));
/// - `capture_time_ns` is the exposure instant on CLOCK_MONOTONIC (a hardware trigger, or the
///   device's exposure stamp converted to CLOCK_MONOTONIC), strictly increasing, never the time
///   the frame reached the process;
/// - `feature` is `[x, y, z]` in normalised image units (pixel offset from the image centre over
///   a nominal focal length; z the object's size in the image in the same units);
/// - `valid` is [`validity::VALID`], or [`validity::INVALID`] with a zero feature when the object
///   could not be measured. Invalid frames are returned, never dropped.
///
/// [`feature_sample`] builds a sample that keeps the last two rules.
pub trait CameraSide {
    /// The next frame ready for publication, oldest first, or None when none is ready. Called
    /// after every [`ArmSide::cycle`], repeatedly until it returns None. Must not block: a driver
    /// with its own acquisition thread hands frames over through a preallocated queue.
    fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError>;

    /// Frames captured since start, valid or not (the last `seq` assigned).
    fn frames_captured(&self) -> u64;

    /// Frames captured but lost before publication (a full hand-over queue).
    fn frames_dropped(&self) -> u64 {
        0
    }

    /// Frames a simulated camera loses on purpose (its drop, burst and dropout model); 0 for
    /// real hardware.
    fn frames_lost(&self) -> u64 {
        0
    }
}

/// The arm side: takes the watchdog's verdict each control cycle and applies it within the arm's
/// own limits; reports the state as ground truth where it is measured.
///
/// The command watchdog is part of the contract (`docs/plant.md` §5): every arm owns a
/// [`Watchdog`], the provided [`cycle`](ArmSide::cycle) feeds it each new command and calls
/// [`apply`](ArmSide::apply) with its decision, so an implementation never sees a raw command
/// and cannot apply a stale, malformed or Rest one. Do not override `cycle` (the simulation
/// does, only to put its simulated process stalls in front of the same watchdog).
pub trait ArmSide {
    /// The arm's command watchdog (its timeout is the plant's `command_timeout`, 50 ms).
    fn watchdog(&self) -> &Watchdog;

    /// The same, mutably (for [`cycle`](ArmSide::cycle)).
    fn watchdog_mut(&mut self) -> &mut Watchdog;

    /// Applies one control cycle at `now_ns` (CLOCK_MONOTONIC, the cycle's deadline):
    /// `Some(a)` is the hand acceleration to apply, m/s², base frame, finite, from a fresh Track
    /// or Collect command; `None` means brake to rest, along the current direction of motion at
    /// no less than the daemon's `limits.max_accel` (2 m/s²), to exactly zero velocity, and hold;
    /// never coast. Either way the arm's own acceleration, speed and workspace limits apply.
    ///
    /// Returns the ground truth of this cycle when the plant measures it (a simulation: at every
    /// frame), else None; never invented values. An error stops the loop, which then calls
    /// [`rest`](ArmSide::rest).
    fn apply(
        &mut self,
        now_ns: u64,
        accel: Option<V3>,
    ) -> Result<Option<GroundTruth>, HardwareError>;

    /// Brings the arm to rest and holds it there. Called once when the loop ends (stop request,
    /// duration elapsed, or an error on either side). A simulation may do nothing.
    fn rest(&mut self) -> Result<(), HardwareError>;

    /// The hand's measured state for `hand_state` (optional, contract 6; `docs/plant.md` §10):
    /// called at each control-cycle deadline `now_ns` *before* [`cycle`](ArmSide::cycle), it
    /// returns the newest state the arm controller has reported since the last call, if any,
    /// with the instants its velocity and position were measured (CLOCK_MONOTONIC), or None.
    /// Never a commanded or extrapolated value: clear the `valid` bit of what is not measured.
    /// The default publishes nothing, and the daemon dead-reckons. Must not block.
    fn hand_state(&mut self, now_ns: u64) -> Option<HandState> {
        let _ = now_ns;
        None
    }

    /// One control cycle (provided; do not override): `newest`, the newest command received
    /// since the previous cycle, goes to the watchdog with receipt time `now_ns`; the watchdog's
    /// decision at `now_ns` goes to [`apply`](ArmSide::apply).
    #[inline]
    fn cycle(
        &mut self,
        now_ns: u64,
        newest: Option<&Command>,
    ) -> Result<Option<GroundTruth>, HardwareError> {
        let w = self.watchdog_mut();
        if let Some(c) = newest {
            w.receive(c, now_ns);
        }
        let accel = w.decide(now_ns);
        self.apply(now_ns, accel)
    }
}

/// A camera driver and an arm driver combined into one plant for the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig<C, A> {
    /// The camera side.
    pub camera: C,
    /// The arm side.
    pub arm: A,
}

impl<C: CameraSide, A> CameraSide for Rig<C, A> {
    #[inline]
    fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError> {
        self.camera.next_frame()
    }
    fn frames_captured(&self) -> u64 {
        self.camera.frames_captured()
    }
    fn frames_dropped(&self) -> u64 {
        self.camera.frames_dropped()
    }
    fn frames_lost(&self) -> u64 {
        self.camera.frames_lost()
    }
}

impl<C, A: ArmSide> ArmSide for Rig<C, A> {
    fn watchdog(&self) -> &Watchdog {
        self.arm.watchdog()
    }
    fn watchdog_mut(&mut self) -> &mut Watchdog {
        self.arm.watchdog_mut()
    }
    #[inline]
    fn apply(
        &mut self,
        now_ns: u64,
        accel: Option<V3>,
    ) -> Result<Option<GroundTruth>, HardwareError> {
        self.arm.apply(now_ns, accel)
    }
    fn rest(&mut self) -> Result<(), HardwareError> {
        self.arm.rest()
    }
    #[inline]
    fn hand_state(&mut self, now_ns: u64) -> Option<HandState> {
        self.arm.hand_state(now_ns)
    }
    // `cycle` is the provided one: the arm's own override, if any, is bypassed on purpose.
}

/// A wire sample for frame `seq` captured at `capture_time_ns`: `Some(feature)` is a valid
/// measurement, `None` an invalid frame (zero feature), `reserved` zero.
#[inline]
pub fn feature_sample(seq: u64, capture_time_ns: u64, feature: Option<V3>) -> FeatureSample {
    let (feature, valid) = match feature {
        Some(f) => (f, validity::VALID),
        None => ([0.0; 3], validity::INVALID),
    };
    FeatureSample {
        seq,
        capture_time_ns,
        feature,
        valid,
        link_latency_ns: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::ipc::CommandMode;

    const MS: u64 = 1_000_000;

    /// An arm that records the decisions it was given.
    struct MockArm {
        watchdog: Watchdog,
        applied: Vec<(u64, Option<V3>)>,
    }

    impl ArmSide for MockArm {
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
            self.applied.push((now_ns, accel));
            Ok(None)
        }
        fn rest(&mut self) -> Result<(), HardwareError> {
            Ok(())
        }
    }

    struct MockCamera(Vec<FeatureSample>);

    impl CameraSide for MockCamera {
        fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError> {
            Ok(if self.0.is_empty() {
                None
            } else {
                Some(self.0.remove(0))
            })
        }
        fn frames_captured(&self) -> u64 {
            7
        }
    }

    fn cmd(seq: u64, mode: CommandMode, accel: V3) -> Command {
        Command {
            seq,
            accel,
            mode: mode as u32,
            ..Default::default()
        }
    }

    #[test]
    fn cycle_hands_the_arm_only_the_watchdog_verdict() {
        let mut rig = Rig {
            camera: MockCamera(vec![feature_sample(1, 5, None)]),
            arm: MockArm {
                watchdog: Watchdog::new(50 * MS),
                applied: Vec::new(),
            },
        };
        rig.cycle(0, None).unwrap();
        rig.cycle(MS, Some(&cmd(1, CommandMode::Track, [1.0, 0.0, 0.0])))
            .unwrap();
        rig.cycle(51 * MS, None).unwrap();
        rig.cycle(52 * MS, None).unwrap();
        rig.cycle(53 * MS, Some(&cmd(2, CommandMode::Rest, [9.0, 0.0, 0.0])))
            .unwrap();
        rig.cycle(54 * MS, Some(&cmd(3, CommandMode::Collect, [f64::NAN; 3])))
            .unwrap();
        assert_eq!(
            rig.arm.applied,
            vec![
                (0, None),
                (MS, Some([1.0, 0.0, 0.0])),
                (51 * MS, Some([1.0, 0.0, 0.0])),
                (52 * MS, None),
                (53 * MS, None),
                (54 * MS, None),
            ],
            "no command, fresh, at the timeout, stale, Rest, non-finite"
        );
        assert_eq!(rig.watchdog().rejected(), 1);
        assert_eq!(rig.watchdog().last_applied_seq(), 1);
        assert_eq!(rig.frames_captured(), 7);
        assert_eq!(rig.frames_dropped(), 0);
        assert_eq!(rig.next_frame().unwrap().map(|f| f.seq), Some(1));
        assert!(rig.next_frame().unwrap().is_none());
    }

    #[test]
    fn samples_keep_the_validity_rules() {
        let s = feature_sample(3, 42, Some([0.1, -0.2, 0.05]));
        assert_eq!(
            (
                s.seq,
                s.capture_time_ns,
                s.feature,
                s.valid,
                s.link_latency_ns
            ),
            (3, 42, [0.1, -0.2, 0.05], validity::VALID, 0)
        );
        let s = feature_sample(4, 43, None);
        assert_eq!((s.feature, s.valid), ([0.0; 3], validity::INVALID));
    }

    #[test]
    fn errors_read_plainly() {
        let e = HardwareError::Io {
            what: "reading the encoder",
            source: std::io::Error::other("encoder did not answer"),
        };
        assert!(e.to_string().starts_with("reading the encoder: "), "{e}");
        assert_eq!(HardwareError::Missing("no camera").to_string(), "no camera");
    }
}

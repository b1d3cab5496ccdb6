//! The `commands` stream (daemon → plant): the acceleration command of every servo cycle, what
//! the plant must do with it, and how a command names the hand state its cycle read.

use iceoryx2::prelude::*;

/// What the plant must do with a [`Command`] ([`Command::mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandMode {
    /// Bring the arm to rest within its own limits; `accel` is zero and must be ignored.
    Rest = 0,
    /// Track: apply `accel` until the next command.
    Track = 1,
    /// Exploration for sample collection: apply `accel` (object must be static or constant velocity).
    Collect = 2,
}

impl CommandMode {
    /// Decodes a wire value; unknown values decode to `None` (a plant must then rest).
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Rest),
            1 => Some(Self::Track),
            2 => Some(Self::Collect),
            _ => None,
        }
    }
}

/// An end-effector acceleration command, published by the daemon every servo cycle.
///
/// Besides the acceleration it carries the inputs of the cycle that produced it (the feature
/// sample read, the cycle's clock reading and the target), so that a recording of the command
/// stream is enough to replay the session into a fresh daemon and compare command by command.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Command")]
pub struct Command {
    /// Command counter, strictly increasing by one per servo cycle, starting at 1.
    pub seq: u64,
    /// `seq` of the newest accepted valid [`FeatureSample`](crate::ipc::FeatureSample) this command was computed from
    /// (0: none yet).
    pub feature_seq: u64,
    /// Capture time of that feature sample (CLOCK_MONOTONIC ns), for end-to-end latency.
    pub feature_capture_time_ns: u64,
    /// The cycle's clock reading given to the controller (CLOCK_MONOTONIC ns), taken after the
    /// newest feature was read; the command is sent within the cycle's compute time after it.
    /// In lockstep, the [`Tick::time_ns`](crate::ipc::Tick::time_ns) this command answers.
    pub send_time_ns: u64,
    /// End-effector acceleration ΔT_h = [ΔT_hX, ΔT_hY, ΔT_hZ], m/s², base frame.
    /// Always finite and within the daemon's configured limit.
    pub accel: [f64; 3],
    /// A [`CommandMode`] value.
    pub mode: u32,
    /// Velocity-generator regime of this cycle: 0 none, 1 approach, 2 slow-down, 3 PI.
    pub regime: u32,
    /// `seq` of the feature sample read in this cycle, accepted or not (0: none arrived).
    pub input_seq: u64,
    /// The target feature [x*, y*, z*] in force (zero when `target_set` is 0).
    pub target: [f64; 3],
    /// 1 when a target is set.
    pub target_set: u32,
    /// The [`HandState`](crate::ipc::HandState) read in this cycle, accepted or not, as [`hand_seq_wire`] of its `seq`
    /// (0: none arrived). Contract 8 (a reserved 0 before): what a replay needs to give the
    /// cycle the state it read. A plant ignores it.
    pub hand_seq: u32,
}

/// The [`Command::hand_seq`] of a [`HandState`](crate::ipc::HandState) with `seq`: `seq` itself below 2³² − 1, and
/// then counted round from 1 again (((seq − 1) mod (2³² − 1)) + 1), so that it is never 0, the
/// value of a cycle that read no hand state. At 1 kHz it repeats after 49 days; a replay picks
/// the recorded state with this value nearest the cycle's clock.
pub const fn hand_seq_wire(seq: u64) -> u32 {
    (seq.wrapping_sub(1) % (u32::MAX as u64)) as u32 + 1
}

//! The `ground_truth` stream (plant → observers): the simulated plant's true state, for
//! observers and metrics; the controller never reads it.

use iceoryx2::prelude::*;

/// Ground truth from a simulated plant, for observers and metrics only.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::GroundTruth")]
pub struct GroundTruth {
    /// Physics step counter.
    pub step: u64,
    /// Simulation time of this state (CLOCK_MONOTONIC ns).
    pub time_ns: u64,
    /// End-effector (hand) position T_h, metres, base frame.
    pub hand_pos: [f64; 3],
    /// End-effector velocity, m/s, base frame.
    pub hand_vel: [f64; 3],
    /// Object feature-point position, metres, base frame.
    pub object_pos: [f64; 3],
    /// `seq` of the last command the plant applied (0: none).
    pub last_command_seq: u64,
    /// 1 while the plant's command watchdog (or a Rest command) is bringing the arm to rest.
    pub resting: u32,
    /// Zero; reserved.
    pub reserved: u32,
}

//! The optional `hand_state` stream (plant → daemon, contract 6): the hand's measured velocity
//! and position, and which of them a state carries.

use iceoryx2::prelude::*;

/// Bits of [`HandState::valid`] (contract 6): which parts of a hand state are measurements.
pub mod hand_valid {
    /// [`super::HandState::vel`] is a measurement, taken at `vel_time_ns`.
    pub const VELOCITY: u32 = 1;
    /// [`super::HandState::pos`] is a measurement, taken at `pos_time_ns`.
    pub const POSITION: u32 = 2;
}

/// The hand's measured state in the arm's base frame, published by the plant on
/// [`service::HAND_STATE`](crate::ipc::service::HAND_STATE) (optional, contract 6). The daemon uses a fresh one for the hand
/// velocity and position instead of dead reckoning its own commands.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::HandState")]
pub struct HandState {
    /// Counter, strictly increasing by one per published state, starting at 1.
    pub seq: u64,
    /// When the velocity was measured, CLOCK_MONOTONIC ns (the clock of
    /// [`FeatureSample::capture_time_ns`](crate::ipc::FeatureSample::capture_time_ns)).
    pub vel_time_ns: u64,
    /// When the position was measured, CLOCK_MONOTONIC ns.
    pub pos_time_ns: u64,
    /// Hand (end-effector) velocity, m/s, base frame.
    pub vel: [f64; 3],
    /// Hand position, m, base frame (any fixed origin: the daemon uses displacements only).
    pub pos: [f64; 3],
    /// A bit set of [`hand_valid`]: which of `vel` and `pos` are measurements.
    pub valid: u32,
    /// Zero; reserved.
    pub reserved: u32,
}

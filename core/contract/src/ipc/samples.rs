//! The `samples` stream (daemon → client while collecting): one training sample.

use iceoryx2::prelude::*;

/// One training sample (s, V, ΔV, ΔT_h), streamed by the daemon while collecting.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::TrainingSample")]
pub struct TrainingSample {
    /// 1-based index of the sample in this collection run.
    pub index: u64,
    /// Capture time of the centre frame (CLOCK_MONOTONIC ns).
    pub time_ns: u64,
    /// Feature s(k) = [x, y, z], normalised image units.
    pub s: [f64; 3],
    /// Feature velocity V(k) = [u, v, w], normalised units per second.
    pub v: [f64; 3],
    /// Feature acceleration ΔV(k) = [Δu, Δv, Δw], normalised units per second².
    pub dv: [f64; 3],
    /// Commanded end-effector acceleration ΔT_h(k), m/s².
    pub accel: [f64; 3],
}

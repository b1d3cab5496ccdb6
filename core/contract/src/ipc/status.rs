//! The `status` topic (daemon → observers): the snapshot of the daemon's state, also returned
//! in every control response. What its coded fields mean is in `status_values`.

use iceoryx2::prelude::*;

/// A snapshot of the daemon's state. Published on [`service::STATUS`](crate::ipc::service::STATUS) and returned in every
/// [`Response`](crate::ipc::Response).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Status")]
pub struct Status {
    /// [`CONTRACT_VERSION`](crate::ipc::CONTRACT_VERSION).
    pub contract_version: u32,
    /// A [`Mode`](crate::ipc::Mode) value.
    pub mode: u32,
    /// A [`rest_reason`](crate::ipc::rest_reason) value.
    pub rest_reason: u32,
    /// 1 when a target is set.
    pub target_set: u32,
    /// Desired feature [x*, y*, z*].
    pub target: [f64; 3],
    /// Newest valid feature used by the loop.
    pub feature: [f64; 3],
    /// Euclidean feature error d = |s - s*| (0 when no target or no feature).
    pub error: f64,
    /// Velocity-generator regime in force: 0 none, 1 approach, 2 slow-down, 3 PI.
    pub regime: u32,
    /// 1 when a feature younger than the configured maximum age has been received.
    pub plant_connected: u32,
    /// Age of the newest feature at the last cycle, microseconds (u64::MAX: none yet).
    pub feature_age_us: u64,
    /// Servo cycles run since start.
    pub cycles: u64,
    /// Deadlines missed since start (cycles skipped by the skip policy).
    pub deadline_misses: u64,
    /// Feature samples rejected (non-finite, out of range, reordered, from the future).
    pub rejected_features: u64,
    /// Commands replaced by rest because the mapping output was not finite.
    pub faults: u64,
    /// Last commanded acceleration, m/s².
    pub last_accel: [f64; 3],
    /// The hand velocity the controller uses, m/s: measured (from a fresh [`HandState`](crate::ipc::HandState),
    /// brought forward to now) or dead-reckoned from the daemon's own commands
    /// ([`Status::hand_source`]).
    pub hand_vel_estimate: [f64; 3],
    /// Samples produced by the current (or last) collect run.
    pub collected: u64,
    /// Samples requested by the current (or last) collect run.
    pub collect_target: u64,
    /// Time of this snapshot (CLOCK_MONOTONIC ns).
    pub time_ns: u64,
    /// Real-time measures in force on the servo thread: a bit set of [`rt_flags`](crate::ipc::rt_flags).
    pub rt_flags: u32,
    /// SCHED_FIFO priority of the servo thread (0: SCHED_OTHER).
    pub rt_priority: u32,
    /// CPU the servo thread is pinned to (-1: not pinned).
    pub rt_cpu: i32,
    /// How a servo cycle is started: a [`trigger`](crate::ipc::trigger) value.
    pub trigger: u32,
    /// Training samples the servo loop dropped because the bounded queue to the sample
    /// publisher was full (status snapshots are superseded, not counted).
    pub dropped: u64,
    // --- contract 5 ---
    /// The camera's frame interval as measured from the capture times, microseconds (0: not
    /// measured yet).
    pub frame_interval_us: u64,
    /// The camera's latency as measured (age of a frame when the loop first saw it),
    /// microseconds (0: not measured yet).
    pub camera_latency_us: u64,
    /// The newest frame may be this old before the loop rests (latency + interval + the allowed
    /// dropout, capped by `servo.max_feature_age_ms`), microseconds.
    pub freshness_limit_us: u64,
    /// Standard deviation of the feature predicted to the last command (largest axis), feature
    /// units (0 when not tracking).
    pub prediction_sigma: f64,
    /// The measurement noise the estimator uses (measured when `estimator.adapt_noise`), per
    /// axis, feature units.
    pub feature_noise: [f64; 3],
    /// Rejected frames by reason: non-finite, out of range, old (older on arrival than the
    /// freshness limit), from the future, out of order. They sum to `rejected_features`.
    pub rejected_by_reason: [u64; 5],
    /// 1 while the loop tracks on the prediction because a frame is overdue (a dropout).
    pub bridging: u32,
    /// Where the hand velocity comes from: a [`hand_source`](crate::ipc::hand_source) value (contract 6; in contract 5
    /// this was a reserved 0, which reads as dead reckoning).
    pub hand_source: u32,
    /// Feature units per normalised image unit (`features.unit_scale`; 1: normalised).
    pub unit_scale: f64,
    // --- contract 6 ---
    /// Age of the newest accepted [`HandState`](crate::ipc::HandState) at the snapshot's cycle, from its velocity's
    /// time stamp, microseconds (u64::MAX: none yet).
    pub hand_state_age_us: u64,
    /// Hand states accepted since start.
    pub hand_states: u64,
    /// Rejected hand states by reason, in the order of [`hand_reject`](crate::ipc::hand_reject): non-finite, from the
    /// future, out of order, old, over the arm's limit.
    pub hand_rejected_by_reason: [u64; 5],
    /// Dead-reckoning drift |V_dr − V_meas| while both are available, m/s: the largest over the
    /// last complete drift window (`hand_state.drift_window_ms`); 0 without hand state.
    pub dr_drift: f64,
    /// Without hand state: the hand-velocity error of dead reckoning that the features reveal
    /// (docs/method.md, "Drift without hand state"), m/s; 0 when not estimated.
    pub feature_drift: f64,
    /// A bit set of [`drift_flags`](crate::ipc::drift_flags).
    pub drift_flags: u32,
    /// Which inputs of the network lay outside its training range at the last tracked cycle
    /// (contract 7; a reserved 0 in contract 6): a bit set of [`extrapolating`](crate::ipc::extrapolating). 0 when not
    /// tracking or with another controller.
    pub extrapolating: u32,
    // --- contract 7 ---
    /// `network-adaptive`: ‖G − I‖_F, how far the online correction G of the network's output
    /// has moved from the trained network (0: the trained network, or another controller).
    pub adapt_correction: f64,
    /// `network-adaptive`: G, row-major (all zero for another controller).
    pub adapt_gain: [f64; 9],
    /// `network-adaptive`: updates of G applied since start or the last reset.
    pub adapt_updates: u64,
    /// `network-adaptive`: updates refused (implausible, or G outside its bound).
    pub adapt_refused: u64,
    /// `network-adaptive`: fingerprint of the trained network G applies to (FNV-1a over its
    /// parameters' bits), so that a client folding G into a weights file can check it has the
    /// daemon's network (0 for another controller).
    pub weights_fingerprint: u64,
    /// `network-adaptive`: an [`adapt_state`](crate::ipc::adapt_state) value (0 for another controller).
    pub adapt_state: u32,
    /// The loop's speed-up in force over the configured PI gains, × 1000 (`generator.max_speedup`,
    /// docs/method.md §3, "The loop's bandwidth"): 1000 = the configured gains, 2000 = twice
    /// their bandwidth; 0 when not tracking, or from a daemon of contract 9 or older (a
    /// reserved 0 there).
    pub loop_speedup_milli: u32,
    // --- contract 7: the iceoryx2 housekeeping ---
    /// iceoryx2 files of this instance (under its root with its prefix, plus its shared-memory
    /// files), as the daemon's housekeeping last counted them (about once a second).
    pub iox_files: u64,
    /// Their total size, bytes.
    pub iox_bytes: u64,
    /// Of those, shared-memory segments (`/dev/shm`).
    pub iox_segments: u64,
    /// Their total size, bytes.
    pub iox_segment_bytes: u64,
    /// Leftover files of dead processes that the daemon's housekeeping removed since start
    /// (files iceoryx2's own dead-node cleanup cannot see; docs/operations.md).
    pub iox_leftovers_removed: u64,
    /// Dead nodes whose resources the daemon removed since start (iceoryx2's cleanup).
    pub iox_dead_nodes_removed: u64,
    // --- contract 11: the arm's lag and the ring guard ---
    /// The arm's lag measured from its hand state, µs (`generator.measure_arm_lag`,
    /// docs/method.md §3, "An arm that lags"): how long the hand's measured velocity trails the
    /// velocity the commands asked for; 0 until one is measured.
    pub arm_lag_us: u32,
    /// An [`arm_lag_model`](crate::ipc::arm_lag_model) value: which model fitted the measured
    /// lag best (0 none measured).
    pub arm_lag_model: u32,
    /// The ring guard's cap on the loop's speed-up, × 1000 (`generator.ring_guard`); 0 when it
    /// has found no ring.
    pub ring_cap_milli: u32,
    /// Zero; reserved.
    pub reserved8: u32,
}

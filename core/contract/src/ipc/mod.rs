//! The wire contract between `sim-plant` (or a real plant), `handeyed` and `handeyectl`.
//!
//! Every payload is `#[repr(C)]`, `Copy`, fixed-size, made only of `u32`, `u64` and `f64`, and
//! carries an explicit iceoryx2 `type_name`, so that a plant written in another language can
//! match it from `docs/ipc.md` alone. All services live under a configurable prefix (default
//! `handeye/`). Time stamps are CLOCK_MONOTONIC nanoseconds; features are normalised image
//! coordinates (focal length 1); accelerations are m/s² in the arm's base frame.

use iceoryx2::prelude::*;

pub mod explain;
mod ports;
pub use ports::*;

/// The iceoryx2 service flavour used by every handeye process (inter-process, shared memory).
pub type IoxService = iceoryx2::service::ipc::Service;

/// Version of this contract; bumped on any layout change. Carried in [`Status::contract_version`].
pub const CONTRACT_VERSION: u32 = 9;

/// Service name suffixes, appended to the configured prefix.
pub mod service {
    /// plant → daemon: [`super::FeatureSample`], publish-subscribe.
    pub const FEATURES: &str = "features";
    /// daemon → plant: [`super::Command`], publish-subscribe.
    pub const COMMANDS: &str = "commands";
    /// plant → observers: [`super::GroundTruth`], publish-subscribe. The controller never reads it.
    pub const GROUND_TRUTH: &str = "ground_truth";
    /// daemon → observers: [`super::Status`], publish-subscribe, 20 Hz.
    pub const STATUS: &str = "status";
    /// daemon → client during collect: [`super::TrainingSample`], publish-subscribe.
    pub const SAMPLES: &str = "samples";
    /// client ⇄ daemon: [`super::Request`] / [`super::Response`], request-response.
    pub const CONTROL: &str = "control";
    /// plant → daemon: event (no payload), notified after every [`super::FeatureSample`]; wakes
    /// the servo loop in `servo.trigger = "frame"`, `frame_wait = "event"`.
    pub const FRAME_EVENT: &str = "frame_event";
    /// plant → daemon: [`super::PlantLatency`], publish-subscribe: end-to-end latency
    /// histograms (capture → command received), one per reporting interval.
    pub const PLANT_LATENCY: &str = "plant_latency";
    /// client ⇄ daemon: [`super::ReportRequest`] / [`super::ReportResponse`], request-response:
    /// latency reports.
    pub const REPORT: &str = "report";
    /// Lockstep only, plant → daemon: [`super::Tick`], publish-subscribe. The plant waits for the
    /// [`super::Command`] answering each tick before it simulates the step.
    pub const LOCKSTEP_TICK: &str = "lockstep_tick";
    /// Lockstep only, driver → plant: [`super::Permit`], publish-subscribe: the plant may run
    /// steps below `until_step`.
    pub const LOCKSTEP_PERMIT: &str = "lockstep_permit";
    /// Lockstep only, plant → driver: [`super::Permit`], publish-subscribe: every step below
    /// `until_step` is done (its command applied, its frames and ground truth published).
    pub const LOCKSTEP_DONE: &str = "lockstep_done";
    /// plant → daemon (optional, contract 6): [`super::HandState`], publish-subscribe: the hand's
    /// measured velocity and position. A plant that publishes none is dead-reckoned.
    pub const HAND_STATE: &str = "hand_state";
}

/// Feature validity flag values ([`FeatureSample::valid`]).
pub mod validity {
    /// The feature could not be measured (object out of view, behind the camera, lost track).
    pub const INVALID: u32 = 0;
    /// The feature is a valid measurement.
    pub const VALID: u32 = 1;
}

/// One camera measurement of the object's image features, published by the plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::FeatureSample")]
pub struct FeatureSample {
    /// Frame counter, strictly increasing by one per captured frame, starting at 1.
    pub seq: u64,
    /// Exposure (capture) time, CLOCK_MONOTONIC, nanoseconds.
    pub capture_time_ns: u64,
    /// `[x, y, z]`: x, y = normalised image coordinates of the feature point (focal length 1);
    /// z = the stick's length in the image, in the same normalised units.
    pub feature: [f64; 3],
    /// [`validity::VALID`] or [`validity::INVALID`].
    pub valid: u32,
    /// Latency the bridge link added to this sample, ns (contract 9; a reserved 0 before): 0
    /// when the sample did not cross a `handeye-bridge` (a local plant writes 0). A receiving
    /// bridge sets it to the time from the sending bridge's take of the sample to its own
    /// local publication (mapped into one clock), adding to what an earlier hop wrote; it
    /// saturates at `u32::MAX` (4.29 s). The daemon records it in [`histogram::LINK`]; the
    /// capture time already includes it (the feature's age is the camera's latency plus this).
    pub link_latency_ns: u32,
}

/// Bits of [`HandState::valid`] (contract 6): which parts of a hand state are measurements.
pub mod hand_valid {
    /// [`super::HandState::vel`] is a measurement, taken at `vel_time_ns`.
    pub const VELOCITY: u32 = 1;
    /// [`super::HandState::pos`] is a measurement, taken at `pos_time_ns`.
    pub const POSITION: u32 = 2;
}

/// The hand's measured state in the arm's base frame, published by the plant on
/// [`service::HAND_STATE`] (optional, contract 6). The daemon uses a fresh one for the hand
/// velocity and position instead of dead reckoning its own commands.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::HandState")]
pub struct HandState {
    /// Counter, strictly increasing by one per published state, starting at 1.
    pub seq: u64,
    /// When the velocity was measured, CLOCK_MONOTONIC ns (the clock of
    /// [`FeatureSample::capture_time_ns`]).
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
    /// `seq` of the newest accepted valid [`FeatureSample`] this command was computed from
    /// (0: none yet).
    pub feature_seq: u64,
    /// Capture time of that feature sample (CLOCK_MONOTONIC ns), for end-to-end latency.
    pub feature_capture_time_ns: u64,
    /// The cycle's clock reading given to the controller (CLOCK_MONOTONIC ns), taken after the
    /// newest feature was read; the command is sent within the cycle's compute time after it.
    /// In lockstep, the [`Tick::time_ns`] this command answers.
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
    /// The [`HandState`] read in this cycle, accepted or not, as [`hand_seq_wire`] of its `seq`
    /// (0: none arrived). Contract 8 (a reserved 0 before): what a replay needs to give the
    /// cycle the state it read. A plant ignores it.
    pub hand_seq: u32,
}

/// The [`Command::hand_seq`] of a [`HandState`] with `seq`: `seq` itself below 2³² − 1, and
/// then counted round from 1 again (((seq − 1) mod (2³² − 1)) + 1), so that it is never 0, the
/// value of a cycle that read no hand state. At 1 kHz it repeats after 49 days; a replay picks
/// the recorded state with this value nearest the cycle's clock.
pub const fn hand_seq_wire(seq: u64) -> u32 {
    (seq.wrapping_sub(1) % (u32::MAX as u64)) as u32 + 1
}

/// Lockstep: the plant's request for the command of one step ([`service::LOCKSTEP_TICK`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Tick")]
pub struct Tick {
    /// Physics step index (0, 1, ...; a resent tick repeats it).
    pub step: u64,
    /// Simulated time of the step (CLOCK_MONOTONIC ns on the plant's virtual time line): the
    /// daemon's clock for the cycle, echoed in [`Command::send_time_ns`].
    pub time_ns: u64,
}

/// Lockstep pacing between a driver and the plant ([`service::LOCKSTEP_PERMIT`],
/// [`service::LOCKSTEP_DONE`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Permit")]
pub struct Permit {
    /// Permit: steps below this may run. Done: every step below this has run.
    pub until_step: u64,
    /// Done only: simulated time after the last step run (ns).
    pub time_ns: u64,
}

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

/// Kinds of client request ([`Request::kind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RequestKind {
    /// Read the status; never disturbs the loop.
    Status = 0,
    /// Set the desired feature to [`Request::target`] and track.
    SetTarget = 1,
    /// Clear the target and bring the arm to rest.
    Stop = 2,
    /// Start collecting [`Request::count`] samples with random seed [`Request::seed`].
    Collect = 3,
    /// Drop the online correction of a `network-adaptive` mapping (contract 7).
    ResetAdaptation = 4,
}

impl RequestKind {
    /// Decodes a wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Status),
            1 => Some(Self::SetTarget),
            2 => Some(Self::Stop),
            3 => Some(Self::Collect),
            4 => Some(Self::ResetAdaptation),
            _ => None,
        }
    }
}

/// A client request to the daemon.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Request")]
pub struct Request {
    /// A [`RequestKind`] value.
    pub kind: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// Desired feature [x*, y*, z*] for `SetTarget`, normalised image units.
    pub target: [f64; 3],
    /// Number of samples for `Collect`.
    pub count: u64,
    /// Random seed for `Collect`.
    pub seed: u64,
}

/// Result codes of a [`Response`].
pub mod result {
    /// Done.
    pub const OK: u32 = 0;
    /// Unknown request kind.
    pub const UNKNOWN_REQUEST: u32 = 1;
    /// A target component is not finite.
    pub const TARGET_NOT_FINITE: u32 = 2;
    /// A target component lies outside the configured feature range.
    pub const TARGET_OUT_OF_RANGE: u32 = 3;
    /// Collect requested with count 0 or above the configured maximum.
    pub const BAD_COUNT: u32 = 4;
    /// The servo loop's command queue is full; try again.
    pub const BUSY: u32 = 5;
    /// A collect run is in progress; stop it first.
    pub const COLLECTING: u32 = 6;
    /// Tracking requested but the daemon runs without a network (`mapping.weights = "none"`).
    pub const NO_NETWORK: u32 = 7;
    /// `ResetAdaptation` asked of a daemon whose mapping does not adapt (contract 7).
    pub const NOT_ADAPTIVE: u32 = 8;
}

/// Operating mode reported in [`Status::mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// The arm is commanded to rest (see [`Status::rest_reason`]).
    Rest = 0,
    /// Tracking the target.
    Track = 1,
    /// Collecting training samples.
    Collect = 2,
}

impl Mode {
    /// Lower-case name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            0 => "rest",
            1 => "track",
            2 => "collect",
            _ => "unknown",
        }
    }
}

/// Why the arm is at rest ([`Status::rest_reason`]).
pub mod rest_reason {
    /// Not resting.
    pub const NONE: u32 = 0;
    /// No target has been set.
    pub const NO_TARGET: u32 = 1;
    /// The newest feature is older than the configured maximum age (plant lost or camera stalled).
    pub const FEATURE_STALE: u32 = 2;
    /// The newest feature is flagged invalid (object out of view).
    pub const FEATURE_INVALID: u32 = 3;
    /// A client asked to stop.
    pub const STOPPED: u32 = 4;
    /// The mapping produced a non-finite output; the command was replaced by rest.
    pub const FAULT: u32 = 5;
    /// A collect run finished.
    pub const COLLECT_DONE: u32 = 6;
    /// The daemon is shutting down.
    pub const SHUTDOWN: u32 = 7;
    /// Tracking, but waiting for a third valid frame to estimate the feature velocity and
    /// acceleration.
    pub const WARMING_UP: u32 = 8;
    /// Frames are missing and the feature predicted across the gap has grown too uncertain
    /// (contract 5).
    pub const UNCERTAIN: u32 = 9;
    /// A collect run was stopped because the features show that dead reckoning drifts
    /// (contract 6): without a hand state the box would no longer hold.
    pub const DRIFT: u32 = 10;

    /// Name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            NONE => "none",
            NO_TARGET => "no-target",
            FEATURE_STALE => "feature-stale",
            FEATURE_INVALID => "feature-invalid",
            STOPPED => "stopped",
            FAULT => "fault",
            COLLECT_DONE => "collect-done",
            SHUTDOWN => "shutdown",
            WARMING_UP => "warming-up",
            UNCERTAIN => "prediction-uncertain",
            DRIFT => "drift",
            _ => "unknown",
        }
    }
}

/// A snapshot of the daemon's state. Published on [`service::STATUS`] and returned in every
/// [`Response`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Status")]
pub struct Status {
    /// [`CONTRACT_VERSION`].
    pub contract_version: u32,
    /// A [`Mode`] value.
    pub mode: u32,
    /// A [`rest_reason`] value.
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
    /// The hand velocity the controller uses, m/s: measured (from a fresh [`HandState`],
    /// brought forward to now) or dead-reckoned from the daemon's own commands
    /// ([`Status::hand_source`]).
    pub hand_vel_estimate: [f64; 3],
    /// Samples produced by the current (or last) collect run.
    pub collected: u64,
    /// Samples requested by the current (or last) collect run.
    pub collect_target: u64,
    /// Time of this snapshot (CLOCK_MONOTONIC ns).
    pub time_ns: u64,
    /// Real-time measures in force on the servo thread: a bit set of [`rt_flags`].
    pub rt_flags: u32,
    /// SCHED_FIFO priority of the servo thread (0: SCHED_OTHER).
    pub rt_priority: u32,
    /// CPU the servo thread is pinned to (-1: not pinned).
    pub rt_cpu: i32,
    /// How a servo cycle is started: a [`trigger`] value.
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
    /// Where the hand velocity comes from: a [`hand_source`] value (contract 6; in contract 5
    /// this was a reserved 0, which reads as dead reckoning).
    pub hand_source: u32,
    /// Feature units per normalised image unit (`features.unit_scale`; 1: normalised).
    pub unit_scale: f64,
    // --- contract 6 ---
    /// Age of the newest accepted [`HandState`] at the snapshot's cycle, from its velocity's
    /// time stamp, microseconds (u64::MAX: none yet).
    pub hand_state_age_us: u64,
    /// Hand states accepted since start.
    pub hand_states: u64,
    /// Rejected hand states by reason, in the order of [`hand_reject`]: non-finite, from the
    /// future, out of order, old, over the arm's limit.
    pub hand_rejected_by_reason: [u64; 5],
    /// Dead-reckoning drift |V_dr − V_meas| while both are available, m/s: the largest over the
    /// last complete drift window (`hand_state.drift_window_ms`); 0 without hand state.
    pub dr_drift: f64,
    /// Without hand state: the hand-velocity error of dead reckoning that the features reveal
    /// (docs/method.md, "Drift without hand state"), m/s; 0 when not estimated.
    pub feature_drift: f64,
    /// A bit set of [`drift_flags`].
    pub drift_flags: u32,
    /// Which inputs of the network lay outside its training range at the last tracked cycle
    /// (contract 7; a reserved 0 in contract 6): a bit set of [`extrapolating`]. 0 when not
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
    /// `network-adaptive`: an [`adapt_state`] value (0 for another controller).
    pub adapt_state: u32,
    /// Zero; reserved.
    pub reserved7: u32,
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
}

/// Bits of [`Status::extrapolating`] (contract 7): the network's inputs outside the box it was
/// trained on (`docs/method.md` §4, "Beyond the training range").
pub mod extrapolating {
    /// Bit i (0 ≤ i < 9) is input i: x, y, z (the feature), u, v, w (its velocity), Δu, Δv, Δw
    /// (the planned feature acceleration).
    pub const INPUT_NAMES: [&str; 9] = ["x", "y", "z", "u", "v", "w", "du", "dv", "dw"];
    /// The feature s (bits 0–2): the loop is tracking a target or an object position the network
    /// never saw.
    pub const FEATURE: u32 = 0b111;
    /// The weights carry no training range, so whether the network extrapolates is unknown.
    pub const RANGE_UNKNOWN: u32 = 1 << 9;

    /// The set bits' names, joined by `,` ("" for none).
    pub fn describe(bits: u32) -> String {
        if bits & RANGE_UNKNOWN != 0 {
            return "unknown (the weights record no training range)".into();
        }
        let names: Vec<&str> = (0..9)
            .filter(|i| bits & (1 << i) != 0)
            .map(|i| INPUT_NAMES[i])
            .collect();
        names.join(",")
    }
}

/// Values of [`Status::adapt_state`] (contract 7): what the online correction did at the last
/// tracked frame.
pub mod adapt_state {
    /// Not an adaptive mapping.
    pub const OFF: u32 = 0;
    /// G was updated.
    pub const LEARNED: u32 = 1;
    /// Waiting for the hand to move enough (excitation).
    pub const WAITING: u32 = 2;
    /// Frozen: a frame gap (dropout) or a filter reset.
    pub const FROZEN_GAP: u32 = 3;
    /// Frozen: the estimator's uncertainty is too high.
    pub const FROZEN_UNCERTAIN: u32 = 4;
    /// The last update was refused (implausible, or outside the bound).
    pub const REFUSED: u32 = 5;

    /// Name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            OFF => "off",
            LEARNED => "learned",
            WAITING => "waiting-for-motion",
            FROZEN_GAP => "frozen-gap",
            FROZEN_UNCERTAIN => "frozen-uncertain",
            REFUSED => "refused",
            _ => "unknown",
        }
    }
}

/// Values of [`Status::hand_source`] (contract 6): where the hand velocity comes from.
pub mod hand_source {
    /// Dead reckoning from the daemon's own commands (no fresh hand state).
    pub const DEAD_RECKONING: u32 = 0;
    /// A fresh [`super::HandState`], brought forward to now by the commands since its time.
    pub const MEASURED: u32 = 1;
    /// Cross-fading from dead reckoning to the measurement (`hand_state.crossfade_ms`).
    pub const BLENDING: u32 = 2;

    /// Name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            DEAD_RECKONING => "dead-reckoning",
            MEASURED => "measured",
            BLENDING => "blending",
            _ => "unknown",
        }
    }
}

/// Indices of [`Status::hand_rejected_by_reason`] (contract 6).
pub mod hand_reject {
    /// A component of a field flagged valid is not finite.
    pub const NON_FINITE: usize = 0;
    /// A time stamp lies ahead of the daemon's clock (beyond 1 ms).
    pub const FUTURE: usize = 1;
    /// `seq` or a time stamp not after the previous accepted state's.
    pub const OUT_OF_ORDER: usize = 2;
    /// Older on arrival than `hand_state.max_age_ms`.
    pub const OLD: usize = 3;
    /// A velocity beyond the arm's limit (`limits.max_speed` × `hand_state.speed_margin`).
    pub const OVER_LIMIT: usize = 4;
    /// Names used by the CLI and JSON.
    pub const NAMES: [&str; 5] = ["non-finite", "future", "out-of-order", "old", "over-limit"];
}

/// Bits of [`Status::drift_flags`] (contract 6).
pub mod drift_flags {
    /// `dr_drift` or `feature_drift` exceeds `hand_state.drift_limit` (m/s).
    pub const DRIFTING: u32 = 1;
    /// A collect run was stopped because dead reckoning drifts (rest reason `drift`).
    pub const COLLECT_STOPPED: u32 = 2;
}

/// Bits of [`Status::rt_flags`]: which real-time measures are in force.
pub mod rt_flags {
    /// The servo thread runs under SCHED_FIFO ([`super::Status::rt_priority`]).
    pub const FIFO: u32 = 1;
    /// The servo thread is pinned to [`super::Status::rt_cpu`].
    pub const PINNED: u32 = 2;
    /// The daemon's memory is locked (`mlockall(MCL_CURRENT | MCL_FUTURE)`).
    pub const MEMORY_LOCKED: u32 = 4;
    /// `/dev/cpu_dma_latency` is held open at 0.
    pub const DMA_LATENCY: u32 = 8;
}

/// Values of [`Status::trigger`]: what starts a servo cycle.
pub mod trigger {
    /// A fixed-rate clock (absolute deadlines every period).
    pub const FIXED_RATE: u32 = 0;
    /// A new feature sample, woken by the plant's `frame_event` notification; the period is a
    /// watchdog.
    pub const FRAME_EVENT: u32 = 1;
    /// A new feature sample, found by busy-polling the subscriber; the period is a watchdog.
    pub const FRAME_POLL: u32 = 2;
    /// Lockstep: a [`super::Tick`] from the plant; time is the plant's simulated time.
    pub const LOCKSTEP: u32 = 3;

    /// Name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            FIXED_RATE => "fixed-rate",
            FRAME_EVENT => "frame-event",
            FRAME_POLL => "frame-poll",
            LOCKSTEP => "lockstep",
            _ => "unknown",
        }
    }
}

/// The daemon's answer to a [`Request`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Response")]
pub struct Response {
    /// A [`result`] code.
    pub result: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// The newest status snapshot, taken before the request is applied (poll `Status` to see
    /// its effect).
    pub status: Status,
}

/// Capacity of the byte payloads of [`PlantLatency`] and [`ReportResponse`].
pub const BLOB_CAPACITY: usize = 16 * 1024;

/// Number of latency histograms in a report (indices: [`histogram`]).
pub const HISTOGRAMS: usize = 6;

/// Indices and names of the latency histograms in [`ReportScope::histograms`]. Every value is in
/// nanoseconds.
pub mod histogram {
    /// Wake-up latency: actual minus scheduled start of a timer-started servo cycle.
    pub const WAKEUP: usize = 0;
    /// Cycle compute time: newest feature read → command sent.
    pub const COMPUTE: usize = 1;
    /// Age of a feature (since its capture) in the cycle that first uses it.
    pub const FEATURE_AGE: usize = 2;
    /// Interval between the starts of two successive servo cycles.
    pub const PERIOD: usize = 3;
    /// End to end, recorded by the plant: feature capture → first command computed from that
    /// feature received at the plant.
    pub const END_TO_END: usize = 4;
    /// Latency the bridge link added to a feature ([`super::FeatureSample::link_latency_ns`]),
    /// recorded by the daemon in the cycle that first uses the feature, only for features that
    /// crossed a bridge (contract 9; empty with a local plant). Part of [`FEATURE_AGE`].
    pub const LINK: usize = 5;
    /// Names used by the CLI, JSON and the tags of the HdrHistogram interval log.
    pub const NAMES: [&str; super::HISTOGRAMS] =
        ["wakeup", "compute", "feature_age", "period", "e2e", "link"];
}

/// End-to-end latency measured by the plant over one interval: a serialized HdrHistogram.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::PlantLatency")]
pub struct PlantLatency {
    /// Report counter of this plant run, from 1.
    pub seq: u64,
    /// Start of the interval (CLOCK_MONOTONIC ns).
    pub start_time_ns: u64,
    /// End of the interval (CLOCK_MONOTONIC ns).
    pub end_time_ns: u64,
    /// Values recorded in the interval.
    pub count: u64,
    /// Bytes used in `data`.
    pub len: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// The interval's histogram of feature capture → command receipt, ns, in the HdrHistogram
    /// "V2 compressed" (deflate) encoding; only what was recorded in this interval.
    pub data: [u8; BLOB_CAPACITY],
}

impl Default for PlantLatency {
    fn default() -> Self {
        Self {
            seq: 0,
            start_time_ns: 0,
            end_time_ns: 0,
            count: 0,
            len: 0,
            reserved: 0,
            data: [0; BLOB_CAPACITY],
        }
    }
}

/// Kinds of [`ReportRequest`].
pub mod report_kind {
    /// Answer with the summaries only.
    pub const SUMMARY: u32 = 0;
    /// Clear the since-start and interval histograms, then answer with the (empty) summaries.
    pub const RESET: u32 = 1;
    /// Answer with the summaries and a chunk of an HdrHistogram interval log
    /// ([`super::ReportRequest::which`]).
    pub const HDR_LOG: u32 = 2;
}

/// Which log a [`report_kind::HDR_LOG`] request pages through.
pub mod report_log {
    /// Every retained interval, each histogram tagged with its name.
    pub const INTERVALS: u32 = 0;
    /// One interval per histogram covering the time since start (or reset).
    pub const TOTALS: u32 = 1;
}

/// Result codes of a [`ReportResponse`].
pub mod report_result {
    /// Done.
    pub const OK: u32 = 0;
    /// Unknown kind or log.
    pub const UNKNOWN_REQUEST: u32 = 1;
    /// The snapshot being paged through was replaced; start again at offset 0.
    pub const STALE_SNAPSHOT: u32 = 2;
    /// The offset lies beyond the snapshot's length.
    pub const BAD_OFFSET: u32 = 3;
}

/// A request for latency reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::ReportRequest")]
pub struct ReportRequest {
    /// A [`report_kind`] value.
    pub kind: u32,
    /// A [`report_log`] value (HDR_LOG only).
    pub which: u32,
    /// Snapshot id from the answer to offset 0; ignored at offset 0 (HDR_LOG only).
    pub snapshot: u64,
    /// Byte offset into the log (HDR_LOG only); 0 takes a new snapshot.
    pub offset: u64,
}

/// Percentiles of one latency histogram, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LatencySummary {
    /// Values recorded.
    pub count: u64,
    /// Smallest value (0 when empty).
    pub min_ns: u64,
    /// Largest value (0 when empty).
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
    /// 50th percentile.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p99_9_ns: u64,
    /// 99.99th percentile.
    pub p99_99_ns: u64,
}

/// The latency histograms over one span of time.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ReportScope {
    /// Start of the span (CLOCK_MONOTONIC ns; 0: nothing recorded yet).
    pub start_time_ns: u64,
    /// End of the span (CLOCK_MONOTONIC ns).
    pub end_time_ns: u64,
    /// Servo cycles run in the span.
    pub cycles: u64,
    /// Of those, cycles started by a new frame (frame trigger).
    pub frame_cycles: u64,
    /// Deadlines missed in the span (skip policy).
    pub deadline_misses: u64,
    /// Wake-ups more than one period late in the span, each skipping one or more deadlines
    /// (contract version 4): the count cyclictest's overrun statistics compare with.
    pub late_wakeups: u64,
    /// One summary per histogram, indexed by [`histogram`].
    pub histograms: [LatencySummary; HISTOGRAMS],
}

/// The daemon's answer to a [`ReportRequest`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::ReportResponse")]
pub struct ReportResponse {
    /// A [`report_result`] code.
    pub result: u32,
    /// [`CONTRACT_VERSION`].
    pub contract_version: u32,
    /// Since the daemon started, or since the last reset (complete intervals, plus the plant's
    /// end-to-end reports received so far).
    pub since_start: ReportScope,
    /// The last complete reporting interval.
    pub last_interval: ReportScope,
    /// Id of the log snapshot this chunk belongs to (HDR_LOG).
    pub snapshot: u64,
    /// Length of the whole log snapshot, bytes (HDR_LOG).
    pub total_len: u64,
    /// Offset of this chunk in the log (HDR_LOG).
    pub offset: u64,
    /// Bytes used in `chunk`.
    pub chunk_len: u64,
    /// Bytes `offset .. offset + chunk_len` of the log (text, ASCII).
    pub chunk: [u8; BLOB_CAPACITY],
}

impl Default for ReportResponse {
    fn default() -> Self {
        Self {
            result: report_result::OK,
            contract_version: CONTRACT_VERSION,
            since_start: ReportScope::default(),
            last_interval: ReportScope::default(),
            snapshot: 0,
            total_len: 0,
            offset: 0,
            chunk_len: 0,
            chunk: [0; BLOB_CAPACITY],
        }
    }
}

#[cfg(test)]
mod doc_facts_tests;
#[cfg(test)]
pub(crate) mod layout_tests;

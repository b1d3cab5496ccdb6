//! The values and bit sets of [`super::Status`]'s coded fields: the mode and why the arm rests,
//! the real-time measures and the trigger, the hand's source and rejections, drift, the
//! network's extrapolation and the adaptive correction's state; with the names the CLI and
//! JSON use.

/// Operating mode reported in [`Status::mode`](crate::ipc::Status::mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// The arm is commanded to rest (see [`Status::rest_reason`](crate::ipc::Status::rest_reason)).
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

/// Why the arm is at rest ([`Status::rest_reason`](crate::ipc::Status::rest_reason)).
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

/// Bits of [`Status::extrapolating`](crate::ipc::Status::extrapolating) (contract 7): the network's inputs outside the box it was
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

/// Values of [`Status::arm_lag_model`](crate::ipc::Status::arm_lag_model) (contract 11).
pub mod arm_lag_model {
    /// No lag measured.
    pub const NONE: u32 = 0;
    /// The hand's velocity follows the asked one with a first-order lag of `arm_lag_us`.
    pub const FIRST_ORDER: u32 = 1;
    /// The hand's velocity is the asked one `arm_lag_us` late (a pure delay).
    pub const DELAY: u32 = 2;

    /// Name used by the CLI and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            NONE => "none",
            FIRST_ORDER => "first-order",
            DELAY => "delay",
            _ => "unknown",
        }
    }
}

/// Values of [`Status::adapt_state`](crate::ipc::Status::adapt_state) (contract 7): what the online correction did at the last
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

/// Values of [`Status::hand_source`](crate::ipc::Status::hand_source) (contract 6): where the hand velocity comes from.
pub mod hand_source {
    /// Dead reckoning from the daemon's own commands (no fresh hand state).
    pub const DEAD_RECKONING: u32 = 0;
    /// A fresh [`super::HandState`](crate::ipc::HandState), brought forward to now by the commands since its time.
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

/// Indices of [`Status::hand_rejected_by_reason`](crate::ipc::Status::hand_rejected_by_reason) (contract 6).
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

/// Bits of [`Status::drift_flags`](crate::ipc::Status::drift_flags) (contract 6).
pub mod drift_flags {
    /// `dr_drift` or `feature_drift` exceeds `hand_state.drift_limit` (m/s).
    pub const DRIFTING: u32 = 1;
    /// A collect run was stopped because dead reckoning drifts (rest reason `drift`).
    pub const COLLECT_STOPPED: u32 = 2;
}

/// Bits of [`Status::rt_flags`](crate::ipc::Status::rt_flags): which real-time measures are in force.
pub mod rt_flags {
    /// The servo thread runs under SCHED_FIFO ([`super::Status::rt_priority`](crate::ipc::Status::rt_priority)).
    pub const FIFO: u32 = 1;
    /// The servo thread is pinned to [`super::Status::rt_cpu`](crate::ipc::Status::rt_cpu).
    pub const PINNED: u32 = 2;
    /// The daemon's memory is locked (`mlockall(MCL_CURRENT | MCL_FUTURE)`).
    pub const MEMORY_LOCKED: u32 = 4;
    /// `/dev/cpu_dma_latency` is held open at 0.
    pub const DMA_LATENCY: u32 = 8;
}

/// Values of [`Status::trigger`](crate::ipc::Status::trigger): what starts a servo cycle.
pub mod trigger {
    /// A fixed-rate clock (absolute deadlines every period).
    pub const FIXED_RATE: u32 = 0;
    /// A new feature sample, woken by the plant's `frame_event` notification; the period is a
    /// watchdog.
    pub const FRAME_EVENT: u32 = 1;
    /// A new feature sample, found by busy-polling the subscriber; the period is a watchdog.
    pub const FRAME_POLL: u32 = 2;
    /// Lockstep: a [`super::Tick`](crate::ipc::Tick) from the plant; time is the plant's simulated time.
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

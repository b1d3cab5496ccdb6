//! The raw `handeyed` TOML document: one struct per section, exactly as written, with the
//! defaults of every key (validated into [`super::DaemonConfig`] by
//! [`RawDaemonConfig::validate`]).

use super::estimator::RawEstimator;
use super::hand_state::RawHandState;
use super::RawIpc;
use handeye_control::generator::GeneratorParams;
use handeye_control::mapping::ControllerKind;
use handeye_control::network::{Extrapolation, PlanReach};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::PathBuf;

/// The whole raw document.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawDaemonConfig {
    /// `[ipc]`.
    pub ipc: RawIpc,
    /// `[servo]`.
    pub servo: RawServo,
    /// `[generator]`.
    pub generator: RawGenerator,
    /// `[limits]`.
    pub limits: RawLimits,
    /// `[mapping]`.
    pub mapping: RawMapping,
    /// `[features]`.
    pub features: RawFeatures,
    /// `[estimator]`.
    pub estimator: RawEstimator,
    /// `[collect]`.
    pub collect: RawCollect,
    /// `[hand_state]`.
    pub hand_state: RawHandState,
    /// `[rt]`.
    pub rt: RawRt,
    /// `[report]`.
    pub report: RawReport,
}

/// `[servo]`: the fixed-rate loop.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawServo {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Cap on the newest feature's age (ms); the freshness limit derived from the measured
    /// camera never exceeds it.
    pub max_feature_age_ms: f64,
    /// Rate of the status topic, Hz.
    pub status_rate_hz: f64,
    /// What starts a cycle: "fixed-rate", "frame" or "lockstep".
    pub trigger: ServoTrigger,
    /// In frame mode only, how a new frame is noticed: "event" (when absent) or "poll". Refused
    /// with another trigger.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame_wait: Option<FrameWait>,
}

/// `servo.trigger` as written. Validation combines it with `servo.frame_wait` into the loop's
/// [`super::Trigger`], refusing a `frame_wait` with another trigger.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ServoTrigger {
    /// `"fixed-rate"`: absolute deadlines every period.
    #[default]
    FixedRate,
    /// `"frame"`: a new feature sample (the period is a watchdog).
    Frame,
    /// `"lockstep"`: one cycle per tick of a lockstep plant.
    Lockstep,
}

impl ServoTrigger {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::FixedRate => "fixed-rate",
            Self::Frame => "frame",
            Self::Lockstep => "lockstep",
        }
    }
}

/// `servo.frame_wait` as written: how frame mode notices a new frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameWait {
    /// `"event"`: sleep on the plant's `frame_event` notification (the default in frame mode).
    Event,
    /// `"poll"`: busy-poll the feature subscriber.
    Poll,
}

impl FrameWait {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::Poll => "poll",
        }
    }
}

/// Where the network comes from (`mapping.weights`, and `handeyed --weights`): `"builtin"`,
/// `"none"`, or any other non-empty string, a path. Read and written as that one string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WeightsSource {
    /// `"builtin"`: the default network compiled into the binary.
    Builtin,
    /// `"none"`: no network; tracking is refused, collecting works.
    None,
    /// A weights file.
    File(PathBuf),
}

impl WeightsSource {
    /// The accepted values, for messages.
    pub const ACCEPTED: &'static str = "use \"builtin\", \"none\" or a path";

    /// Parses the config spelling; an empty string is refused.
    pub fn parse(s: &str) -> Result<Self, String> {
        Ok(match s {
            "builtin" => Self::Builtin,
            "none" => Self::None,
            "" => return Err(format!("empty; {}", Self::ACCEPTED)),
            p => Self::File(PathBuf::from(p)),
        })
    }

    /// The config spelling (a path as written, lossily if it is not UTF-8).
    pub fn spelling(&self) -> std::borrow::Cow<'_, str> {
        match self {
            Self::Builtin => "builtin".into(),
            Self::None => "none".into(),
            Self::File(p) => p.to_string_lossy(),
        }
    }
}

impl Serialize for WeightsSource {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.spelling())
    }
}

impl<'de> Deserialize<'de> for WeightsSource {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::parse(&s).map_err(serde::de::Error::custom)
    }
}

impl Default for RawServo {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            max_feature_age_ms: 500.0,
            status_rate_hz: 20.0,
            trigger: ServoTrigger::FixedRate,
            frame_wait: None,
        }
    }
}

/// `[rt]`: real-time measures for the servo thread.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawRt {
    /// SCHED_FIFO priority 1..=99; 0 = SCHED_OTHER.
    pub priority: u32,
    /// CPU to pin the servo thread to; -1 = no pinning.
    pub cpu: i64,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Stack touched before the loop, KiB.
    pub prefault_stack_kib: u64,
    /// Hold /dev/cpu_dma_latency at 0.
    pub cpu_dma_latency: bool,
    /// Never hand heap memory back to the kernel (glibc: mallopt M_TRIM_THRESHOLD -1,
    /// M_MMAP_MAX 0), so that no thread's free() unmaps memory and sends TLB shootdowns to the
    /// servo CPU.
    pub retain_heap: bool,
}

impl Default for RawRt {
    fn default() -> Self {
        Self {
            priority: 80,
            cpu: 1,
            lock_memory: true,
            prefault_stack_kib: 256,
            cpu_dma_latency: true,
            retain_heap: true,
        }
    }
}

/// `[report]`: latency histograms and reports.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawReport {
    /// Length of one reporting interval, ms.
    pub interval_ms: f64,
    /// Intervals kept for the interval log.
    pub log_intervals: u64,
    /// Where SIGTERM writes the final JSON report (and the interval log beside it); empty = none.
    pub final_path: String,
}

impl Default for RawReport {
    fn default() -> Self {
        Self {
            interval_ms: 1000.0,
            log_intervals: 600,
            final_path: String::new(),
        }
    }
}

/// `[generator]`: the feature-space velocity generator (paper §4.1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawGenerator {
    /// PI gain c1 of eq. (6), 1/s.
    pub c1: f64,
    /// PI gain c2 of eq. (6), dimensionless.
    pub c2: f64,
    /// Regime threshold d1 (normalised feature units); the PI regime is left beyond it only
    /// when its plan exceeds `max_feature_speed`.
    pub d1: f64,
    /// Regime threshold d2 (normalised feature units), 0 < d2 < d1.
    pub d2: f64,
    /// The PI step T_pi, s: the horizon over which ΔV' is to be achieved.
    pub pi_step_s: f64,
    /// Regimes 1–2: planned speed never exceeds approach_gain · d, 1/s.
    pub approach_gain: f64,
    /// Regimes 1–2: rate at which the planned speed may rise or fall, 1/s².
    pub speed_ramp: f64,
    /// Regimes 1–2: absolute cap on the planned feature speed, 1/s. The PI regime is left
    /// (at d ≥ d1) only when its own plan exceeds it.
    pub max_feature_speed: f64,
    /// Regime 2: the "relatively low" hand speed the slow-down aims for, m/s.
    pub low_hand_speed: f64,
    /// The loop may run up to this many times faster than c1, c2 and pi_step_s make it
    /// (c1 → α·c1, pi_step_s → pi_step_s/α: the same damping, α times the bandwidth), for the
    /// mappings that get the disturbance feed-forward; 1 keeps the gains as configured.
    pub max_speedup: f64,
    /// The speed-up α is the feature estimator's bandwidth over this many times the loop's
    /// natural frequency, within [1, max_speedup].
    pub speedup_separation: f64,
    /// The loop may run down to this fraction of the bandwidth c1, c2 and pi_step_s give it,
    /// while the feature estimator is slow (a noisy camera on a still object); 1 never slows it.
    pub min_speedup: f64,
    /// The loop is slowed while the feature estimator's bandwidth at the process noise in force
    /// is below this many times the loop's natural frequency: α = bandwidth / (this · ω₀),
    /// within [min_speedup, 1].
    pub slowdown_separation: f64,
    /// The arm's velocity lag, ms: the time constant with which its velocity follows the
    /// commands (0: not stated). The loop's bandwidth is kept below `lag_separation` over it.
    pub arm_lag_ms: f64,
    /// The loop's bandwidth (rad/s) times the arm's lag (s) is kept at most this.
    pub lag_separation: f64,
    /// Cut the loop's bandwidth when it rings.
    pub ring_guard: bool,
    /// Measure the arm's lag from its hand state and cap the bandwidth for it.
    pub measure_arm_lag: bool,
}

impl Default for RawGenerator {
    fn default() -> Self {
        let p = GeneratorParams::default();
        Self {
            c1: p.c1,
            c2: p.c2,
            d1: p.d1,
            d2: p.d2,
            pi_step_s: p.pi_step_s,
            approach_gain: p.approach_gain,
            speed_ramp: p.speed_ramp,
            max_feature_speed: p.max_feature_speed,
            low_hand_speed: p.low_hand_speed,
            max_speedup: p.max_speedup,
            speedup_separation: p.speedup_separation,
            min_speedup: p.min_speedup,
            slowdown_separation: p.slowdown_separation,
            arm_lag_ms: p.arm_lag_s * 1e3,
            lag_separation: p.lag_separation,
            ring_guard: p.ring_guard,
            measure_arm_lag: p.measure_arm_lag,
        }
    }
}

/// `[limits]`: what the daemon will ever command.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawLimits {
    /// Norm limit on the commanded acceleration, m/s².
    pub max_accel: f64,
    /// Norm limit on the dead-reckoned hand speed, m/s.
    pub max_speed: f64,
}

impl Default for RawLimits {
    fn default() -> Self {
        Self {
            max_accel: 2.0,
            max_speed: 0.2,
        }
    }
}

/// `[mapping]`: the inverse visual mapping.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawMapping {
    /// Weights file; "builtin" = the default network compiled into the binary; "none" = no
    /// network (the daemon can then only collect).
    pub weights: WeightsSource,
    /// Subtract f(s, 0, 0) so that a network bias cannot hold the error off zero.
    pub cancel_bias: bool,
    /// What the network does with a feature outside its training range: "scale-depth" (the
    /// nearest trained feature, with V and ΔV rescaled to its depth), "clamp" (the nearest trained
    /// feature) or "off" (the plain network).
    pub extrapolation: Extrapolation,
    /// A planned feature acceleration beyond the box the network was trained on: "box" (scaled
    /// into it) or "ray" (the network extrapolated along the plan's ray).
    pub plan_reach: PlanReach,
    /// "network" | "network-adaptive" | "jacobian-oracle" | "broyden" | "dynamic-broyden" |
    /// "p-ibvs".
    pub controller: ControllerKind,
    /// Plant config the calibrated controllers (jacobian-oracle, p-ibvs) read; "" = none.
    pub oracle_plant: String,
    /// Broyden step α ∈ (0, 1].
    pub broyden_step: f64,
    /// Smallest hand displacement between frames that updates a Broyden estimate, m.
    pub broyden_min_motion_m: f64,
    /// Smallest conditioning of an estimated Jacobian accepted after an update, (0, 1].
    pub broyden_min_conditioning: f64,
    /// Acceleration of the initial exploratory motion of the Broyden estimators, m/s².
    pub explore_accel: f64,
    /// Phase length of the exploratory motion, s.
    pub explore_step_s: f64,
    /// Forgetting factor of dynamic Broyden's RLS, per frame, (0, 1].
    pub rls_forgetting: f64,
    /// Initial RLS covariance P = p0·I.
    pub rls_initial_covariance: f64,
    /// trace(P) above which the RLS covariance is no longer inflated (anti-wind-up).
    pub rls_max_covariance: f64,
    /// P-IBVS gain λ, 1/s.
    pub p_ibvs_gain: f64,
    /// P-IBVS hand-velocity loop time constant τ, s.
    pub p_ibvs_velocity_time_s: f64,
    /// network-adaptive: hand displacement over a baseline before it updates the correction, m.
    pub adapt_min_motion_m: f64,
    /// network-adaptive: a baseline that has not moved enough within this time restarts, s.
    pub adapt_max_baseline_s: f64,
    /// network-adaptive: prior standard deviation of each entry of G⁻¹ (prior G = I).
    pub adapt_prior_std: f64,
    /// network-adaptive: time constant of the pull back toward the trained network, s.
    pub adapt_recall_time_s: f64,
    /// network-adaptive: bound on ‖G − I‖_F.
    pub adapt_max_correction: f64,
    /// network-adaptive: smallest conditioning of G accepted, (0, 1].
    pub adapt_min_conditioning: f64,
    /// network-adaptive: no learning while the estimator's posterior σ exceeds this,
    /// normalised feature units.
    pub adapt_max_sigma: f64,
    /// network-adaptive: relative error assumed of the network's own Jacobian.
    pub adapt_model_error: f64,
    /// network-adaptive: prior standard deviation of the object's feature motion, normalised
    /// units per s.
    pub adapt_target_rate: f64,
    /// network-adaptive: random-walk intensity of the object's feature motion, normalised units
    /// per s².
    pub adapt_target_accel: f64,
    /// network-adaptive: dead band of the applied correction in ‖G − I‖_F.
    pub adapt_deadband: f64,
    /// network-adaptive: relative image motion (as a hand displacement) a baseline needs, m.
    pub adapt_min_relative_m: f64,
    /// network-adaptive: bound on the object's own feature acceleration, normalised units per
    /// s²; above 0 the second-difference identification, 0 the first-difference model.
    pub adapt_object_accel: f64,
    /// network-adaptive: excitation threshold of the second-difference identification (χ², 3
    /// degrees of freedom).
    pub adapt_min_snr: f64,
    /// network-adaptive: innovation gate of the second-difference identification (χ², 3
    /// degrees of freedom).
    pub adapt_max_nis: f64,
    /// network-adaptive: apply the correction shrunk by its own significance (James–Stein).
    pub adapt_shrink: bool,
}

impl Default for RawMapping {
    fn default() -> Self {
        let b = handeye_control::mapping::broyden::BroydenParams::default();
        let r = handeye_control::mapping::dynamic_broyden::RlsParams::default();
        let p = handeye_control::mapping::p_ibvs::PIbvsParams::default();
        let a = handeye_control::mapping::adaptive::AdaptiveParams::default();
        Self {
            weights: WeightsSource::Builtin,
            cancel_bias: true,
            extrapolation: Extrapolation::default(),
            plan_reach: PlanReach::default(),
            controller: ControllerKind::Network,
            oracle_plant: String::new(),
            broyden_step: b.step,
            broyden_min_motion_m: b.min_motion_m,
            broyden_min_conditioning: b.min_conditioning,
            explore_accel: b.explore.accel,
            explore_step_s: b.explore.step_s,
            rls_forgetting: r.forgetting,
            rls_initial_covariance: r.initial_covariance,
            rls_max_covariance: r.max_covariance,
            p_ibvs_gain: p.gain,
            p_ibvs_velocity_time_s: p.velocity_time_s,
            adapt_min_motion_m: a.min_motion_m,
            adapt_max_baseline_s: a.max_baseline_s,
            adapt_prior_std: a.prior_std,
            adapt_recall_time_s: a.recall_time_s,
            adapt_max_correction: a.max_correction,
            adapt_min_conditioning: a.min_conditioning,
            adapt_max_sigma: a.max_sigma,
            adapt_model_error: a.model_error,
            adapt_target_rate: a.target_rate,
            adapt_target_accel: a.target_accel,
            adapt_deadband: a.deadband,
            adapt_min_relative_m: a.min_relative_m,
            adapt_object_accel: a.object_accel,
            adapt_min_snr: a.min_snr,
            adapt_max_nis: a.max_nis,
            adapt_shrink: a.shrink,
        }
    }
}

/// `[features]`: what features and targets are acceptable.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawFeatures {
    /// Lower corner of the accepted target range [x, y, z].
    pub target_min: [f64; 3],
    /// Upper corner of the accepted target range [x, y, z].
    pub target_max: [f64; 3],
    /// Incoming features with |x| or |y| above this are rejected as corrupt.
    pub max_abs_xy: f64,
    /// Incoming features with z outside (0, max_z] are rejected as corrupt.
    pub max_z: f64,
    /// Feature units per normalised image unit: 1 for normalised features, the focal length in
    /// pixels for pixel features. Every feature-unit key is written in normalised units and
    /// multiplied by it.
    pub unit_scale: f64,
    /// The camera's frame rate, Hz, if known (0 = not stated). Not used by the loop, which
    /// measures the camera; with it, a config that cannot track this camera is refused at
    /// start and `handeyed --check` warns about one that tracks it badly.
    pub camera_rate_hz: f64,
    /// The camera's capture-to-publish latency, ms, with `camera_rate_hz` (0 = none stated).
    pub camera_latency_ms: f64,
}

impl Default for RawFeatures {
    fn default() -> Self {
        Self {
            target_min: [-2.0, -2.0, 0.02],
            target_max: [2.0, 2.0, 0.5],
            max_abs_xy: 10.0,
            max_z: 10.0,
            unit_scale: 1.0,
            camera_rate_hz: 0.0,
            camera_latency_ms: 0.0,
        }
    }
}

/// `[collect]`: random exploration for training samples.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawCollect {
    /// Half-width of the dead-reckoned training box around the start pose, m.
    pub half_extent: f64,
    /// Hand speed limit while exploring, m/s.
    pub max_speed: f64,
    /// Hand acceleration limit while exploring, m/s².
    pub max_accel: f64,
    /// Mean duration of one random acceleration segment, s.
    pub segment_s: f64,
    /// Time constant smoothing the random acceleration, s.
    pub smoothing_s: f64,
    /// Minimum time between two recorded samples, ms.
    pub sample_interval_ms: f64,
    /// Largest sample count a client may request.
    pub max_samples: u64,
}

impl Default for RawCollect {
    fn default() -> Self {
        Self {
            half_extent: 0.2,
            max_speed: 0.25,
            max_accel: 1.5,
            segment_s: 0.4,
            smoothing_s: 0.08,
            sample_interval_ms: 20.0,
            max_samples: 1_000_000,
        }
    }
}

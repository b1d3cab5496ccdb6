//! `handeyed` configuration: raw TOML sections and the validated [`DaemonConfig`].
//!
//! Defaults are the paper's where the paper gives a value (c1 = 40, c2 = 0.5, d1 = 0.003,
//! d2 = 0.001, H = 40) and otherwise what `docs/method.md` argues for. Every key is documented in
//! `config/README.md`.

use super::{parse_toml, read_toml, Check, ConfigError, IpcOverrides, RawIpc};
use crate::generator::GeneratorParams;
use crate::ipc::IpcSettings;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
    /// `[collect]`.
    pub collect: RawCollect,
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
    /// Newest feature older than this (ms) → arm to rest, plant reported lost.
    pub max_feature_age_ms: f64,
    /// Rate of the status topic, Hz.
    pub status_rate_hz: f64,
    /// What starts a cycle: "fixed-rate" or "frame".
    pub trigger: String,
    /// In frame mode, how a new frame is noticed: "event" or "poll".
    pub frame_wait: String,
}

impl Default for RawServo {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            max_feature_age_ms: 50.0,
            status_rate_hz: 20.0,
            trigger: "fixed-rate".into(),
            frame_wait: "event".into(),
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
}

impl Default for RawRt {
    fn default() -> Self {
        Self {
            priority: 80,
            cpu: 1,
            lock_memory: true,
            prefault_stack_kib: 256,
            cpu_dma_latency: true,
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

/// How a new frame is noticed in [`Trigger::Frame`] mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameWait {
    /// Sleep on the plant's `frame_event` notification (iceoryx2 event).
    Event,
    /// Busy-poll the feature subscriber.
    Poll,
}

/// What starts a servo cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// Absolute deadlines every period.
    FixedRate,
    /// A new feature sample; the period is a watchdog.
    Frame(FrameWait),
    /// A [`crate::ipc::Tick`] from a lockstep plant: one cycle per tick, on the plant's
    /// simulated clock (scenario runs and replays, never a real arm).
    Lockstep,
}

impl Trigger {
    /// The wire value ([`crate::ipc::trigger`]).
    pub fn code(self) -> u32 {
        match self {
            Self::FixedRate => crate::ipc::trigger::FIXED_RATE,
            Self::Frame(FrameWait::Event) => crate::ipc::trigger::FRAME_EVENT,
            Self::Frame(FrameWait::Poll) => crate::ipc::trigger::FRAME_POLL,
            Self::Lockstep => crate::ipc::trigger::LOCKSTEP,
        }
    }
}

/// Validated `[rt]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RtParams {
    /// SCHED_FIFO priority; 0 = SCHED_OTHER.
    pub priority: u32,
    /// CPU index, or None = no pinning.
    pub cpu: Option<usize>,
    /// Lock memory.
    pub lock_memory: bool,
    /// Stack prefault, bytes.
    pub prefault_stack_bytes: usize,
    /// Hold /dev/cpu_dma_latency at 0.
    pub cpu_dma_latency: bool,
}

/// Validated `[report]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportParams {
    /// Interval, ns.
    pub interval_ns: u64,
    /// Intervals kept for the log.
    pub log_intervals: usize,
    /// Final report path (None: none written).
    pub final_path: Option<PathBuf>,
}

/// Number of CPUs configured on this machine (the valid `rt.cpu` indices are below it).
pub fn cpu_count() -> usize {
    // SAFETY: sysconf has no memory-safety preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    if n < 1 {
        1
    } else {
        n as usize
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
    /// Regime threshold d1 (normalised feature units).
    pub d1: f64,
    /// Regime threshold d2 (normalised feature units), 0 < d2 < d1.
    pub d2: f64,
    /// The PI step T_pi, s: the horizon over which ΔV' is to be achieved.
    pub pi_step_s: f64,
    /// Regimes 1–2: planned speed never exceeds approach_gain · d, 1/s.
    pub approach_gain: f64,
    /// Regimes 1–2: rate at which the planned speed may rise or fall, 1/s².
    pub speed_ramp: f64,
    /// Regime 1: absolute cap on the planned feature speed, 1/s.
    pub max_feature_speed: f64,
    /// Regime 2: the "relatively low" hand speed the slow-down aims for, m/s.
    pub low_hand_speed: f64,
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
    pub weights: String,
    /// Subtract f(s, 0, 0) so that a network bias cannot hold the error off zero.
    pub cancel_bias: bool,
    /// "network" | "jacobian-oracle" | "broyden" | "dynamic-broyden" | "p-ibvs".
    pub controller: String,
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
}

impl Default for RawMapping {
    fn default() -> Self {
        let b = crate::mapping::broyden::BroydenParams::default();
        let r = crate::mapping::dynamic_broyden::RlsParams::default();
        let p = crate::mapping::p_ibvs::PIbvsParams::default();
        Self {
            weights: "builtin".into(),
            cancel_bias: true,
            controller: crate::mapping::ControllerKind::Network.name().into(),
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
}

impl Default for RawFeatures {
    fn default() -> Self {
        Self {
            target_min: [-0.8, -0.8, 0.02],
            target_max: [0.8, 0.8, 0.5],
            max_abs_xy: 10.0,
            max_z: 10.0,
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

/// Validated `[collect]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectParams {
    /// m.
    pub half_extent: f64,
    /// m/s.
    pub max_speed: f64,
    /// m/s².
    pub max_accel: f64,
    /// s.
    pub segment_s: f64,
    /// s.
    pub smoothing_s: f64,
    /// s.
    pub sample_interval_s: f64,
    /// count.
    pub max_samples: u64,
}

/// Where the network comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum WeightsSource {
    /// The default network compiled into the binary.
    Builtin,
    /// No network: tracking is refused, collecting works.
    None,
    /// A weights file.
    File(PathBuf),
}

/// The validated daemon configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    /// The file it came from (or `<defaults>`).
    pub source: String,
    /// IPC instance.
    pub ipc: IpcSettings,
    /// Loop period, ns.
    pub period_ns: u64,
    /// Max feature age, ns.
    pub max_feature_age_ns: u64,
    /// Status topic period, ns.
    pub status_period_ns: u64,
    /// Generator parameters.
    pub generator: GeneratorParams,
    /// m/s².
    pub max_accel: f64,
    /// m/s.
    pub max_speed: f64,
    /// Network source.
    pub weights: WeightsSource,
    /// Bias cancellation on.
    pub cancel_bias: bool,
    /// The controller and its parameters (`[mapping]` controller keys).
    pub mapping: crate::mapping::MappingSettings,
    /// Target range, lower corner.
    pub target_min: [f64; 3],
    /// Target range, upper corner.
    pub target_max: [f64; 3],
    /// Corrupt-feature bound on |x|, |y|.
    pub max_abs_xy: f64,
    /// Corrupt-feature bound on z.
    pub max_z: f64,
    /// Exploration.
    pub collect: CollectParams,
    /// What starts a servo cycle.
    pub trigger: Trigger,
    /// Real-time measures.
    pub rt: RtParams,
    /// Latency reports.
    pub report: ReportParams,
}

/// Highest loop rate accepted (the loop cannot reliably do more on a general-purpose kernel).
pub const MAX_RATE_HZ: f64 = 10_000.0;

impl RawDaemonConfig {
    /// Validates into a [`DaemonConfig`]; `file` names the source in errors.
    pub fn validate(&self, file: &str) -> Result<DaemonConfig, ConfigError> {
        let c = Check::new(file);
        let ipc = self.ipc.validate(&c)?;
        let rate = c.range("servo.rate_hz", self.servo.rate_hz, 1.0, MAX_RATE_HZ)?;
        let period_ns = (1e9 / rate).round() as u64;
        let age = c.positive(
            "servo.max_feature_age_ms",
            self.servo.max_feature_age_ms,
            10_000.0,
        )?;
        if (age * 1e6).round() < period_ns as f64 {
            return Err(c.err(
                "servo.max_feature_age_ms",
                format!(
                    "{age} ms is shorter than one servo period ({} ms at {rate} Hz): every \
                     feature would be stale by the next cycle",
                    period_ns as f64 / 1e6
                ),
            ));
        }
        let status = c.range(
            "servo.status_rate_hz",
            self.servo.status_rate_hz,
            0.1,
            1000.0,
        )?;
        let g = &self.generator;
        let c1 = c.positive("generator.c1", g.c1, 1e6)?;
        let c2 = c.range("generator.c2", g.c2, 0.0, 1.0)?;
        let d1 = c.positive("generator.d1", g.d1, 10.0)?;
        let d2 = c.positive("generator.d2", g.d2, 10.0)?;
        if d2 >= d1 {
            return Err(c.err(
                "generator.d2",
                format!("d2 = {d2} must be smaller than d1 = {d1}"),
            ));
        }
        let pi_step_s = c.positive("generator.pi_step_s", g.pi_step_s, 100.0)?;
        if pi_step_s * 1e9 < period_ns as f64 {
            return Err(c.err(
                "generator.pi_step_s",
                format!("{pi_step_s} s is shorter than the servo period"),
            ));
        }
        let generator = GeneratorParams {
            c1,
            c2,
            d1,
            d2,
            pi_step_s,
            approach_gain: c.positive("generator.approach_gain", g.approach_gain, 1e4)?,
            speed_ramp: c.positive("generator.speed_ramp", g.speed_ramp, 1e6)?,
            max_feature_speed: c.positive(
                "generator.max_feature_speed",
                g.max_feature_speed,
                1e3,
            )?,
            low_hand_speed: c.positive("generator.low_hand_speed", g.low_hand_speed, 100.0)?,
            max_hand_speed: 0.0,
        };
        let max_accel = c.positive("limits.max_accel", self.limits.max_accel, 1000.0)?;
        let max_speed = c.positive("limits.max_speed", self.limits.max_speed, 100.0)?;
        let mut generator = generator;
        generator.max_hand_speed = max_speed;
        if generator.low_hand_speed >= max_speed {
            return Err(c.err(
                "generator.low_hand_speed",
                format!(
                    "{} m/s must be below limits.max_speed = {max_speed}",
                    generator.low_hand_speed
                ),
            ));
        }
        let weights = match self.mapping.weights.as_str() {
            "builtin" => WeightsSource::Builtin,
            "none" => WeightsSource::None,
            "" => {
                return Err(c.err(
                    "mapping.weights",
                    "empty; use \"builtin\", \"none\" or a path",
                ))
            }
            p => WeightsSource::File(PathBuf::from(p)),
        };
        let mapping = crate::mapping::validate(&self.mapping, &c, max_accel)?;
        let f = &self.features;
        let target_min = c.vec3("features.target_min", f.target_min, -100.0, 100.0)?;
        let target_max = c.vec3("features.target_max", f.target_max, -100.0, 100.0)?;
        for i in 0..3 {
            if target_min[i] >= target_max[i] {
                return Err(c.err(
                    &format!("features.target_max[{i}]"),
                    format!(
                        "{} must exceed target_min[{i}] = {}",
                        target_max[i], target_min[i]
                    ),
                ));
            }
        }
        if target_min[2] <= 0.0 {
            return Err(c.err(
                "features.target_min[2]",
                "z (stick length in the image) must be > 0",
            ));
        }
        let max_abs_xy = c.positive("features.max_abs_xy", f.max_abs_xy, 1e6)?;
        let max_z = c.positive("features.max_z", f.max_z, 1e6)?;
        let k = &self.collect;
        let collect = CollectParams {
            half_extent: c.positive("collect.half_extent", k.half_extent, 10.0)?,
            max_speed: c.positive("collect.max_speed", k.max_speed, 100.0)?,
            max_accel: c.positive("collect.max_accel", k.max_accel, 1000.0)?,
            segment_s: c.positive("collect.segment_s", k.segment_s, 1000.0)?,
            smoothing_s: c.positive("collect.smoothing_s", k.smoothing_s, 100.0)?,
            sample_interval_s: c.positive(
                "collect.sample_interval_ms",
                k.sample_interval_ms,
                60_000.0,
            )? / 1000.0,
            max_samples: if k.max_samples == 0 {
                return Err(c.err("collect.max_samples", "must be at least 1"));
            } else {
                k.max_samples
            },
        };
        let trigger = match self.servo.trigger.as_str() {
            "fixed-rate" => Trigger::FixedRate,
            "frame" => Trigger::Frame(match self.servo.frame_wait.as_str() {
                "event" => FrameWait::Event,
                "poll" => FrameWait::Poll,
                other => {
                    return Err(c.err(
                        "servo.frame_wait",
                        format!("{other:?}: use \"event\" or \"poll\""),
                    ))
                }
            }),
            "lockstep" => Trigger::Lockstep,
            other => {
                return Err(c.err(
                    "servo.trigger",
                    format!("{other:?}: use \"fixed-rate\", \"frame\" or \"lockstep\""),
                ))
            }
        };
        if !matches!(self.servo.frame_wait.as_str(), "event" | "poll") {
            return Err(c.err(
                "servo.frame_wait",
                format!("{:?}: use \"event\" or \"poll\"", self.servo.frame_wait),
            ));
        }
        let r = &self.rt;
        if r.priority > 99 {
            return Err(c.err(
                "rt.priority",
                format!(
                    "{} is outside [0, 99] (1..=99: SCHED_FIFO, 0: SCHED_OTHER)",
                    r.priority
                ),
            ));
        }
        let ncpu = cpu_count();
        let cpu = match r.cpu {
            -1 => None,
            n if n >= 0 && (n as usize) < ncpu => Some(n as usize),
            n => {
                return Err(c.err(
                    "rt.cpu",
                    format!(
                        "{n}: this machine has {ncpu} CPUs (0..={}); -1 = no pinning",
                        ncpu - 1
                    ),
                ))
            }
        };
        if r.prefault_stack_kib > 65_536 {
            return Err(c.err(
                "rt.prefault_stack_kib",
                format!("{} is outside [0, 65536]", r.prefault_stack_kib),
            ));
        }
        let rt = RtParams {
            priority: r.priority,
            cpu,
            lock_memory: r.lock_memory,
            prefault_stack_bytes: r.prefault_stack_kib as usize * 1024,
            cpu_dma_latency: r.cpu_dma_latency,
        };
        let p = &self.report;
        let interval_ms = c.range("report.interval_ms", p.interval_ms, 10.0, 3_600_000.0)?;
        if !(1..=100_000).contains(&p.log_intervals) {
            return Err(c.err(
                "report.log_intervals",
                format!("{} is outside [1, 100000]", p.log_intervals),
            ));
        }
        let report = ReportParams {
            interval_ns: (interval_ms * 1e6) as u64,
            log_intervals: p.log_intervals as usize,
            final_path: if p.final_path.is_empty() {
                None
            } else {
                Some(PathBuf::from(&p.final_path))
            },
        };
        Ok(DaemonConfig {
            source: file.into(),
            ipc,
            period_ns,
            max_feature_age_ns: (age * 1e6) as u64,
            status_period_ns: (1e9 / status) as u64,
            generator,
            max_accel,
            max_speed,
            weights,
            cancel_bias: self.mapping.cancel_bias,
            mapping,
            target_min,
            target_max,
            max_abs_xy,
            max_z,
            collect,
            trigger,
            rt,
            report,
        })
    }
}

impl DaemonConfig {
    /// Parses and validates TOML text.
    pub fn from_toml_str(text: &str, file: &str, ov: &IpcOverrides) -> Result<Self, ConfigError> {
        let mut raw: RawDaemonConfig = parse_toml(text, file)?;
        ov.apply(&mut raw.ipc);
        raw.validate(file)
    }

    /// Loads a file, or the embedded defaults when `path` is None.
    pub fn load(path: Option<&Path>, ov: &IpcOverrides) -> Result<Self, ConfigError> {
        let (mut raw, file) = match path {
            Some(p) => (read_toml::<RawDaemonConfig>(p)?, p.display().to_string()),
            None => (RawDaemonConfig::default(), "<defaults>".to_string()),
        };
        ov.apply(&mut raw.ipc);
        raw.validate(&file)
    }

    /// Loop period in seconds.
    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 * 1e-9
    }

    /// True when `t` lies inside the accepted target range.
    pub fn target_in_range(&self, t: [f64; 3]) -> bool {
        (0..3).all(|i| t[i] >= self.target_min[i] && t[i] <= self.target_max[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<DaemonConfig, ConfigError> {
        DaemonConfig::from_toml_str(text, "d.toml", &IpcOverrides::default())
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
        assert_eq!(c.generator.c1, 40.0);
        assert_eq!(c.generator.c2, 0.5);
        assert_eq!(c.generator.d1, 0.003);
        assert_eq!(c.generator.d2, 0.001);
        assert_eq!(c.period_ns, 1_000_000);
        assert_eq!(c.ipc.service_prefix, "handeye/");
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let e = load("[servo]\nrate_hz = 500.0\nratehz = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.toml") && e.contains("ratehz"), "{e}");
    }

    #[test]
    fn wrong_type_is_refused() {
        let e = load("[generator]\nc1 = \"forty\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.toml") && e.contains("c1"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_refused() {
        for (text, key) in [
            ("[servo]\nrate_hz = -5.0\n", "servo.rate_hz"),
            ("[servo]\nrate_hz = 50000.0\n", "servo.rate_hz"),
            ("[generator]\nd2 = 0.01\n", "generator.d2"),
            ("[limits]\nmax_accel = 0.0\n", "limits.max_accel"),
            ("[limits]\nmax_speed = -1.0\n", "limits.max_speed"),
            (
                "[features]\ntarget_min = [0.0, 0.0, -1.0]\n",
                "features.target_min[2]",
            ),
            ("[mapping]\nweights = \"\"\n", "mapping.weights"),
            ("[servo]\ntrigger = \"sometimes\"\n", "servo.trigger"),
            // Shorter than one period (1 ms at 1 kHz): every feature stale by the next cycle.
            (
                "[servo]\nmax_feature_age_ms = 0.5\n",
                "servo.max_feature_age_ms",
            ),
            (
                "[servo]\nrate_hz = 10.0\nmax_feature_age_ms = 50.0\n",
                "servo.max_feature_age_ms",
            ),
            (
                "[servo]\ntrigger = \"frame\"\nframe_wait = \"spin\"\n",
                "servo.frame_wait",
            ),
            ("[servo]\nframe_wait = \"spin\"\n", "servo.frame_wait"),
            ("[rt]\npriority = 100\n", "rt.priority"),
            ("[rt]\ncpu = -2\n", "rt.cpu"),
            ("[rt]\ncpu = 100000\n", "rt.cpu"),
            (
                "[rt]\nprefault_stack_kib = 100000\n",
                "rt.prefault_stack_kib",
            ),
            ("[report]\ninterval_ms = 1.0\n", "report.interval_ms"),
            ("[report]\nlog_intervals = 0\n", "report.log_intervals"),
        ] {
            let e = load(text).unwrap_err().to_string();
            assert!(e.contains("d.toml") && e.contains(key), "{text}: {e}");
        }
    }

    #[test]
    fn rt_trigger_and_report_keys_parse() {
        let c = load(
            "[servo]\ntrigger = \"frame\"\nframe_wait = \"poll\"\n[rt]\npriority = 0\ncpu = -1\n\
             lock_memory = false\nprefault_stack_kib = 0\ncpu_dma_latency = false\n\
             [report]\ninterval_ms = 250.0\nlog_intervals = 4\nfinal_path = \"/tmp/r.json\"\n",
        )
        .unwrap();
        assert_eq!(c.trigger, Trigger::Frame(FrameWait::Poll));
        assert_eq!(c.rt.priority, 0);
        assert_eq!(c.rt.cpu, None);
        assert!(!c.rt.lock_memory && !c.rt.cpu_dma_latency);
        assert_eq!(c.report.interval_ns, 250_000_000);
        assert_eq!(c.report.log_intervals, 4);
        assert_eq!(c.report.final_path, Some(PathBuf::from("/tmp/r.json")));
        let d = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
        assert_eq!(d.trigger, Trigger::FixedRate);
        assert_eq!(d.rt.priority, 80);
        assert_eq!(d.rt.prefault_stack_bytes, 256 * 1024);
        assert_eq!(d.report.final_path, None);
        let e = load("[rt]\ncpu = 100000\n").unwrap_err().to_string();
        assert!(e.contains("CPUs"), "{e}");
    }

    #[test]
    fn overrides_apply() {
        let ov = IpcOverrides {
            service_prefix: Some("t1/".into()),
            iceoryx2_root: Some("/tmp/x".into()),
        };
        let c = DaemonConfig::load(None, &ov).unwrap();
        assert_eq!(c.ipc.service_prefix, "t1/");
        assert_eq!(c.ipc.iceoryx2_root, "/tmp/x");
    }
}

#[cfg(test)]
mod shipped_file_tests {
    use super::*;

    #[test]
    fn shipped_config_file_is_the_defaults() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/handeyed.toml");
        let from_file = DaemonConfig::load(Some(&path), &IpcOverrides::default()).unwrap();
        let defaults = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
        assert_eq!(
            DaemonConfig {
                source: String::new(),
                ..from_file
            },
            DaemonConfig {
                source: String::new(),
                ..defaults
            }
        );
    }
}

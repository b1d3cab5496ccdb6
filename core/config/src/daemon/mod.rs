//! `handeyed` configuration: raw TOML sections and the validated [`DaemonConfig`].
//!
//! Defaults are the paper's where the paper gives a value (c1 = 40, c2 = 0.5, d1 = 0.003,
//! d2 = 0.001, H = 40) and otherwise what `docs/method.md` argues for. Every key is documented in
//! `config/README.md`.

pub mod camera;
pub mod estimator;
pub mod hand_state;
mod mapping;
mod raw;
pub use mapping::{load_mapping, validate_mapping, MappingError};
pub use raw::*;

use super::{parse_toml, read_toml, Check, ConfigError, IpcOverrides, RawIpc};
use handeye_contract::ipc::IpcSettings;
use handeye_control::controller::ControllerParams;
use handeye_control::generator::GeneratorParams;
use std::path::{Path, PathBuf};

/// What starts a servo cycle (`servo.trigger`, and `servo.frame_wait` in frame mode): the servo
/// loop's wait mode, chosen once at set-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// Absolute deadlines every period.
    FixedRate,
    /// A new feature sample, noticed by sleeping on the plant's `frame_event` notification; the
    /// period is a watchdog.
    FrameEvent,
    /// A new feature sample, noticed by busy-polling the feature subscriber; the period is a
    /// watchdog.
    FramePoll,
    /// A [`handeye_contract::ipc::Tick`] from a lockstep plant: one cycle per tick, on the plant's
    /// simulated clock (scenario runs and replays, never a real arm).
    Lockstep,
}

impl Trigger {
    /// The wire value ([`handeye_contract::ipc::trigger`]).
    pub fn code(self) -> u32 {
        match self {
            Self::FixedRate => handeye_contract::ipc::trigger::FIXED_RATE,
            Self::FrameEvent => handeye_contract::ipc::trigger::FRAME_EVENT,
            Self::FramePoll => handeye_contract::ipc::trigger::FRAME_POLL,
            Self::Lockstep => handeye_contract::ipc::trigger::LOCKSTEP,
        }
    }

    /// From `servo.trigger` and `servo.frame_wait`. `frame_wait` applies to frame mode only
    /// (default `"event"` there); given with another trigger it is refused rather than ignored.
    fn from_raw(
        c: &Check,
        trigger: ServoTrigger,
        frame_wait: Option<FrameWait>,
    ) -> Result<Self, ConfigError> {
        match (trigger, frame_wait) {
            (ServoTrigger::FixedRate, None) => Ok(Self::FixedRate),
            (ServoTrigger::Lockstep, None) => Ok(Self::Lockstep),
            (ServoTrigger::Frame, None | Some(FrameWait::Event)) => Ok(Self::FrameEvent),
            (ServoTrigger::Frame, Some(FrameWait::Poll)) => Ok(Self::FramePoll),
            (t @ (ServoTrigger::FixedRate | ServoTrigger::Lockstep), Some(w)) => Err(c.err(
                "servo.frame_wait",
                format!(
                    "{:?} applies only to servo.trigger = \"frame\", but the trigger is \
                     {:?}: remove frame_wait, or set trigger = \"frame\"",
                    w.name(),
                    t.name()
                ),
            )),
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
    /// Keep freed heap memory in the process (no trimming, no mmap'd allocations).
    pub retain_heap: bool,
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
    // libc: rustix has no sysconf, and std's available_parallelism counts the allowed CPUs,
    // not the configured ones.
    // SAFETY: sysconf has no memory-safety preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}

pub use handeye_control::exploration::CollectParams;

/// The validated daemon configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    /// The feature estimator (`[estimator]`), in feature units.
    pub estimator: estimator::EstimatorSettings,
    /// Feature units per normalised image unit.
    pub unit_scale: f64,
    /// The camera stated by `features.camera_rate_hz` / `camera_latency_ms`, if any.
    pub camera: Option<camera::CameraSpec>,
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
    pub mapping: handeye_control::mapping::MappingSettings,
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
    /// The hand's measured state (`[hand_state]`).
    pub hand: handeye_control::hand::HandParams,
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
            max_speedup: c.range("generator.max_speedup", g.max_speedup, 1.0, 10.0)?,
            speedup_separation: c.range(
                "generator.speedup_separation",
                g.speedup_separation,
                1.0,
                1e3,
            )?,
            min_speedup: c.range("generator.min_speedup", g.min_speedup, 0.01, 1.0)?,
            slowdown_separation: c.positive(
                "generator.slowdown_separation",
                g.slowdown_separation,
                1e3,
            )?,
            arm_lag_s: c.range("generator.arm_lag_ms", g.arm_lag_ms, 0.0, 10_000.0)? * 1e-3,
            lag_separation: c.positive("generator.lag_separation", g.lag_separation, 10.0)?,
            ring_guard: g.ring_guard,
            measure_arm_lag: g.measure_arm_lag,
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
        let weights = self.mapping.weights.clone();
        let mut mapping = mapping::validate_mapping(&self.mapping, &c, max_accel)?;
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
        // Feature-unit keys are written in normalised units; the scale makes them the plant's.
        let unit_scale = estimator::unit_scale(&c, f.unit_scale)?;
        let estimator = self
            .estimator
            .validate(&c, unit_scale, period_ns as f64 * 1e-9)?;
        let (target_min, target_max) = (
            target_min.map(|x| x * unit_scale),
            target_max.map(|x| x * unit_scale),
        );
        let (max_abs_xy, max_z) = (max_abs_xy * unit_scale, max_z * unit_scale);
        let camera = stated_camera(&c, f)?;
        generator.d1 *= unit_scale;
        generator.d2 *= unit_scale;
        generator.max_feature_speed *= unit_scale;
        generator.speed_ramp *= unit_scale;
        mapping.adaptive.max_sigma *= unit_scale;
        mapping.adaptive.target_rate *= unit_scale;
        mapping.adaptive.target_accel *= unit_scale;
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
        let trigger = Trigger::from_raw(&c, self.servo.trigger, self.servo.frame_wait)?;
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
            retain_heap: r.retain_heap,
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
        let hand = self.hand_state.validate(
            &c,
            period_ns as f64 * 1e-9,
            max_speed.max(collect.max_speed),
            max_accel,
        )?;
        let cfg = DaemonConfig {
            hand,
            estimator,
            unit_scale,
            camera,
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
        };
        // A stated camera this config cannot serve is refused here, at start.
        if let Some(cam) = &cfg.camera {
            if let Some(w) = cfg
                .camera_warnings(cam)
                .into_iter()
                .find(|w| w.severity == camera::Severity::CannotTrack)
            {
                return Err(c.err("features.camera_rate_hz", w.text));
            }
        }
        Ok(cfg)
    }
}

/// `features.camera_rate_hz` and `camera_latency_ms`: the camera, if stated.
fn stated_camera(c: &Check, f: &RawFeatures) -> Result<Option<camera::CameraSpec>, ConfigError> {
    let latency = c.range(
        "features.camera_latency_ms",
        f.camera_latency_ms,
        0.0,
        10_000.0,
    )?;
    if !f.camera_rate_hz.is_finite() {
        return Err(c.err("features.camera_rate_hz", "value is not finite"));
    }
    if f.camera_rate_hz == 0.0 {
        if latency != 0.0 {
            return Err(c.err(
                "features.camera_latency_ms",
                "given without features.camera_rate_hz: state the camera's rate too, or \
                 remove the latency",
            ));
        }
        return Ok(None);
    }
    let rate = c.range(
        "features.camera_rate_hz",
        f.camera_rate_hz,
        1.0,
        MAX_RATE_HZ,
    )?;
    Ok(Some(camera::CameraSpec::stated(rate, latency)))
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

    /// The request policy of a daemon running this config, with or without a network.
    pub fn policy(&self, has_network: bool) -> handeye_contract::request::Policy {
        handeye_contract::request::Policy {
            target_min: self.target_min,
            target_max: self.target_max,
            max_samples: self.collect.max_samples,
            has_network,
            adaptive: has_network
                && self.mapping.controller
                    == handeye_control::mapping::ControllerKind::NetworkAdaptive,
        }
    }

    /// True when `t` lies inside the accepted target range.
    pub fn target_in_range(&self, t: [f64; 3]) -> bool {
        (0..3).all(|i| t[i] >= self.target_min[i] && t[i] <= self.target_max[i])
    }
}

/// The controller's parameters are a subset of the daemon's config.
impl From<&DaemonConfig> for ControllerParams {
    fn from(c: &DaemonConfig) -> Self {
        Self {
            generator: c.generator,
            period_s: c.period_s(),
            max_accel: c.max_accel,
            max_speed: c.max_speed,
            max_feature_age_ns: c.max_feature_age_ns,
            max_dropout_ns: c.estimator.max_dropout_ns,
            max_uncertainty: c.estimator.max_uncertainty,
            feedforward: c.estimator.feedforward,
            feedforward_time_s: c.estimator.feedforward_time_s,
            feedforward_separation: c.estimator.feedforward_separation,
            estimator: c.estimator.filter,
            unit_scale: c.unit_scale,
            cancel_bias: c.cancel_bias,
            max_abs_xy: c.max_abs_xy,
            max_z: c.max_z,
            collect: c.collect.clone(),
            hand: c.hand.clone(),
        }
    }
}

#[cfg(test)]
mod tests;

//! `sim-plant` configuration: raw TOML sections and the validated [`PlantConfig`].
//!
//! The simulated plant is the paper's setup (§2, §5): a 3-DOF translating arm carrying a camera
//! mounted at an unknown attitude (roll 30°, pitch 20° in the paper), looking at a stick-shaped
//! object that moves in pure translation. The defaults place the object 1 m in front of the camera
//! on its optical axis, with the stick along the camera's image y axis.
//!
//! This module only parses and validates. The mount-rotation convention and the pinhole
//! projection are in [`handeye_control::geometry`], shared with the simulator, so that the validator (which
//! refuses an object that starts out of view, through [`CameraConfig::view`]) and the simulator
//! can never disagree about them.

use super::{parse_toml, read_toml, Check, ConfigError, IpcOverrides, RawIpc};
use handeye_contract::ipc::IpcSettings;
use handeye_contract::vec3::{self, V3};
use serde::{Deserialize, Serialize};
use std::path::Path;

use arm::validate_arm_realism;
pub use arm::{ArmConfig, CommandRule, RawArm, MAX_STALLS, MAX_STALL_S};

/// The geometry at its former path (`config::plant::StickView` etc.), so that existing users keep
/// compiling; new code uses [`handeye_control::geometry`].
pub use handeye_control::geometry::{mat_mul, mount_rotation, rotate, rotate_t, Mat3, StickView};

/// Highest physics rate accepted, Hz.
pub const MAX_PHYSICS_RATE_HZ: f64 = 20_000.0;
/// Lowest physics rate accepted, Hz.
pub const MIN_PHYSICS_RATE_HZ: f64 = 10.0;

/// Camera roll of the default mount (the paper's), degrees. Also fixes the default object pose.
pub const DEFAULT_ROLL_DEG: f64 = 30.0;
/// Camera pitch of the default mount (the paper's), degrees.
pub const DEFAULT_PITCH_DEG: f64 = 20.0;
/// Camera yaw of the default mount, degrees.
pub const DEFAULT_YAW_DEG: f64 = 0.0;
/// Distance of the default object home from the camera, along the default optical axis, m.
pub const DEFAULT_STANDOFF_M: f64 = 1.0;

/// Default object home: 1 m along the default mount's optical axis from the default start pose.
fn default_home() -> V3 {
    let r = mount_rotation(DEFAULT_ROLL_DEG, DEFAULT_PITCH_DEG, DEFAULT_YAW_DEG);
    rotate(&r, [0.0, 0.0, DEFAULT_STANDOFF_M])
}

/// Default stick direction: the default mount's image y axis.
fn default_stick_direction() -> V3 {
    let r = mount_rotation(DEFAULT_ROLL_DEG, DEFAULT_PITCH_DEG, DEFAULT_YAW_DEG);
    rotate(&r, [0.0, 1.0, 0.0])
}

// ---------------------------------------------------------------------------------------------
// Raw TOML document.
// ---------------------------------------------------------------------------------------------

/// The whole raw document.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawPlantConfig {
    /// `[ipc]`: where the processes meet (shared with the daemon and the client).
    pub ipc: RawIpc,
    /// `[physics]`: the simulation step.
    pub physics: RawPhysics,
    /// `[arm]`: the translating arm.
    pub arm: RawArm,
    /// `[camera]`: the eye-in-hand camera.
    pub camera: RawCamera,
    /// `[object]`: the stick being tracked.
    pub object: RawObject,
    /// `[hand_state]`: the hand state the plant publishes (contract 6).
    pub hand_state: RawPlantHandState,
}

/// `[physics]`: the simulation step.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawPhysics {
    /// Physics step rate, Hz; 10 ..= 20000. Default 1000.0.
    pub rate_hz: f64,
}

impl Default for RawPhysics {
    fn default() -> Self {
        Self { rate_hz: 1000.0 }
    }
}

/// `[camera]`: the camera rigidly mounted on the hand.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawCamera {
    /// Frame rate, Hz; 1 ..= physics.rate_hz. Default 100.0.
    pub rate_hz: f64,
    /// Mount roll (about the camera x axis), degrees; -360 ..= 360. Default 30.0.
    pub roll_deg: f64,
    /// Mount pitch (about y), degrees; -360 ..= 360. Default 20.0.
    pub pitch_deg: f64,
    /// Mount yaw (about z), degrees; -360 ..= 360. Default 0.0.
    pub yaw_deg: f64,
    /// Camera centre relative to the hand, m, in the end-effector frame (= base orientation);
    /// each component -10 ..= 10. Default [0, 0, 0].
    pub offset: [f64; 3],
    /// Capture-to-publish delay, ms; >= 0, < 1000. Default 0.0.
    pub latency_ms: f64,
    /// Standard deviation of Gaussian noise added to x, y and z, normalised image units (for
    /// σ pixels: σ / focal_px; 0.5 px at 800 px is 6.25e-4), whatever `units` is; 0 ..= 10
    /// (0 = no noise). Default 0.0.
    pub noise_std: f64,
    /// Seed of the camera's random streams (same seed, same sequences): the noise, and in
    /// separate streams the frame and latency jitter, drops and bursts, so that enabling one
    /// does not change another's draws. Default 1.
    pub noise_seed: u64,
    /// Half-width of the field of view, normalised image units: a feature point with |x| or |y|
    /// above this is flagged INVALID; > 0, <= 1000. Default 1.0.
    pub fov_half_width: f64,
    /// Nearest measurable depth, m: either stick end closer than this (or behind the camera)
    /// flags the frame INVALID; > 0, <= 100. Default 0.05.
    pub min_depth: f64,
    /// Simulated camera failure: no frames are published after this simulation time, s
    /// (the arm and the ground truth go on); 0 = never. 0 ..= 1e6. Default 0.0.
    pub stop_after_s: f64,
    /// Units of the published features: "normalised" (focal length 1, origin on the optical
    /// axis) or "pixels" (x = focal_px·x + cx, y = focal_px·y + cy, z = focal_px·z: origin at
    /// the image corner, z the stick's length in pixels). Default "normalised".
    pub units: FeatureUnits,
    /// Focal length, pixels: the pixel grid of `quantise` and `units = "pixels"`; > 0,
    /// <= 1e6. Default 800.0.
    pub focal_px: f64,
    /// Principal point [cx, cy], pixels (where the optical axis meets the image); each
    /// -1e6 ..= 1e6. Default [320, 240].
    pub principal_point: [f64; 2],
    /// Round the measured x, y and z to whole pixels (after the noise), as a detector without
    /// sub-pixel interpolation does. Default false.
    pub quantise: bool,
    /// Frame-time jitter, ms: each frame is captured at its nominal time plus a uniform draw
    /// in [-j, +j] (its time stamp is the true capture time); 0 ..= below half the frame period.
    /// Default 0.0.
    pub frame_jitter_ms: f64,
    /// Latency jitter, ms: each frame's capture-to-publish delay is latency_ms plus a uniform
    /// draw in [0, j]; frames are still published in capture order. >= 0, latency_ms + j < 1000.
    /// Default 0.0.
    pub latency_jitter_ms: f64,
    /// Probability that a frame is lost, independently of the others; 0 ..< 1. Default 0.0.
    pub drop_probability: f64,
    /// Probability per frame that a burst of lost frames starts at it; 0 ..< 1. Default 0.0.
    pub burst_probability: f64,
    /// Longest burst, frames: a burst loses a uniformly drawn 1 ..= this many consecutive
    /// frames; 1 ..= 100000. Default 5.
    pub burst_max_frames: u64,
    /// Rolling-shutter readout time, ms (0 = global shutter): the rows are read from the top
    /// (y = -fov_half_width) to the bottom (y = +fov_half_width) over this time, so the feature
    /// point is measured (y + h)/(2h) · rolling_shutter_ms after the frame's time stamp;
    /// 0 ..= below the frame period minus twice frame_jitter_ms. Default 0.0.
    pub rolling_shutter_ms: f64,
    /// Timed camera dropouts: rows [start_s, duration_s] (simulation time, s); no frame whose
    /// nominal capture time lies in [start_s, start_s + duration_s) is published. start in
    /// [0, 1e6], duration in (0, 1e6], at most [`MAX_DROPOUTS`] rows. Default [].
    pub dropouts: Vec<[f64; 2]>,
}

/// Most dropout intervals a camera may have.
pub const MAX_DROPOUTS: usize = 1000;

/// Units of the published features (`camera.units`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FeatureUnits {
    /// Normalised image units: focal length 1, origin on the optical axis.
    #[default]
    Normalised,
    /// Pixels: origin at the image corner (principal point at `principal_point`), z the stick's
    /// length in pixels.
    Pixels,
}

impl FeatureUnits {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Normalised => "normalised",
            Self::Pixels => "pixels",
        }
    }
}

impl Default for RawCamera {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            roll_deg: DEFAULT_ROLL_DEG,
            pitch_deg: DEFAULT_PITCH_DEG,
            yaw_deg: DEFAULT_YAW_DEG,
            offset: [0.0; 3],
            latency_ms: 0.0,
            noise_std: 0.0,
            noise_seed: 1,
            fov_half_width: 1.0,
            min_depth: 0.05,
            stop_after_s: 0.0,
            units: FeatureUnits::Normalised,
            focal_px: 800.0,
            principal_point: [320.0, 240.0],
            quantise: false,
            frame_jitter_ms: 0.0,
            latency_jitter_ms: 0.0,
            drop_probability: 0.0,
            burst_probability: 0.0,
            burst_max_frames: 5,
            rolling_shutter_ms: 0.0,
            dropouts: Vec::new(),
        }
    }
}

/// How the object moves (`object.motion`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// The object stays at `home + initial_offset`.
    #[default]
    Static,
    /// After `start_delay_s`, the object moves at `velocity`.
    ConstantVelocity,
    /// After `start_delay_s`, per axis i, with τ = t − start_delay_s:
    /// offset_i = amplitude_i·(sin(2π·frequency_hz_i·τ + phase_i) − sin(phase_i)) + drift_i·τ
    /// (circles, ellipses, Lissajous figures, helices).
    Sinusoidal,
    /// Constant velocity whose `velocity` is meant to carry the object beyond the training box
    /// (paper Fig. 5(a)); same motion as `constant-velocity`, kept as its own scenario name.
    LeaveTrainingSpace,
    /// After `start_delay_s`, the offset follows `waypoints` ([t, dx, dy, dz] rows, t from the
    /// motion's start), linearly in time between them (from [0, 0, 0] at t = 0), and holds the
    /// last one: constant velocity on each leg, a velocity step at each waypoint.
    Waypoints,
}

impl Motion {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::ConstantVelocity => "constant-velocity",
            Self::Sinusoidal => "sinusoidal",
            Self::LeaveTrainingSpace => "leave-training-space",
            Self::Waypoints => "waypoints",
        }
    }
}

/// `[object]`: the stick-shaped object (paper §3: z is the stick's length in the image).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawObject {
    /// Stick length, m; > 0, <= 10. Default 0.1.
    pub stick_length: f64,
    /// Home position of the feature point, m, base frame; each component -1000 ..= 1000.
    /// Default R_default·[0, 0, 1] ≈ [0.2962, -0.5, 0.8138]: 1 m along the optical axis of the
    /// default mount (roll 30°, pitch 20°, yaw 0°) from the default start. It is a plain base-frame
    /// point: changing the mount in a file does not move it.
    pub home: [f64; 3],
    /// Direction from the feature point to the stick's other end, base frame; non-zero, normalised
    /// on load. Default R_default·[0, 1, 0] ≈ [0.1710, 0.8660, 0.4698] (the default mount's image
    /// y axis).
    pub stick_direction: [f64; 3],
    /// Offset added to `home` from t = 0, m; each component -1000 ..= 1000. Default [0, 0, 0].
    pub initial_offset: [f64; 3],
    /// "static" | "constant-velocity" | "sinusoidal" | "leave-training-space" | "waypoints".
    /// Default "static".
    pub motion: Motion,
    /// Time before the motion starts, s; 0 ..= 1e6. Default 0.0.
    pub start_delay_s: f64,
    /// Velocity of the constant-velocity motions, m/s, base frame; each component -10 ..= 10.
    /// Default [0.02, 0.015, -0.01].
    pub velocity: [f64; 3],
    /// Amplitude of the sinusoidal motion per axis, m, base frame; each component -10 ..= 10.
    /// Default [0.05, 0.05, 0.02].
    pub amplitude: [f64; 3],
    /// Frequency of the sinusoidal motion, Hz: one value for every axis, or [fx, fy, fz];
    /// each 0 ..= 100. Default 0.1.
    pub frequency_hz: Frequency,
    /// Phase of the sinusoidal motion per axis, degrees; each -360 ..= 360. The offset is
    /// shifted so that it is zero at the motion's start (the object starts at its start
    /// position whatever the phase). Default [0, 0, 0].
    pub phase_deg: [f64; 3],
    /// Constant velocity added to the sinusoidal motion (a helix: a circle plus a drift along
    /// its axis), m/s, base frame; each component -10 ..= 10. Default [0, 0, 0].
    pub drift: [f64; 3],
    /// Waypoints of the `waypoints` motion: rows [t, dx, dy, dz] (s from the motion's start;
    /// offset from the start position, m, base frame); t strictly increasing and > 0; at most
    /// [`MAX_WAYPOINTS`]. Default [] (required, non-empty, for `waypoints`).
    pub waypoints: Vec<[f64; 4]>,
}

/// `object.frequency_hz`: one frequency for every axis, or one per axis.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a float (Hz, every axis) or an array of three floats (Hz per axis)"
)]
pub enum Frequency {
    /// The same frequency on every axis, Hz.
    One(f64),
    /// [fx, fy, fz], Hz.
    PerAxis([f64; 3]),
}

impl Frequency {
    /// The frequency of each axis, Hz.
    pub fn per_axis(self) -> V3 {
        match self {
            Self::One(f) => [f; 3],
            Self::PerAxis(a) => a,
        }
    }
}

impl Default for Frequency {
    fn default() -> Self {
        Self::One(0.1)
    }
}

/// Most waypoints an object trajectory may have.
pub const MAX_WAYPOINTS: usize = 1000;

impl Default for RawObject {
    fn default() -> Self {
        Self {
            stick_length: 0.1,
            home: default_home(),
            stick_direction: default_stick_direction(),
            initial_offset: [0.0; 3],
            motion: Motion::Static,
            start_delay_s: 0.0,
            velocity: [0.02, 0.015, -0.01],
            amplitude: [0.05, 0.05, 0.02],
            frequency_hz: Frequency::One(0.1),
            phase_deg: [0.0; 3],
            drift: [0.0; 3],
            waypoints: Vec::new(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Validated configuration.
// ---------------------------------------------------------------------------------------------

/// Validated `[physics]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsConfig {
    /// Physics rate, Hz.
    pub rate_hz: f64,
}

impl PhysicsConfig {
    /// Simulation step, s (exactly 1 / rate_hz).
    pub fn dt(&self) -> f64 {
        1.0 / self.rate_hz
    }
    /// Wall-clock period of the loop, ns (rounded).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}

/// Validated `[camera]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Mount roll, degrees.
    pub roll_deg: f64,
    /// Mount pitch, degrees.
    pub pitch_deg: f64,
    /// Mount yaw, degrees.
    pub yaw_deg: f64,
    /// The mount rotation R (camera frame → end-effector/base frame), see [`mount_rotation`].
    pub rotation: Mat3,
    /// Camera centre relative to the hand, m.
    pub offset: V3,
    /// Capture-to-publish delay, ms.
    pub latency_ms: f64,
    /// Noise standard deviation, normalised units.
    pub noise_std: f64,
    /// Noise seed.
    pub noise_seed: u64,
    /// Field-of-view half-width, normalised units.
    pub fov_half_width: f64,
    /// Minimum depth, m.
    pub min_depth: f64,
    /// No frames after this simulation time, s (0 = never).
    pub stop_after_s: f64,
    /// Units of the published features.
    pub units: FeatureUnits,
    /// Focal length, px.
    pub focal_px: f64,
    /// Principal point [cx, cy], px.
    pub principal_point: [f64; 2],
    /// Round x, y, z to whole pixels.
    pub quantise: bool,
    /// Frame-time jitter half-width, ms.
    pub frame_jitter_ms: f64,
    /// Latency jitter, ms (added, uniform in [0, this]).
    pub latency_jitter_ms: f64,
    /// Probability of an independent frame loss.
    pub drop_probability: f64,
    /// Probability per frame that a burst starts.
    pub burst_probability: f64,
    /// Longest burst, frames.
    pub burst_max_frames: u64,
    /// Rolling-shutter readout time, ms.
    pub rolling_shutter_ms: f64,
    /// Dropouts [start_s, duration_s].
    pub dropouts: Vec<[f64; 2]>,
}

impl CameraConfig {
    /// Capture-to-publish delay, s.
    pub fn latency_s(&self) -> f64 {
        self.latency_ms / 1000.0
    }

    /// A normalised feature [x, y, z] in the published units: unchanged for
    /// [`FeatureUnits::Normalised`], [f·x + cx, f·y + cy, f·z] for [`FeatureUnits::Pixels`].
    pub fn to_output_units(&self, f: V3) -> V3 {
        match self.units {
            FeatureUnits::Normalised => f,
            FeatureUnits::Pixels => {
                let (k, [cx, cy]) = (self.focal_px, self.principal_point);
                [k * f[0] + cx, k * f[1] + cy, k * f[2]]
            }
        }
    }

    /// A normalised feature rounded to whole pixels of the `focal_px`/`principal_point` grid
    /// (x and y to the nearest pixel centre, z to the nearest whole length), still normalised.
    pub fn quantised(&self, f: V3) -> V3 {
        let (k, [cx, cy]) = (self.focal_px, self.principal_point);
        [
            ((k * f[0] + cx).round() - cx) / k,
            ((k * f[1] + cy).round() - cy) / k,
            (k * f[2]).round() / k,
        ]
    }

    /// True when a frame captured at simulation time `t_s` falls in a dropout interval.
    pub fn in_dropout(&self, t_s: f64) -> bool {
        self.dropouts
            .iter()
            .any(|&[start, len]| t_s >= start && t_s < start + len)
    }

    /// True when every imperfection beyond noise and latency is off (the camera of the
    /// paper's scenarios).
    pub fn is_ideal_timing(&self) -> bool {
        self.frame_jitter_ms == 0.0
            && self.latency_jitter_ms == 0.0
            && self.drop_probability == 0.0
            && self.burst_probability == 0.0
            && self.rolling_shutter_ms == 0.0
            && self.dropouts.is_empty()
    }
}

/// Validated `[object]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectConfig {
    /// Stick length, m.
    pub stick_length: f64,
    /// Home of the feature point, m.
    pub home: V3,
    /// Unit stick direction (`object.stick_direction` divided by its length).
    pub stick_direction: V3,
    /// `object.stick_direction` as written, which [`PlantConfig::to_raw`] prints back. Printing
    /// the unit vector instead would not round-trip: normalising a normalised vector again can
    /// change its last bits (the fuzz finding of issue 15).
    pub stick_direction_given: V3,
    /// Offset added to home from t = 0, m.
    pub initial_offset: V3,
    /// Motion kind.
    pub motion: Motion,
    /// Motion start delay, s.
    pub start_delay_s: f64,
    /// Velocity, m/s.
    pub velocity: V3,
    /// Sinusoid amplitude, m.
    pub amplitude: V3,
    /// Sinusoid frequency (one, or per axis), Hz.
    pub frequency_hz: Frequency,
    /// Sinusoid phase per axis, degrees.
    pub phase_deg: V3,
    /// Drift velocity of the sinusoidal motion, m/s.
    pub drift: V3,
    /// Waypoints [t, dx, dy, dz] (validated: t strictly increasing, > 0).
    pub waypoints: Vec<[f64; 4]>,
}

impl ObjectConfig {
    /// Position of the feature point at t = 0 (home + initial_offset), m.
    pub fn start_position(&self) -> V3 {
        vec3::add(self.home, self.initial_offset)
    }
}

/// The validated plant configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantConfig {
    /// The file it came from (or `<defaults>`).
    pub source: String,
    /// IPC instance.
    pub ipc: IpcSettings,
    /// Physics.
    pub physics: PhysicsConfig,
    /// Arm.
    pub arm: ArmConfig,
    /// Camera.
    pub camera: CameraConfig,
    /// Object.
    pub object: ObjectConfig,
    /// The hand state published.
    pub hand_state: HandStateConfig,
}

impl CameraConfig {
    /// What the camera sees with the hand at `hand` and the stick's feature point at `point`.
    pub fn view(&self, hand: V3, point: V3, object: &ObjectConfig) -> StickView {
        let c = vec3::add(hand, self.offset);
        let q = vec3::add(
            point,
            vec3::scale(object.stick_direction, object.stick_length),
        );
        StickView::project(&self.rotation, c, point, q)
    }
}

impl PlantConfig {
    /// The calibrated interaction model of this plant (its real mount and stick), for the
    /// calibrated baselines.
    pub fn oracle(&self) -> handeye_control::mapping::oracle::Oracle {
        handeye_control::mapping::oracle::Oracle::new(
            self.camera.rotation,
            vec3::scale(self.object.stick_direction, self.object.stick_length),
        )
    }
}

impl RawPlantConfig {
    /// Validates into a [`PlantConfig`]; `file` names the source in errors.
    pub fn validate(&self, file: &str) -> Result<PlantConfig, ConfigError> {
        let c = Check::new(file);
        let ipc = self.ipc.validate(&c)?;

        let rate = c.range(
            "physics.rate_hz",
            self.physics.rate_hz,
            MIN_PHYSICS_RATE_HZ,
            MAX_PHYSICS_RATE_HZ,
        )?;
        let physics = PhysicsConfig { rate_hz: rate };

        let a = &self.arm;
        let workspace_min = c.vec3("arm.workspace_min", a.workspace_min, -1000.0, 1000.0)?;
        let workspace_max = c.vec3("arm.workspace_max", a.workspace_max, -1000.0, 1000.0)?;
        for i in 0..3 {
            if workspace_min[i] >= workspace_max[i] {
                return Err(c.err(
                    &format!("arm.workspace_max[{i}]"),
                    format!(
                        "{} must exceed workspace_min[{i}] = {}",
                        workspace_max[i], workspace_min[i]
                    ),
                ));
            }
        }
        let start = c.vec3("arm.start", a.start, -1000.0, 1000.0)?;
        for i in 0..3 {
            if start[i] < workspace_min[i] || start[i] > workspace_max[i] {
                return Err(c.err(
                    &format!("arm.start[{i}]"),
                    format!(
                        "{} lies outside the workspace [{}, {}]",
                        start[i], workspace_min[i], workspace_max[i]
                    ),
                ));
            }
        }
        let arm = ArmConfig {
            start,
            max_accel: c.positive("arm.max_accel", a.max_accel, 1000.0)?,
            max_speed: c.positive("arm.max_speed", a.max_speed, 100.0)?,
            workspace_min,
            workspace_max,
            command_timeout_ms: c.positive(
                "arm.command_timeout_ms",
                a.command_timeout_ms,
                60_000.0,
            )?,
            velocity_lag_ms: 0.0,
            accel_gain_error: 0.0,
            braking_accel: 0.0,
            control_rate_hz: 0.0,
            command_rule: a.command_rule,
            command_jitter_ms: 0.0,
            stalls: Vec::new(),
            stall_rate_hz: 0.0,
            stall_ms: 40.0,
            seed: a.seed,
        };
        let mut arm = arm;
        validate_arm_realism(&c, a, rate, &mut arm)?;

        let k = &self.camera;
        let cam_rate = c.range("camera.rate_hz", k.rate_hz, 1.0, rate)?;
        let roll_deg = c.range("camera.roll_deg", k.roll_deg, -360.0, 360.0)?;
        let pitch_deg = c.range("camera.pitch_deg", k.pitch_deg, -360.0, 360.0)?;
        let yaw_deg = c.range("camera.yaw_deg", k.yaw_deg, -360.0, 360.0)?;
        let latency_ms = c.range("camera.latency_ms", k.latency_ms, 0.0, 1000.0)?;
        if latency_ms >= 1000.0 {
            return Err(c.err(
                "camera.latency_ms",
                format!("{latency_ms} must be below 1000"),
            ));
        }
        let camera = CameraConfig {
            rate_hz: cam_rate,
            roll_deg,
            pitch_deg,
            yaw_deg,
            rotation: mount_rotation(roll_deg, pitch_deg, yaw_deg),
            offset: c.vec3("camera.offset", k.offset, -10.0, 10.0)?,
            latency_ms,
            noise_std: c.range("camera.noise_std", k.noise_std, 0.0, 10.0)?,
            noise_seed: k.noise_seed,
            fov_half_width: c.positive("camera.fov_half_width", k.fov_half_width, 1000.0)?,
            min_depth: c.positive("camera.min_depth", k.min_depth, 100.0)?,
            stop_after_s: c.range("camera.stop_after_s", k.stop_after_s, 0.0, 1e6)?,
            units: k.units,
            focal_px: c.positive("camera.focal_px", k.focal_px, 1e6)?,
            principal_point: [
                c.range("camera.principal_point[0]", k.principal_point[0], -1e6, 1e6)?,
                c.range("camera.principal_point[1]", k.principal_point[1], -1e6, 1e6)?,
            ],
            quantise: k.quantise,
            frame_jitter_ms: 0.0,
            latency_jitter_ms: 0.0,
            drop_probability: probability(&c, "camera.drop_probability", k.drop_probability)?,
            burst_probability: probability(&c, "camera.burst_probability", k.burst_probability)?,
            burst_max_frames: if (1..=100_000).contains(&k.burst_max_frames) {
                k.burst_max_frames
            } else {
                return Err(c.err(
                    "camera.burst_max_frames",
                    format!("{} is outside [1, 100000]", k.burst_max_frames),
                ));
            },
            rolling_shutter_ms: 0.0,
            dropouts: validate_dropouts(&c, &k.dropouts)?,
        };
        let mut camera = camera;
        validate_camera_timing(&c, k, &mut camera)?;

        let o = &self.object;
        let dir = c.vec3("object.stick_direction", o.stick_direction, -1000.0, 1000.0)?;
        let n = vec3::norm(dir);
        if n < 1e-9 {
            return Err(c.err("object.stick_direction", "must be a non-zero vector"));
        }
        let object = ObjectConfig {
            stick_length: c.positive("object.stick_length", o.stick_length, 10.0)?,
            home: c.vec3("object.home", o.home, -1000.0, 1000.0)?,
            stick_direction: vec3::scale(dir, 1.0 / n),
            stick_direction_given: dir,
            initial_offset: c.vec3("object.initial_offset", o.initial_offset, -1000.0, 1000.0)?,
            motion: o.motion,
            start_delay_s: c.range("object.start_delay_s", o.start_delay_s, 0.0, 1e6)?,
            velocity: c.vec3("object.velocity", o.velocity, -10.0, 10.0)?,
            amplitude: c.vec3("object.amplitude", o.amplitude, -10.0, 10.0)?,
            frequency_hz: match o.frequency_hz {
                Frequency::One(f) => {
                    Frequency::One(c.range("object.frequency_hz", f, 0.0, 100.0)?)
                }
                Frequency::PerAxis(a) => {
                    Frequency::PerAxis(c.vec3("object.frequency_hz", a, 0.0, 100.0)?)
                }
            },
            phase_deg: c.vec3("object.phase_deg", o.phase_deg, -360.0, 360.0)?,
            drift: c.vec3("object.drift", o.drift, -10.0, 10.0)?,
            waypoints: validate_waypoints(&c, o)?,
        };

        let view = camera.view(arm.start, object.start_position(), &object);
        if !view.is_valid(camera.min_depth, camera.fov_half_width) {
            return Err(c.err(
                "object.home",
                format!(
                    "object is not in the camera's view at the start pose (x = {:.4}, y = {:.4}, \
                     depth = {:.4} m, stick end depth = {:.4} m; camera.fov_half_width = {}, \
                     camera.min_depth = {} m)",
                    view.x,
                    view.y,
                    view.depth,
                    view.end_depth,
                    camera.fov_half_width,
                    camera.min_depth
                ),
            ));
        }

        let hand_state = self.hand_state.validate(&c, rate)?;
        Ok(PlantConfig {
            source: file.into(),
            ipc,
            physics,
            arm,
            camera,
            object,
            hand_state,
        })
    }
}

/// Checks and sets the camera's timing keys, which bound one another: the frame jitter is below
/// half the frame period (frames stay in order), the latency with its jitter is below 1 s, and
/// the rolling-shutter readout plus twice the frame jitter is below the frame period (a frame's
/// readout ends before the next frame starts).
fn validate_camera_timing(
    c: &Check,
    k: &RawCamera,
    camera: &mut CameraConfig,
) -> Result<(), ConfigError> {
    let period_ms = 1000.0 / camera.rate_hz;
    let jitter = c.range("camera.frame_jitter_ms", k.frame_jitter_ms, 0.0, 1000.0)?;
    if jitter > 0.0 && jitter >= 0.5 * period_ms {
        return Err(c.err(
            "camera.frame_jitter_ms",
            format!(
                "{jitter} ms must be below half the frame period ({:.4} ms at camera.rate_hz = {}), \
                 so that frames stay in order",
                0.5 * period_ms,
                camera.rate_hz
            ),
        ));
    }
    let lj = c.range("camera.latency_jitter_ms", k.latency_jitter_ms, 0.0, 1000.0)?;
    if camera.latency_ms + lj >= 1000.0 {
        return Err(c.err(
            "camera.latency_jitter_ms",
            format!(
                "{lj} ms: camera.latency_ms + latency_jitter_ms = {} ms must be below 1000",
                camera.latency_ms + lj
            ),
        ));
    }
    let rs = c.range(
        "camera.rolling_shutter_ms",
        k.rolling_shutter_ms,
        0.0,
        1000.0,
    )?;
    if rs > 0.0 && rs + 2.0 * jitter >= period_ms {
        return Err(c.err(
            "camera.rolling_shutter_ms",
            format!(
                "{rs} ms: the readout plus twice camera.frame_jitter_ms ({jitter} ms) must be below \
                 the frame period ({period_ms:.4} ms at camera.rate_hz = {})",
                camera.rate_hz
            ),
        ));
    }
    camera.frame_jitter_ms = jitter;
    camera.latency_jitter_ms = lj;
    camera.rolling_shutter_ms = rs;
    Ok(())
}

/// A probability: finite, in [0, 1).
fn probability(c: &Check, key: &str, v: f64) -> Result<f64, ConfigError> {
    if !v.is_finite() {
        return Err(c.err(key, "value is not finite"));
    }
    if !(0.0..1.0).contains(&v) {
        return Err(c.err(key, format!("{v} is outside [0, 1)")));
    }
    Ok(v)
}

/// Checks `camera.dropouts`: finite rows [start, duration], start in [0, 1e6], duration in
/// (0, 1e6], at most [`MAX_DROPOUTS`].
fn validate_dropouts(c: &Check, rows: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, ConfigError> {
    if rows.len() > MAX_DROPOUTS {
        return Err(c.err(
            "camera.dropouts",
            format!("{} rows: at most {MAX_DROPOUTS}", rows.len()),
        ));
    }
    for (i, &[start, len]) in rows.iter().enumerate() {
        c.range(&format!("camera.dropouts[{i}][0]"), start, 0.0, 1e6)?;
        c.positive(&format!("camera.dropouts[{i}][1]"), len, 1e6)?;
    }
    Ok(rows.to_vec())
}

/// Checks `object.waypoints`: finite, times strictly increasing from > 0, offsets within
/// ±1000 m, at most [`MAX_WAYPOINTS`], and at least one for `motion = "waypoints"`.
fn validate_waypoints(c: &Check, o: &RawObject) -> Result<Vec<[f64; 4]>, ConfigError> {
    let w = &o.waypoints;
    if o.motion == Motion::Waypoints && w.is_empty() {
        return Err(c.err(
            "object.waypoints",
            "motion = \"waypoints\" needs at least one [t, dx, dy, dz] row",
        ));
    }
    if w.len() > MAX_WAYPOINTS {
        return Err(c.err(
            "object.waypoints",
            format!("{} rows: at most {MAX_WAYPOINTS}", w.len()),
        ));
    }
    let mut prev = 0.0;
    for (i, row) in w.iter().enumerate() {
        let key = format!("object.waypoints[{i}]");
        if row.iter().any(|v| !v.is_finite()) {
            return Err(c.err(&key, format!("{row:?}: every value must be finite")));
        }
        if row[0] <= prev {
            return Err(c.err(
                &key,
                format!(
                    "time {} s: waypoint times must be strictly increasing and above 0 (previous: {prev} s)",
                    row[0]
                ),
            ));
        }
        if row[0] > 1e6 || row[1..].iter().any(|v| v.abs() > 1000.0) {
            return Err(c.err(
                &key,
                format!("{row:?}: time must be <= 1e6 s and offsets within ±1000 m"),
            ));
        }
        prev = row[0];
    }
    Ok(w.clone())
}

impl PlantConfig {
    /// Parses and validates TOML text; `file_label` names it in errors.
    pub fn from_toml_str(
        text: &str,
        file_label: &str,
        overrides: &IpcOverrides,
    ) -> Result<Self, ConfigError> {
        let mut raw: RawPlantConfig = parse_toml(text, file_label)?;
        overrides.apply(&mut raw.ipc);
        raw.validate(file_label)
    }

    /// Loads a file, or the embedded defaults (file name `<defaults>`) when `path` is None.
    pub fn from_file(path: Option<&Path>, overrides: &IpcOverrides) -> Result<Self, ConfigError> {
        let (mut raw, file) = match path {
            Some(p) => (read_toml::<RawPlantConfig>(p)?, p.display().to_string()),
            None => (RawPlantConfig::default(), "<defaults>".to_string()),
        };
        overrides.apply(&mut raw.ipc);
        raw.validate(&file)
    }

    /// The raw document this configuration was validated from: every value as the user wrote
    /// it (none is stored only in a derived form), so that it validates to an equal config.
    pub fn to_raw(&self) -> RawPlantConfig {
        RawPlantConfig {
            ipc: RawIpc {
                service_prefix: self.ipc.service_prefix.clone(),
                iceoryx2_prefix: self.ipc.iceoryx2_prefix.clone(),
                iceoryx2_root: self.ipc.iceoryx2_root.clone(),
            },
            physics: RawPhysics {
                rate_hz: self.physics.rate_hz,
            },
            arm: RawArm {
                start: self.arm.start,
                max_accel: self.arm.max_accel,
                max_speed: self.arm.max_speed,
                workspace_min: self.arm.workspace_min,
                workspace_max: self.arm.workspace_max,
                command_timeout_ms: self.arm.command_timeout_ms,
                velocity_lag_ms: self.arm.velocity_lag_ms,
                accel_gain_error: self.arm.accel_gain_error,
                braking_accel: self.arm.braking_accel,
                control_rate_hz: self.arm.control_rate_hz,
                command_rule: self.arm.command_rule,
                command_jitter_ms: self.arm.command_jitter_ms,
                stalls: self.arm.stalls.clone(),
                stall_rate_hz: self.arm.stall_rate_hz,
                stall_ms: self.arm.stall_ms,
                seed: self.arm.seed,
            },
            camera: RawCamera {
                rate_hz: self.camera.rate_hz,
                roll_deg: self.camera.roll_deg,
                pitch_deg: self.camera.pitch_deg,
                yaw_deg: self.camera.yaw_deg,
                offset: self.camera.offset,
                latency_ms: self.camera.latency_ms,
                noise_std: self.camera.noise_std,
                noise_seed: self.camera.noise_seed,
                fov_half_width: self.camera.fov_half_width,
                min_depth: self.camera.min_depth,
                stop_after_s: self.camera.stop_after_s,
                units: self.camera.units,
                focal_px: self.camera.focal_px,
                principal_point: self.camera.principal_point,
                quantise: self.camera.quantise,
                frame_jitter_ms: self.camera.frame_jitter_ms,
                latency_jitter_ms: self.camera.latency_jitter_ms,
                drop_probability: self.camera.drop_probability,
                burst_probability: self.camera.burst_probability,
                burst_max_frames: self.camera.burst_max_frames,
                rolling_shutter_ms: self.camera.rolling_shutter_ms,
                dropouts: self.camera.dropouts.clone(),
            },
            object: RawObject {
                stick_length: self.object.stick_length,
                home: self.object.home,
                stick_direction: self.object.stick_direction_given,
                initial_offset: self.object.initial_offset,
                motion: self.object.motion,
                start_delay_s: self.object.start_delay_s,
                velocity: self.object.velocity,
                amplitude: self.object.amplitude,
                frequency_hz: self.object.frequency_hz,
                phase_deg: self.object.phase_deg,
                drift: self.object.drift,
                waypoints: self.object.waypoints.clone(),
            },
            hand_state: RawPlantHandState {
                publish: self.hand_state.publish,
                rate_hz: self.hand_state.rate_hz,
                stop_after_s: self.hand_state.stop_after_s,
            },
        }
    }

    /// This configuration as a commented TOML file.
    pub fn to_toml(&self) -> String {
        self.to_raw().to_toml()
    }
}

/// The embedded defaults as a commented TOML file (parses back to the defaults).
pub fn default_toml() -> String {
    RawPlantConfig::default().to_toml()
}

mod arm;
mod hand_state;
pub use hand_state::{HandStateConfig, RawPlantHandState};
mod toml_out;

#[cfg(test)]
mod tests;

//! `sim-plant` configuration: raw TOML sections and the validated [`PlantConfig`].
//!
//! The simulated plant is the paper's setup (§2, §5): a 3-DOF translating arm carrying a camera
//! mounted at an unknown attitude (roll 30°, pitch 20° in the paper), looking at a stick-shaped
//! object that moves in pure translation. The defaults place the object 1 m in front of the camera
//! on its optical axis, with the stick along the camera's image y axis.
//!
//! This module only parses and validates. The mount-rotation convention and the pinhole
//! projection are in [`crate::geometry`], shared with the simulator, so that the validator (which
//! refuses an object that starts out of view, through [`CameraConfig::view`]) and the simulator
//! can never disagree about them.

use super::{parse_toml, read_toml, Check, ConfigError, IpcOverrides, RawIpc};
use crate::ipc::IpcSettings;
use crate::vec3::{self, V3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The geometry at its former path (`config::plant::StickView` etc.), so that existing users keep
/// compiling; new code uses [`crate::geometry`].
pub use crate::geometry::{mat_mul, mount_rotation, rotate, rotate_t, Mat3, StickView};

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

/// `[arm]`: the 3-DOF translating arm (end-effector = hand).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawArm {
    /// Hand start position, m, base frame; must lie inside the workspace. Default [0, 0, 0].
    pub start: [f64; 3],
    /// Norm limit on the applied hand acceleration, m/s² (also the braking rate when resting);
    /// > 0, <= 1000. Default 3.0.
    pub max_accel: f64,
    /// Norm limit on the hand speed, m/s; > 0, <= 100. Default 0.5.
    pub max_speed: f64,
    /// Lower corner of the workspace box, m, base frame; below workspace_max on every axis.
    /// Default [-1, -1, -1].
    pub workspace_min: [f64; 3],
    /// Upper corner of the workspace box, m, base frame. Default [1, 1, 1].
    pub workspace_max: [f64; 3],
    /// Command watchdog, ms: a command older than this (by the plant's clock, from its receipt)
    /// is no longer applied and the arm brakes to rest; > 0, <= 60000. Default 50.0.
    pub command_timeout_ms: f64,
}

impl Default for RawArm {
    fn default() -> Self {
        Self {
            start: [0.0; 3],
            max_accel: 3.0,
            max_speed: 0.5,
            workspace_min: [-1.0; 3],
            workspace_max: [1.0; 3],
            command_timeout_ms: 50.0,
        }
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
    /// Standard deviation of Gaussian noise added to x, y and z, normalised image units;
    /// 0 ..= 10 (0 = no noise). Default 0.0.
    pub noise_std: f64,
    /// Seed of the noise generator (same seed, same noise sequence). Default 1.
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
    /// After `start_delay_s`, offset = amplitude ⊙ sin(2π·frequency_hz·(t − start_delay_s)).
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
    /// Frequency of the sinusoidal motion, Hz; 0 ..= 100. Default 0.1.
    pub frequency_hz: f64,
    /// Waypoints of the `waypoints` motion: rows [t, dx, dy, dz] (s from the motion's start;
    /// offset from the start position, m, base frame); t strictly increasing and > 0; at most
    /// [`MAX_WAYPOINTS`]. Default [] (required, non-empty, for `waypoints`).
    pub waypoints: Vec<[f64; 4]>,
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
            frequency_hz: 0.1,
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

/// Validated `[arm]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmConfig {
    /// Start position, m.
    pub start: V3,
    /// Acceleration norm limit, m/s².
    pub max_accel: f64,
    /// Speed norm limit, m/s.
    pub max_speed: f64,
    /// Workspace lower corner, m.
    pub workspace_min: V3,
    /// Workspace upper corner, m.
    pub workspace_max: V3,
    /// Command watchdog, ms.
    pub command_timeout_ms: f64,
}

impl ArmConfig {
    /// Command watchdog, ns.
    pub fn command_timeout_ns(&self) -> u64 {
        (self.command_timeout_ms * 1e6).round() as u64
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
}

impl CameraConfig {
    /// Capture-to-publish delay, s.
    pub fn latency_s(&self) -> f64 {
        self.latency_ms / 1000.0
    }
}

/// Validated `[object]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectConfig {
    /// Stick length, m.
    pub stick_length: f64,
    /// Home of the feature point, m.
    pub home: V3,
    /// Unit stick direction.
    pub stick_direction: V3,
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
    /// Sinusoid frequency, Hz.
    pub frequency_hz: f64,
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
        };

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
        };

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
            initial_offset: c.vec3("object.initial_offset", o.initial_offset, -1000.0, 1000.0)?,
            motion: o.motion,
            start_delay_s: c.range("object.start_delay_s", o.start_delay_s, 0.0, 1e6)?,
            velocity: c.vec3("object.velocity", o.velocity, -10.0, 10.0)?,
            amplitude: c.vec3("object.amplitude", o.amplitude, -10.0, 10.0)?,
            frequency_hz: c.range("object.frequency_hz", o.frequency_hz, 0.0, 100.0)?,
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

        Ok(PlantConfig {
            source: file.into(),
            ipc,
            physics,
            arm,
            camera,
            object,
        })
    }

    /// Renders this document as a commented TOML file that parses back to the same document.
    pub fn to_toml(&self) -> String {
        fn f(x: f64) -> String {
            toml::Value::Float(x).to_string()
        }
        fn v(a: [f64; 3]) -> String {
            format!("[{}, {}, {}]", f(a[0]), f(a[1]), f(a[2]))
        }
        fn s(x: &str) -> String {
            toml::Value::String(x.to_string()).to_string()
        }
        let (i, p, a, k, o) = (
            &self.ipc,
            &self.physics,
            &self.arm,
            &self.camera,
            &self.object,
        );
        let waypoints = format!(
            "[{}]",
            o.waypoints
                .iter()
                .map(|r| format!("[{}, {}, {}, {}]", f(r[0]), f(r[1]), f(r[2]), f(r[3])))
                .collect::<Vec<_>>()
                .join(", ")
        );
        format!(
            "\
# sim-plant configuration. Every key is optional; omitted keys take the values shown here.
# Units: metres, seconds, degrees; image features in normalised units (focal length 1).

[ipc]
# Prefix of every service name.
service_prefix = {service_prefix}
# iceoryx2 resource-name prefix (global.prefix).
iceoryx2_prefix = {iceoryx2_prefix}
# iceoryx2 root directory; empty = iceoryx2's default.
iceoryx2_root = {iceoryx2_root}

[physics]
# Physics step rate, Hz (10 ..= 20000).
rate_hz = {physics_rate}

[arm]
# Hand start position, m, base frame (inside the workspace).
start = {start}
# Norm limit on the hand acceleration, m/s²; also the braking rate when resting.
max_accel = {max_accel}
# Norm limit on the hand speed, m/s.
max_speed = {max_speed}
# Workspace box, m, base frame (min < max on every axis); the hand is clamped into it.
workspace_min = {workspace_min}
workspace_max = {workspace_max}
# Command watchdog, ms: an older command is not applied and the arm brakes to rest.
command_timeout_ms = {command_timeout_ms}

[camera]
# Frame rate, Hz (1 ..= physics.rate_hz).
rate_hz = {camera_rate}
# Mount attitude, degrees: R = Rz(yaw)·Ry(pitch)·Rx(roll) maps camera vectors to the hand frame.
roll_deg = {roll_deg}
pitch_deg = {pitch_deg}
yaw_deg = {yaw_deg}
# Camera centre relative to the hand, m, hand frame (= base orientation).
offset = {offset}
# Capture-to-publish delay, ms (0 <= latency < 1000).
latency_ms = {latency_ms}
# Gaussian noise on x, y, z, normalised units (0 = none), and its seed.
noise_std = {noise_std}
noise_seed = {noise_seed}
# |x| or |y| of the feature point above this flags the frame INVALID.
fov_half_width = {fov_half_width}
# Either stick end nearer than this (m) or behind the camera flags the frame INVALID.
min_depth = {min_depth}
# Simulated camera failure: no frames after this simulation time, s (0 = never).
stop_after_s = {stop_after_s}

[object]
# Stick length, m.
stick_length = {stick_length}
# Home of the feature point, m, base frame (default: 1 m along the default mount's optical axis).
home = {home}
# Direction from the feature point to the stick's other end, base frame (normalised on load).
stick_direction = {stick_direction}
# Offset added to home from t = 0, m.
initial_offset = {initial_offset}
# \"static\" | \"constant-velocity\" | \"sinusoidal\" | \"leave-training-space\" | \"waypoints\".
motion = {motion}
# Time before the motion starts, s.
start_delay_s = {start_delay_s}
# Velocity of the constant-velocity motions, m/s.
velocity = {velocity}
# Sinusoidal motion: offset = amplitude ⊙ sin(2π·frequency_hz·(t − start_delay_s)).
amplitude = {amplitude}
frequency_hz = {frequency_hz}
# Waypoints motion: rows [t, dx, dy, dz] (s from the motion's start; offset from the start, m),
# linear in time between rows, holding the last.
waypoints = {waypoints}
",
            service_prefix = s(&i.service_prefix),
            iceoryx2_prefix = s(&i.iceoryx2_prefix),
            iceoryx2_root = s(&i.iceoryx2_root),
            physics_rate = f(p.rate_hz),
            start = v(a.start),
            max_accel = f(a.max_accel),
            max_speed = f(a.max_speed),
            workspace_min = v(a.workspace_min),
            workspace_max = v(a.workspace_max),
            command_timeout_ms = f(a.command_timeout_ms),
            camera_rate = f(k.rate_hz),
            roll_deg = f(k.roll_deg),
            pitch_deg = f(k.pitch_deg),
            yaw_deg = f(k.yaw_deg),
            offset = v(k.offset),
            latency_ms = f(k.latency_ms),
            noise_std = f(k.noise_std),
            noise_seed = k.noise_seed,
            fov_half_width = f(k.fov_half_width),
            min_depth = f(k.min_depth),
            stop_after_s = f(k.stop_after_s),
            stick_length = f(o.stick_length),
            home = v(o.home),
            stick_direction = v(o.stick_direction),
            initial_offset = v(o.initial_offset),
            motion = s(o.motion.name()),
            start_delay_s = f(o.start_delay_s),
            velocity = v(o.velocity),
            amplitude = v(o.amplitude),
            frequency_hz = f(o.frequency_hz),
            waypoints = waypoints,
        )
    }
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

    /// The raw document this configuration is equivalent to (stick direction normalised).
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
            },
            object: RawObject {
                stick_length: self.object.stick_length,
                home: self.object.home,
                stick_direction: self.object.stick_direction,
                initial_offset: self.object.initial_offset,
                motion: self.object.motion,
                start_delay_s: self.object.start_delay_s,
                velocity: self.object.velocity,
                amplitude: self.object.amplitude,
                frequency_hz: self.object.frequency_hz,
                waypoints: self.object.waypoints.clone(),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<PlantConfig, ConfigError> {
        PlantConfig::from_toml_str(text, "p.toml", &IpcOverrides::default())
    }

    fn close(a: V3, b: V3) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
    }

    #[test]
    fn defaults_load_and_object_is_centred() {
        let c = PlantConfig::from_file(None, &IpcOverrides::default()).unwrap();
        assert_eq!(c.source, "<defaults>");
        assert_eq!(c.physics.rate_hz, 1000.0);
        assert_eq!(c.physics.period_ns(), 1_000_000);
        assert_eq!(c.camera.rate_hz, 100.0);
        assert_eq!(c.arm.command_timeout_ns(), 50_000_000);
        assert_eq!(c.object.motion, Motion::Static);
        let v = c
            .camera
            .view(c.arm.start, c.object.start_position(), &c.object);
        assert!(v.x.abs() < 1e-12 && v.y.abs() < 1e-12, "{v:?}");
        assert!((v.depth - 1.0).abs() < 1e-12);
        assert!((v.z - 0.1).abs() < 1e-12, "{v:?}");
        assert!((vec3::norm(c.object.stick_direction) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn default_home_is_rotated_optical_axis() {
        let h = default_home();
        let (s30, c30) = 30f64.to_radians().sin_cos();
        let (s20, c20) = 20f64.to_radians().sin_cos();
        assert!(close(h, [c30 * s20, -s30, c30 * c20]), "{h:?}");
    }

    #[test]
    fn default_toml_round_trips() {
        let text = default_toml();
        let raw: RawPlantConfig = parse_toml(&text, "rt").unwrap();
        assert_eq!(raw, RawPlantConfig::default());
        let c = load(&text).unwrap();
        assert_eq!(c.to_raw(), RawPlantConfig::default());
        // A non-default config also round-trips through to_toml.
        let c2 = load(
            "[camera]\nlatency_ms = 12.5\nnoise_std = 0.001\nnoise_seed = 42\n\
             [object]\nmotion = \"sinusoidal\"\n[ipc]\niceoryx2_root = \"/tmp/a b\"\n",
        )
        .unwrap();
        let c3 = load(&c2.to_toml()).unwrap();
        assert_eq!(c2.to_raw(), c3.to_raw());
        assert_eq!(c3.object.motion, Motion::Sinusoidal);
    }

    #[test]
    fn motion_names_parse() {
        for (name, m) in [
            ("static", Motion::Static),
            ("constant-velocity", Motion::ConstantVelocity),
            ("sinusoidal", Motion::Sinusoidal),
            ("leave-training-space", Motion::LeaveTrainingSpace),
            ("waypoints", Motion::Waypoints),
        ] {
            let c = load(&format!(
                "[object]\nmotion = \"{name}\"\nwaypoints = [[1.0, 0.0, 0.01, 0.0]]\n"
            ))
            .unwrap();
            assert_eq!(c.object.motion, m);
            assert_eq!(m.name(), name);
        }
        let e = load("[object]\nmotion = \"zigzag\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.toml") && e.contains("zigzag"), "{e}");
    }

    #[test]
    fn waypoints_are_validated_and_round_trip() {
        let text = "[object]\nmotion = \"waypoints\"\n\
                    waypoints = [[1.0, 0.01, 0.0, 0.0], [2.5, 0.01, -0.02, 0.005]]\n";
        let c = load(text).unwrap();
        assert_eq!(
            c.object.waypoints,
            vec![[1.0, 0.01, 0.0, 0.0], [2.5, 0.01, -0.02, 0.005]]
        );
        let again = PlantConfig::from_toml_str(&c.to_toml(), "again", &Default::default()).unwrap();
        assert_eq!(again.object, c.object, "to_toml writes the waypoints back");
        for (bad, key, why) in [
            (
                "motion = \"waypoints\"\n",
                "object.waypoints",
                "at least one",
            ),
            (
                "waypoints = [[1.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]]\n",
                "object.waypoints[1]",
                "strictly increasing",
            ),
            (
                "waypoints = [[0.0, 0.0, 0.0, 0.0]]\n",
                "object.waypoints[0]",
                "above 0",
            ),
            (
                "waypoints = [[1.0, 2000.0, 0.0, 0.0]]\n",
                "object.waypoints[0]",
                "1000",
            ),
            ("waypoints = [[1.0, 0.0, 0.0]]\n", "waypoints", "4"),
        ] {
            let e = load(&format!("[object]\n{bad}")).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn unknown_keys_and_types_are_refused() {
        let e = load("[arm]\nmax_acel = 1.0\n").unwrap_err().to_string();
        assert!(e.contains("p.toml") && e.contains("max_acel"), "{e}");
        let e = load("[lights]\non = true\n").unwrap_err().to_string();
        assert!(e.contains("lights"), "{e}");
        let e = load("[camera]\nrate_hz = \"fast\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate_hz"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_refused() {
        for (text, key) in [
            ("[physics]\nrate_hz = 5.0\n", "physics.rate_hz"),
            ("[physics]\nrate_hz = 30000.0\n", "physics.rate_hz"),
            ("[physics]\nrate_hz = nan\n", "physics.rate_hz"),
            ("[arm]\nmax_accel = 0.0\n", "arm.max_accel"),
            ("[arm]\nmax_speed = -1.0\n", "arm.max_speed"),
            (
                "[arm]\ncommand_timeout_ms = 0.0\n",
                "arm.command_timeout_ms",
            ),
            (
                "[arm]\nworkspace_min = [1.0, -1.0, -1.0]\n",
                "arm.workspace_max[0]",
            ),
            ("[arm]\nstart = [0.0, 2.0, 0.0]\n", "arm.start[1]"),
            ("[arm]\nstart = [0.0, inf, 0.0]\n", "arm.start[1]"),
            ("[camera]\nrate_hz = 2000.0\n", "camera.rate_hz"),
            ("[camera]\nrate_hz = 0.5\n", "camera.rate_hz"),
            ("[camera]\nlatency_ms = 1000.0\n", "camera.latency_ms"),
            ("[camera]\nlatency_ms = -1.0\n", "camera.latency_ms"),
            ("[camera]\nnoise_std = -0.1\n", "camera.noise_std"),
            ("[camera]\nfov_half_width = 0.0\n", "camera.fov_half_width"),
            ("[camera]\nmin_depth = 0.0\n", "camera.min_depth"),
            ("[camera]\nroll_deg = 400.0\n", "camera.roll_deg"),
            ("[camera]\noffset = [0.0, 0.0, 11.0]\n", "camera.offset[2]"),
            ("[object]\nstick_length = 0.0\n", "object.stick_length"),
            (
                "[object]\nstick_direction = [0.0, 0.0, 0.0]\n",
                "object.stick_direction",
            ),
            ("[object]\nstart_delay_s = -1.0\n", "object.start_delay_s"),
            ("[object]\nfrequency_hz = -0.1\n", "object.frequency_hz"),
            (
                "[object]\nvelocity = [0.0, 20.0, 0.0]\n",
                "object.velocity[1]",
            ),
        ] {
            let e = load(text).unwrap_err().to_string();
            assert!(e.contains("p.toml") && e.contains(key), "{text}: {e}");
        }
    }

    #[test]
    fn object_out_of_view_is_refused() {
        // Behind the camera.
        let e = load("[object]\nhome = [0.0, 0.0, -1.0]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("object.home") && e.contains("not in the camera's view"),
            "{e}"
        );
        // Far off to the side.
        let e = load("[object]\ninitial_offset = [3.0, 0.0, 0.0]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("object.home"), "{e}");
        // The object does not follow the mount: a camera turned away from it is refused.
        let e = load("[camera]\npitch_deg = 200.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("object.home"), "{e}");
    }

    #[test]
    fn mount_change_keeps_object_in_base_frame() {
        // The paper's Fig. 5(c) mount (roll 0°, pitch −20°): the default object stays where it
        // is, so it is seen off-centre, and that is accepted while it remains in view.
        let c = load("[camera]\nroll_deg = 0.0\npitch_deg = -20.0\n").unwrap();
        assert!(close(c.object.home, default_home()));
        let v = c
            .camera
            .view(c.arm.start, c.object.start_position(), &c.object);
        assert!(v.is_valid(c.camera.min_depth, c.camera.fov_half_width));
        assert!(v.x.abs() > 0.1, "{v:?}");
    }

    #[test]
    fn stick_direction_is_normalised() {
        let c = load("[object]\nstick_direction = [0.0, 0.0, 0.0]\n");
        assert!(c.is_err());
        let c = load(
            "[object]\nstick_direction = [0.0, 3.0, 4.0]\nhome = [0.0, 0.0, 1.0]\n\
                      [camera]\nroll_deg = 0.0\npitch_deg = 0.0\n",
        )
        .unwrap();
        assert!(close(c.object.stick_direction, [0.0, 0.6, 0.8]));
    }

    #[test]
    fn overrides_apply() {
        let ov = IpcOverrides {
            service_prefix: Some("t1/".into()),
            iceoryx2_root: Some("/tmp/x".into()),
        };
        let c = PlantConfig::from_file(None, &ov).unwrap();
        assert_eq!(c.ipc.service_prefix, "t1/");
        assert_eq!(c.ipc.iceoryx2_root, "/tmp/x");
    }
}

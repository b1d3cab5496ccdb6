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

        let camera = self.camera.validate(&c, rate)?;

        let object = self.object.validate(&c)?;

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
                vel_noise: self.hand_state.vel_noise,
                noise_seed: self.hand_state.noise_seed,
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
mod camera;
mod object;
pub use camera::{CameraConfig, FeatureUnits, RawCamera, MAX_DROPOUTS};
pub use object::{Frequency, Motion, ObjectConfig, RawObject, MAX_WAYPOINTS};
mod hand_state;
pub use hand_state::{HandStateConfig, RawPlantHandState};
mod toml_out;

#[cfg(test)]
mod tests;

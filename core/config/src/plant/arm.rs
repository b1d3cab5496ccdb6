//! `[arm]` of the plant config: the raw keys of the 3-DOF translating arm, its imperfections
//! (velocity-servo lag, gain error, braking rate, control rate, command jitter, process
//! stalls), and the validated [`ArmConfig`].

use crate::{Check, ConfigError};
use handeye_contract::vec3::V3;
use serde::{Deserialize, Serialize};

/// `[arm]`: the 3-DOF translating arm (end-effector = hand).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawArm {
    /// Hand start position, m, base frame; must lie inside the workspace. Default [0, 0, 0].
    pub start: [f64; 3],
    /// Norm limit on the applied hand acceleration, m/s² (also the braking rate when resting,
    /// unless `braking_accel` is set); > 0, <= 1000. Default 3.0.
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
    /// Time constant of the arm's velocity servo, ms: the hand velocity follows the servo's
    /// velocity reference (the integral of the realised acceleration commands) as a first-order
    /// lag, v += (v_ref − v)·(1 − exp(−dt/τ)) per physics step; 0 = no lag (the ideal arm, the
    /// hand velocity is the reference). 0 ..= 1000. Default 0.0.
    pub velocity_lag_ms: f64,
    /// Gain error of the realised acceleration, as a fraction: the arm realises
    /// (1 + this)·a of an applied acceleration a (after the `max_accel` norm limit), e.g. 0.1 for
    /// +10 %; braking is not scaled (it has its own rate). -0.9 ..= 1.0. Default 0.0.
    pub accel_gain_error: f64,
    /// Braking rate when the arm brings itself to rest (no fresh command, a Rest command, a
    /// malformed one), m/s², which may exceed `max_accel`; 0 = `max_accel` (the ideal arm).
    /// 0 ..= 1000. Default 0.0.
    pub braking_accel: f64,
    /// Rate of the arm's own controller, Hz: it takes a new command only every
    /// physics.rate_hz / control_rate_hz physics steps and holds it in between (chosen by
    /// `command_rule`); 0 = every physics step (the ideal arm). 0, or 1 ..= physics.rate_hz with
    /// physics.rate_hz a whole multiple of it. Default 0.0.
    pub control_rate_hz: f64,
    /// What the arm's controller takes at each of its steps: "newest" (the command applicable
    /// at that physics step, the others since its last step are never applied) or "average"
    /// (the mean of the accelerations applicable at each physics step since its last step; if
    /// the arm is to rest at this step it brakes). Only matters with `control_rate_hz`.
    /// Default "newest".
    pub command_rule: CommandRule,
    /// Command jitter, ms: each physics step's command reaches the arm's controller after a
    /// random delay drawn uniformly from the whole physics steps in [0, this] (a later command that arrives first supersedes the
    /// earlier one, which is then never applied); 0 = none. 0 ..= 1000. Default 0.0.
    pub command_jitter_ms: f64,
    /// Timed stalls of the plant process: rows [start_s, duration_s] (simulation time, s); while
    /// stalled, the plant takes in no command (the arm keeps applying the last one until the
    /// watchdog times it out) and publishes no frame (frames captured meanwhile are published,
    /// late, when the stall ends); the ground truth goes on. start in [0, 1e6], duration in
    /// (0, 10], at most [`MAX_STALLS`] rows. Default [].
    pub stalls: Vec<[f64; 2]>,
    /// Random stalls of the plant process: mean number per second of simulated time (a stall
    /// starts at each physics step outside a stall, but the first after one, with probability
    /// stall_rate_hz·dt), each
    /// `stall_ms` long; 0 = none. 0 ..= 100, and stall_rate_hz·dt < 1. Default 0.0.
    pub stall_rate_hz: f64,
    /// Duration of each random stall, ms; > 0, <= 10000. Default 40.0.
    pub stall_ms: f64,
    /// Seed of the arm's random streams (command jitter and random stalls, one stream each).
    /// Default 1.
    pub seed: u64,
}

/// Most timed stalls a plant may have.
pub const MAX_STALLS: usize = 1000;
/// Longest stall accepted, s (the frames captured during one are held for it).
pub const MAX_STALL_S: f64 = 10.0;

/// What the arm's controller takes at each of its steps (`arm.command_rule`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum CommandRule {
    /// The command applicable at the controller's step; the ones between steps are dropped.
    #[default]
    Newest,
    /// The mean of the accelerations applicable at each physics step since the last step.
    Average,
}

impl CommandRule {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Newest => "newest",
            Self::Average => "average",
        }
    }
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
            velocity_lag_ms: 0.0,
            accel_gain_error: 0.0,
            braking_accel: 0.0,
            control_rate_hz: 0.0,
            command_rule: CommandRule::Newest,
            command_jitter_ms: 0.0,
            stalls: Vec::new(),
            stall_rate_hz: 0.0,
            stall_ms: 40.0,
            seed: 1,
        }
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
    /// Velocity-servo time constant, ms (0 = none).
    pub velocity_lag_ms: f64,
    /// Gain error of the realised acceleration (fraction).
    pub accel_gain_error: f64,
    /// Braking rate as written, m/s² (0 = `max_accel`; see [`ArmConfig::braking_rate`]).
    pub braking_accel: f64,
    /// The arm controller's rate as written, Hz (0 = every physics step).
    pub control_rate_hz: f64,
    /// What the arm's controller takes at each of its steps.
    pub command_rule: CommandRule,
    /// Command jitter, ms (uniform delay in [0, this]).
    pub command_jitter_ms: f64,
    /// Timed stalls [start_s, duration_s].
    pub stalls: Vec<[f64; 2]>,
    /// Random stalls per second.
    pub stall_rate_hz: f64,
    /// Duration of each random stall, ms.
    pub stall_ms: f64,
    /// Seed of the arm's random streams.
    pub seed: u64,
}

impl ArmConfig {
    /// Command watchdog, ns.
    pub fn command_timeout_ns(&self) -> u64 {
        (self.command_timeout_ms * 1e6).round() as u64
    }

    /// The braking rate in effect, m/s²: `braking_accel`, or `max_accel` when that is 0.
    pub fn braking_rate(&self) -> f64 {
        if self.braking_accel > 0.0 {
            self.braking_accel
        } else {
            self.max_accel
        }
    }

    /// Physics steps per step of the arm's controller (1: every physics step).
    pub fn control_every(&self, physics_rate_hz: f64) -> u64 {
        if self.control_rate_hz > 0.0 {
            (physics_rate_hz / self.control_rate_hz).round().max(1.0) as u64
        } else {
            1
        }
    }

    /// The longest stall this configuration can have, s (0: none).
    pub fn longest_stall_s(&self) -> f64 {
        let timed = self.stalls.iter().map(|r| r[1]).fold(0.0, f64::max);
        let random = if self.stall_rate_hz > 0.0 {
            self.stall_ms / 1000.0
        } else {
            0.0
        };
        timed.max(random)
    }

    /// True when every imperfection of the arm is off (the ideal arm of the paper's scenarios).
    pub fn is_ideal(&self) -> bool {
        self.velocity_lag_ms == 0.0
            && self.accel_gain_error == 0.0
            && (self.braking_accel == 0.0 || self.braking_accel == self.max_accel)
            && self.control_rate_hz == 0.0
            && self.command_jitter_ms == 0.0
            && self.stalls.is_empty()
            && self.stall_rate_hz == 0.0
    }
}

/// Checks and sets the keys of a non-ideal arm (lag, gain error, braking, control rate,
/// jitter, stalls); `physics_rate` is the validated `physics.rate_hz`.
pub(super) fn validate_arm_realism(
    c: &Check,
    a: &RawArm,
    physics_rate: f64,
    arm: &mut ArmConfig,
) -> Result<(), ConfigError> {
    arm.velocity_lag_ms = c.range("arm.velocity_lag_ms", a.velocity_lag_ms, 0.0, 1000.0)?;
    arm.accel_gain_error = c.range("arm.accel_gain_error", a.accel_gain_error, -0.9, 1.0)?;
    arm.braking_accel = c.range("arm.braking_accel", a.braking_accel, 0.0, 1000.0)?;
    let cr = c.range("arm.control_rate_hz", a.control_rate_hz, 0.0, physics_rate)?;
    if cr > 0.0 {
        if cr < 1.0 {
            return Err(c.err(
                "arm.control_rate_hz",
                format!("{cr} Hz: must be 0 (every physics step) or at least 1 Hz"),
            ));
        }
        let every = (physics_rate / cr).round();
        if (every * cr - physics_rate).abs() > 1e-9 * physics_rate {
            return Err(c.err(
                "arm.control_rate_hz",
                format!(
                    "{cr} Hz: physics.rate_hz ({physics_rate} Hz) must be a whole multiple of it"
                ),
            ));
        }
    }
    arm.control_rate_hz = cr;
    arm.command_jitter_ms = c.range("arm.command_jitter_ms", a.command_jitter_ms, 0.0, 1000.0)?;
    if a.stalls.len() > MAX_STALLS {
        return Err(c.err(
            "arm.stalls",
            format!("{} rows: at most {MAX_STALLS}", a.stalls.len()),
        ));
    }
    for (i, &[start, len]) in a.stalls.iter().enumerate() {
        c.range(&format!("arm.stalls[{i}][0]"), start, 0.0, 1e6)?;
        c.positive(&format!("arm.stalls[{i}][1]"), len, MAX_STALL_S)?;
    }
    arm.stalls = a.stalls.clone();
    let sr = c.range("arm.stall_rate_hz", a.stall_rate_hz, 0.0, 100.0)?;
    if sr / physics_rate >= 1.0 {
        return Err(c.err(
            "arm.stall_rate_hz",
            format!("{sr}: the probability per physics step (stall_rate_hz / physics.rate_hz) must be below 1"),
        ));
    }
    arm.stall_rate_hz = sr;
    arm.stall_ms = c.positive("arm.stall_ms", a.stall_ms, MAX_STALL_S * 1000.0)?;
    Ok(())
}

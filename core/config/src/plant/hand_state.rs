//! `[hand_state]` of the plant: whether `sim-plant` publishes the hand's state on `hand_state`
//! (contract 6, `docs/ipc.md` §3.12), and how often. Off, the plant is a contract-5 plant.

use crate::{Check, ConfigError};
use serde::{Deserialize, Serialize};

/// `[hand_state]` as written.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawPlantHandState {
    /// Publish the arm's velocity and position on `hand_state`; false: publish none (a plant of
    /// contract 5). Default true.
    pub publish: bool,
    /// Publication rate, Hz; at most `physics.rate_hz` (rounded to a whole number of physics
    /// steps). Default 1000.0.
    pub rate_hz: f64,
    /// Stop publishing after this much simulated time, s (a plant whose arm state fails
    /// mid-run); 0 = never. Default 0.0.
    pub stop_after_s: f64,
    /// Standard deviation of Gaussian noise on each published velocity component, m/s (an arm
    /// whose velocity is differentiated from its encoders); 0 = exact. Default 0.0.
    pub vel_noise: f64,
    /// Seed of that noise. Default 7.
    pub noise_seed: u64,
}

impl Default for RawPlantHandState {
    fn default() -> Self {
        Self {
            publish: true,
            rate_hz: 1000.0,
            stop_after_s: 0.0,
            vel_noise: 0.0,
            noise_seed: 7,
        }
    }
}

/// The validated `[hand_state]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandStateConfig {
    /// Publish at all.
    pub publish: bool,
    /// Publish every this many physics steps (≥ 1).
    pub every_steps: u64,
    /// As written, Hz.
    pub rate_hz: f64,
    /// Stop after this physics step (None: never).
    pub stop_after_step: Option<u64>,
    /// As written, s.
    pub stop_after_s: f64,
    /// Velocity noise, m/s (standard deviation per component).
    pub vel_noise: f64,
    /// Its seed.
    pub noise_seed: u64,
}

impl RawPlantHandState {
    /// Validates against the validated physics rate.
    pub fn validate(
        &self,
        c: &Check,
        physics_rate_hz: f64,
    ) -> Result<HandStateConfig, ConfigError> {
        let rate = c.positive("hand_state.rate_hz", self.rate_hz, 1e6)?;
        if rate > physics_rate_hz {
            return Err(c.err(
                "hand_state.rate_hz",
                format!(
                    "{rate} Hz is above physics.rate_hz ({physics_rate_hz} Hz): the arm's state \
                     changes once per physics step"
                ),
            ));
        }
        let stop = c.range("hand_state.stop_after_s", self.stop_after_s, 0.0, 1e7)?;
        let vel_noise = c.range("hand_state.vel_noise", self.vel_noise, 0.0, 10.0)?;
        Ok(HandStateConfig {
            publish: self.publish,
            every_steps: ((physics_rate_hz / rate).round() as u64).max(1),
            rate_hz: rate,
            stop_after_step: (stop > 0.0).then(|| (stop * physics_rate_hz).round() as u64),
            stop_after_s: stop,
            vel_noise,
            noise_seed: self.noise_seed,
        })
    }

    /// The section as commented TOML (appended to [`super::RawPlantConfig::to_toml`]).
    pub fn to_toml(&self) -> String {
        format!(
            "
[hand_state]
# Publish the arm's measured velocity and position on hand_state (contract 6); false = publish
# none, as a plant of contract 5 (the daemon then dead-reckons).
publish = {}
# Publication rate, Hz (at most physics.rate_hz; rounded to whole physics steps).
rate_hz = {}
# Stop publishing after this much simulated time, s (an arm state that fails mid-run); 0 = never.
stop_after_s = {}
# Gaussian noise on each published velocity component, m/s (0 = exact), and its seed.
vel_noise = {}
noise_seed = {}
",
            self.publish,
            toml::Value::Float(self.rate_hz),
            toml::Value::Float(self.stop_after_s),
            toml::Value::Float(self.vel_noise),
            self.noise_seed
        )
    }
}

//! `[estimator]`: the feature filter, the freshness rule and the disturbance feed-forward
//! (`docs/method.md` §3), and the feature unit scale of `[features]`.

use crate::{Check, ConfigError};
use handeye_control::estimator::EstimatorParams;
use serde::{Deserialize, Serialize};

/// `[estimator]` as written. Feature-unit keys are in normalised image units (focal length 1)
/// and are multiplied by `features.unit_scale`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawEstimator {
    /// Prior measurement noise of x and y (standard deviation), normalised units.
    pub noise_xy: f64,
    /// Prior measurement noise of z (standard deviation), normalised units.
    pub noise_z: f64,
    /// Follow the measured noise (innovations) instead of keeping the prior.
    pub adapt_noise: bool,
    /// Memory of the noise adaptation, s.
    pub noise_window_s: f64,
    /// Smallest noise the adaptation goes down to, normalised units.
    pub noise_floor: f64,
    /// Largest noise the adaptation goes up to (10 × the prior is always allowed), normalised
    /// units.
    pub noise_ceiling: f64,
    /// Spectral density of the disturbance's jerk, normalised units²/s⁵ (with
    /// `adapt_process_noise`, where the adaptation starts).
    pub process_noise: f64,
    /// Follow the object's motion with the process noise: down while the filter's model holds,
    /// up while its innovations show it lagging.
    pub adapt_process_noise: bool,
    /// Smallest process noise the adaptation goes down to, normalised units²/s⁵.
    pub process_noise_floor: f64,
    /// Time constant of the adaptation's decay of the process noise, s per e-fold.
    pub process_noise_time_s: f64,
    /// The largest process noise the controller raises the filter to for the loop's speed-up
    /// (`generator.max_speedup`), normalised units²/s⁵; at or below `process_noise`, no raise.
    pub max_process_noise: f64,
    /// Relative uncertainty of the commanded feature acceleration (how far a mapping may be
    /// off), 0..=10.
    pub input_uncertainty: f64,
    /// The same for the mappings fed the disturbance forward (network, calibrated), 0..=10.
    pub feedforward_input_uncertainty: f64,
    /// Gain of the feed-forward of the estimated disturbance acceleration, 0..=1.
    pub feedforward: f64,
    /// Time constant of the low-pass on the fed-forward disturbance, s: the smallest in force;
    /// the controller uses 3/ω when the filter's own disturbance bandwidth ω is slower (a
    /// noisy camera), and feeds nothing forward before the frame interval is measured.
    pub feedforward_time_s: f64,
    /// The low-pass time constant in force is at least this many times the filter's own
    /// disturbance time constant 1/ω.
    pub feedforward_separation: f64,
    /// Missing frames are bridged on the prediction for at most this long, ms.
    pub max_dropout_ms: f64,
    /// The loop rests once the predicted feature's standard deviation exceeds this,
    /// normalised units.
    pub max_uncertainty: f64,
}

impl Default for RawEstimator {
    fn default() -> Self {
        Self {
            noise_xy: 1e-7,
            noise_z: 1e-7,
            adapt_noise: true,
            noise_window_s: 1.0,
            noise_floor: 1e-7,
            noise_ceiling: 2.5e-3,
            process_noise: 1e-5,
            adapt_process_noise: true,
            process_noise_floor: 1e-7,
            process_noise_time_s: 0.5,
            max_process_noise: 0.1,
            input_uncertainty: 0.3,
            feedforward_input_uncertainty: 0.0,
            feedforward: 1.0,
            feedforward_time_s: 0.1,
            feedforward_separation: 3.0,
            max_dropout_ms: 200.0,
            max_uncertainty: 5e-3,
        }
    }
}

/// The validated `[estimator]`, scaled to feature units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// The filter.
    pub filter: EstimatorParams,
    /// Feed-forward gain.
    pub feedforward: f64,
    /// Feed-forward low-pass time constant, s.
    pub feedforward_time_s: f64,
    /// Feed-forward separation from the filter's 1/ω.
    pub feedforward_separation: f64,
    /// Dropout bridging limit, ns.
    pub max_dropout_ns: u64,
    /// Uncertainty limit, feature units.
    pub max_uncertainty: f64,
}

impl RawEstimator {
    /// Validates; `scale` is the validated `features.unit_scale`, `period_s` the servo period.
    pub fn validate(
        &self,
        c: &Check,
        scale: f64,
        period_s: f64,
    ) -> Result<EstimatorSettings, ConfigError> {
        let noise_xy = c.positive("estimator.noise_xy", self.noise_xy, 1.0)?;
        let noise_z = c.positive("estimator.noise_z", self.noise_z, 1.0)?;
        let window = c.range("estimator.noise_window_s", self.noise_window_s, 0.05, 600.0)?;
        let floor = c.positive("estimator.noise_floor", self.noise_floor, 1.0)?;
        if floor > noise_xy.min(noise_z) {
            return Err(c.err(
                "estimator.noise_floor",
                format!(
                    "{floor} is above the prior noise ({}): the floor must be below noise_xy \
                     and noise_z",
                    noise_xy.min(noise_z)
                ),
            ));
        }
        // No order against the floor: the ceiling in force is the larger of this and ten times
        // the prior, which the floor may not exceed.
        let ceiling = c.positive("estimator.noise_ceiling", self.noise_ceiling, 1.0)?;
        let q = c.positive("estimator.process_noise", self.process_noise, 1e6)?;
        let q_max = c.positive("estimator.max_process_noise", self.max_process_noise, 1e6)?;
        let q_floor = c.positive(
            "estimator.process_noise_floor",
            self.process_noise_floor,
            1e6,
        )?;
        if q_floor > q.max(q_max) {
            return Err(c.err(
                "estimator.process_noise_floor",
                format!(
                    "{q_floor} is above both process_noise ({q}) and max_process_noise \
                     ({q_max}): the adaptation would have no room"
                ),
            ));
        }
        let q_time = c.range(
            "estimator.process_noise_time_s",
            self.process_noise_time_s,
            0.01,
            600.0,
        )?;
        let input_uncertainty = c.range(
            "estimator.input_uncertainty",
            self.input_uncertainty,
            0.0,
            10.0,
        )?;
        let ff_input_uncertainty = c.range(
            "estimator.feedforward_input_uncertainty",
            self.feedforward_input_uncertainty,
            0.0,
            10.0,
        )?;
        let feedforward = c.range("estimator.feedforward", self.feedforward, 0.0, 1.0)?;
        let ff_time = c.range(
            "estimator.feedforward_time_s",
            self.feedforward_time_s,
            0.0,
            100.0,
        )?;
        let separation = c.range(
            "estimator.feedforward_separation",
            self.feedforward_separation,
            0.0,
            100.0,
        )?;
        let dropout = c.range(
            "estimator.max_dropout_ms",
            self.max_dropout_ms,
            0.0,
            10_000.0,
        )?;
        let max_uncertainty =
            c.positive("estimator.max_uncertainty", self.max_uncertainty, 10.0)?;
        if max_uncertainty <= noise_xy.max(noise_z) {
            return Err(c.err(
                "estimator.max_uncertainty",
                format!(
                    "{max_uncertainty} is not above the prior noise ({}): the loop would rest \
                     on every frame",
                    noise_xy.max(noise_z)
                ),
            ));
        }
        // Inputs for 2 s of cycles: beyond any latency plus dropout the freshness rule allows.
        let input_capacity = ((2.0 / period_s).ceil() as usize).clamp(64, 1 << 16);
        Ok(EstimatorSettings {
            filter: EstimatorParams {
                noise: [noise_xy * scale, noise_xy * scale, noise_z * scale],
                adapt_noise: self.adapt_noise,
                noise_window_s: window,
                noise_floor: floor * scale,
                noise_ceiling: ceiling * scale,
                process_noise: q * scale * scale,
                adapt_process_noise: self.adapt_process_noise,
                process_noise_floor: q_floor * scale * scale,
                process_noise_time_s: q_time,
                max_process_noise: q_max * scale * scale,
                input_uncertainty,
                feedforward_input_uncertainty: ff_input_uncertainty,
                initial_velocity: 1.0 * scale,
                initial_disturbance: 10.0 * scale,
                input_capacity,
            },
            feedforward,
            feedforward_time_s: ff_time,
            feedforward_separation: separation,
            max_dropout_ns: (dropout * 1e6) as u64,
            max_uncertainty: max_uncertainty * scale,
        })
    }
}

/// Validates `features.unit_scale`: feature units per normalised image unit (1 for
/// normalised features; the focal length in pixels for pixel features).
pub fn unit_scale(c: &Check, v: f64) -> Result<f64, ConfigError> {
    if !v.is_finite() {
        return Err(c.err("features.unit_scale", "value is not finite"));
    }
    if v <= 0.0 {
        return Err(c.err(
            "features.unit_scale",
            format!("{v} must be > 0 (feature units per normalised image unit)"),
        ));
    }
    c.range("features.unit_scale", v, 1e-6, 1e6)
}

//! `[hand_state]`: the plant's measured hand state (contract 6, `docs/ipc.md` §4.6) and the
//! dead-reckoning drift checks (`docs/method.md`, "The hand's measured state").

use crate::{Check, ConfigError};
use handeye_control::hand::{HandGateParams, HandParams};
use serde::{Deserialize, Serialize};

/// `[hand_state]` as written.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawHandState {
    /// Subscribe to the plant's `hand_state` and use it when fresh; false: dead reckoning only.
    pub enable: bool,
    /// A hand state is fresh this long after its velocity was measured, and refused when older
    /// on arrival, ms. The default (20) becomes two servo periods when the servo is slower than
    /// 50 Hz; a value set below one period is refused.
    pub max_age_ms: f64,
    /// Cross-fade from dead reckoning to the measurement when it (re)appears, ms (0: at once).
    pub crossfade_ms: f64,
    /// A measured speed above the larger of `limits.max_speed` and `collect.max_speed` times
    /// this is refused as over the limit.
    pub speed_margin: f64,
    /// The free dead-reckoning estimate is re-anchored to the measurement this often; the
    /// drift reported is the largest over one window, ms.
    pub drift_window_ms: f64,
    /// Drift above this is flagged, and (from the features, without hand state, when also
    /// significant) stops a collect run, m/s.
    pub drift_limit: f64,
    /// The drift the features reveal must stay above the limit (and significant) this long
    /// before a collect run is stopped, ms.
    pub drift_hold_ms: f64,
    /// Stop a collect run when, without hand state, the features show that dead reckoning
    /// drifts (on by default; false: only report it).
    pub stop_collect_on_drift: bool,
}

impl Default for RawHandState {
    fn default() -> Self {
        Self {
            enable: true,
            max_age_ms: 20.0,
            crossfade_ms: 50.0,
            speed_margin: 1.5,
            drift_window_ms: 1000.0,
            drift_limit: 0.005,
            drift_hold_ms: 300.0,
            stop_collect_on_drift: true,
        }
    }
}

impl RawHandState {
    /// Validates; `period_s` is the servo period, `max_speed` the larger of the validated
    /// speed limits (`limits`, `collect`), `max_accel` the validated `limits.max_accel`.
    pub fn validate(
        &self,
        c: &Check,
        period_s: f64,
        max_speed: f64,
        max_accel: f64,
    ) -> Result<HandParams, ConfigError> {
        let period_ms = period_s * 1e3;
        let mut age = c.positive("hand_state.max_age_ms", self.max_age_ms, 10_000.0)?;
        if age < period_ms && self.max_age_ms == Self::default().max_age_ms {
            // The default with a servo slower than 50 Hz: two periods, not a refusal of a
            // config that does not mention the key.
            age = 2.0 * period_ms;
        }
        if age < period_ms {
            return Err(c.err(
                "hand_state.max_age_ms",
                format!(
                    "{age} ms is shorter than one servo period ({period_ms} ms): every hand \
                     state would be stale by the next cycle"
                ),
            ));
        }
        let fade = c.range("hand_state.crossfade_ms", self.crossfade_ms, 0.0, 10_000.0)?;
        let margin = c.range("hand_state.speed_margin", self.speed_margin, 1.0, 100.0)?;
        let window = c.range(
            "hand_state.drift_window_ms",
            self.drift_window_ms,
            10.0,
            600_000.0,
        )?;
        if window < period_ms {
            return Err(c.err(
                "hand_state.drift_window_ms",
                format!("{window} ms is shorter than one servo period ({period_ms} ms)"),
            ));
        }
        let limit = c.positive("hand_state.drift_limit", self.drift_limit, 10.0)?;
        let hold = c.range(
            "hand_state.drift_hold_ms",
            self.drift_hold_ms,
            0.0,
            600_000.0,
        )?;
        // The command ring covers twice the freshness limit.
        let input_capacity = ((2.0 * age / period_ms).ceil() as usize).clamp(64, 1 << 16);
        Ok(HandParams {
            enabled: self.enable,
            gate: HandGateParams {
                max_age_ns: (age * 1e6) as u64,
                max_speed: max_speed * margin,
                future_tolerance_ns: 1_000_000,
            },
            crossfade_ns: (fade * 1e6) as u64,
            drift_window_ns: (window * 1e6) as u64,
            drift_limit: limit,
            drift_hold_ns: (hold * 1e6) as u64,
            stop_collect_on_drift: self.stop_collect_on_drift,
            max_accel,
            input_capacity,
        })
    }
}

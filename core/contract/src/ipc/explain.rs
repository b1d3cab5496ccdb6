//! Status in words: why the arm rests, and what the estimator measured. Shared by `handeyectl
//! status`, the daemon's log (once per rest episode) and systemd's status line. Formats
//! strings: not for the real-time path.

use super::{arm_lag_model, drift_flags, hand_reject, hand_source, rest_reason, Mode, Status};

/// Names of the rejection reasons, in the order of [`Status::rejected_by_reason`].
pub const REJECTION_NAMES: [&str; 5] = [
    "non-finite",
    "out-of-range",
    "old",
    "future",
    "out-of-order",
];

fn ms(us: u64) -> String {
    format!("{:.1} ms", us as f64 / 1000.0)
}

/// The camera as measured ("camera: 33.3 ms frame interval, 40.1 ms latency"), or that it
/// is not measured yet.
pub fn camera(s: &Status) -> String {
    if s.frame_interval_us == 0 {
        "camera not measured yet".into()
    } else {
        format!(
            "camera: {} frame interval ({:.1} Hz), {} latency",
            ms(s.frame_interval_us),
            1e6 / s.frame_interval_us as f64,
            ms(s.camera_latency_us)
        )
    }
}

/// Why the arm rests, in words; None when it does not.
pub fn rest(s: &Status) -> Option<String> {
    if s.mode != Mode::Rest as u32 {
        return None;
    }
    let name = rest_reason::name(s.rest_reason);
    Some(match s.rest_reason {
        rest_reason::FEATURE_STALE => {
            if s.feature_age_us == u64::MAX {
                format!("{name}: no frame received yet")
            } else {
                format!(
                    "{name}: {} since the last frame, limit {} ({})",
                    ms(s.feature_age_us),
                    ms(s.freshness_limit_us),
                    camera(s)
                )
            }
        }
        rest_reason::UNCERTAIN => format!(
            "{name}: frames missing for {}; the predicted feature is too uncertain (limit \
             estimator.max_uncertainty)",
            ms(s.feature_age_us)
        ),
        rest_reason::FEATURE_INVALID => format!("{name}: the plant flags the object out of view"),
        rest_reason::WARMING_UP => format!("{name}: waiting for a third frame"),
        rest_reason::DRIFT => format!(
            "{name}: the collect run was stopped: the features show dead reckoning drifting by \
             {:.1} mm/s (limit hand_state.drift_limit) and the plant publishes no fresh hand \
             state; publish hand_state, or make the arm follow the commands (docs/plant.md)",
            s.feature_drift * 1e3
        ),
        _ => name.to_string(),
    })
}

/// The hand-velocity source and its health, e.g. "measured, hand state 1.2 ms old, 60012
/// accepted; dead-reckoning drift 0.8 mm/s" or "dead-reckoning (no hand state received)".
pub fn hand(s: &Status) -> String {
    let mut out = hand_source::name(s.hand_source).to_string();
    if s.hand_state_age_us == u64::MAX {
        out += " (no hand state received)";
    } else {
        out += &format!(
            ", hand state {} old, {} accepted",
            ms(s.hand_state_age_us),
            s.hand_states
        );
    }
    if s.hand_source != hand_source::DEAD_RECKONING {
        out += &format!("; dead-reckoning drift {:.1} mm/s", s.dr_drift * 1e3);
    }
    if s.feature_drift > 0.0 {
        out += &format!(
            "; drift seen in the features {:.1} mm/s",
            s.feature_drift * 1e3
        );
    }
    if s.drift_flags & drift_flags::DRIFTING != 0 {
        out += " (DRIFTING)";
    }
    if s.drift_flags & drift_flags::COLLECT_STOPPED != 0 {
        out += " (collect stopped for drift)";
    }
    let rejected: u64 = s.hand_rejected_by_reason.iter().sum();
    if rejected > 0 {
        let parts: Vec<String> = hand_reject::NAMES
            .iter()
            .zip(s.hand_rejected_by_reason)
            .filter(|(_, n)| *n > 0)
            .map(|(name, n)| format!("{name} {n}"))
            .collect();
        out += &format!("; rejected {rejected} ({})", parts.join(", "));
    }
    out
}

/// Rejected frames by reason, e.g. "12 (old 10, out-of-order 2)"; "0" when none.
pub fn rejections(s: &Status) -> String {
    let parts: Vec<String> = REJECTION_NAMES
        .iter()
        .zip(s.rejected_by_reason)
        .filter(|(_, n)| *n > 0)
        .map(|(name, n)| format!("{name} {n}"))
        .collect();
    if parts.is_empty() {
        s.rejected_features.to_string()
    } else {
        format!("{} ({})", s.rejected_features, parts.join(", "))
    }
}

/// What slows the loop for the arm (contract 11), e.g. "lag 49.7 ms measured (first-order)"
/// or "lag 49.7 ms measured (delay); ring guard: speed-up at most 0.70"; None when neither.
pub fn arm(s: &Status) -> Option<String> {
    let mut parts = Vec::new();
    if s.arm_lag_us != 0 {
        parts.push(format!(
            "lag {:.1} ms measured ({})",
            f64::from(s.arm_lag_us) / 1000.0,
            arm_lag_model::name(s.arm_lag_model)
        ));
    }
    if s.ring_cap_milli != 0 {
        parts.push(format!(
            "ring guard: speed-up at most {:.2}",
            f64::from(s.ring_cap_milli) / 1000.0
        ));
    }
    (!parts.is_empty()).then(|| parts.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn says_what_slows_the_loop_for_the_arm() {
        let mut s = Status::default();
        assert_eq!(arm(&s), None);
        s.arm_lag_us = 49_700;
        s.arm_lag_model = arm_lag_model::FIRST_ORDER;
        assert_eq!(arm(&s).unwrap(), "lag 49.7 ms measured (first-order)");
        s.ring_cap_milli = 700;
        assert_eq!(
            arm(&s).unwrap(),
            "lag 49.7 ms measured (first-order); ring guard: speed-up at most 0.70"
        );
    }

    #[test]
    fn says_why_in_words() {
        let mut s = Status {
            mode: Mode::Rest as u32,
            rest_reason: rest_reason::FEATURE_STALE,
            feature_age_us: 41_000,
            freshness_limit_us: 25_000,
            frame_interval_us: 33_333,
            camera_latency_us: 40_000,
            ..Default::default()
        };
        assert_eq!(
            rest(&s).unwrap(),
            "feature-stale: 41.0 ms since the last frame, limit 25.0 ms (camera: 33.3 ms frame \
             interval (30.0 Hz), 40.0 ms latency)"
        );
        s.rejected_by_reason = [0, 0, 10, 0, 2];
        s.rejected_features = 12;
        assert_eq!(rejections(&s), "12 (old 10, out-of-order 2)");
        s.mode = Mode::Track as u32;
        assert_eq!(rest(&s), None);
    }

    #[test]
    fn says_where_the_hand_velocity_comes_from() {
        let mut s = Status {
            hand_state_age_us: u64::MAX,
            ..Default::default()
        };
        assert_eq!(hand(&s), "dead-reckoning (no hand state received)");
        s.hand_source = hand_source::MEASURED;
        s.hand_state_age_us = 1_200;
        s.hand_states = 5;
        s.dr_drift = 0.0123;
        s.drift_flags = drift_flags::DRIFTING;
        s.hand_rejected_by_reason = [0, 2, 0, 0, 1];
        assert_eq!(
            hand(&s),
            "measured, hand state 1.2 ms old, 5 accepted; dead-reckoning drift 12.3 mm/s \
             (DRIFTING); rejected 3 (future 2, over-limit 1)"
        );
        s.mode = Mode::Rest as u32;
        s.rest_reason = rest_reason::DRIFT;
        s.feature_drift = 0.007;
        assert!(rest(&s)
            .unwrap()
            .starts_with("drift: the collect run was stopped"));
        assert!(rest(&s).unwrap().contains("7.0 mm/s"));
    }
}

//! Status in words: why the arm rests, and what the estimator measured. Shared by `handeyectl
//! status`, the daemon's log (once per rest episode) and systemd's status line. Formats
//! strings: not for the real-time path.

use super::{rest_reason, Mode, Status};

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
        _ => name.to_string(),
    })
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

#[cfg(test)]
mod tests {
    use super::*;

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
}

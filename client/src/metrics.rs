//! Metrics of one scenario run (issue 3), as pure functions over its trace. Definitions, with
//! their units, are in `docs/scenarios.md` §"Metrics"; feature quantities are in normalised
//! image units and use the *true* feature (the projection of the ground truth with the plant's
//! real geometry), so that measurement noise does not count as error.

use handeye_contract::vec3::{norm, sub, V3};
use serde::Serialize;

/// One trace row (one camera frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Simulation time, s.
    pub t: f64,
    /// True feature s at t.
    pub feature: V3,
    /// Target s* in force (None before the first target is set).
    pub target: Option<V3>,
    /// The measured frame was valid (object in view).
    pub in_view: bool,
    /// Hand position, m.
    pub hand: V3,
    /// Object feature-point position, m.
    pub object: V3,
    /// Generator regime reported by the daemon at t (0 none, 1, 2, 3 = PI).
    pub regime: u32,
}

/// Parameters of the metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricParams {
    /// Settling band as a fraction of the segment's initial error (0.02).
    pub band: f64,
    /// Length of the final window for the steady-state figures, s.
    pub final_window_s: f64,
    /// Start of the evaluation window of the RMS error and the offset drift, s.
    pub from_s: f64,
    /// Threshold of the "time below threshold" figures (1e-6).
    pub threshold: f64,
}

impl Default for MetricParams {
    fn default() -> Self {
        Self {
            band: 0.02,
            final_window_s: 3.0,
            from_s: 0.0,
            threshold: 1e-6,
        }
    }
}

/// One target segment's step-response figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    /// Time the target was set, s.
    pub start_s: f64,
    /// Error at the start of the segment.
    pub initial_error: f64,
    /// Time from the segment start until the error stays inside the band to the segment end,
    /// s; None when it is outside the band at the segment's end.
    pub settling_time_s: Option<f64>,
    /// Largest travel past the target along the initial error direction, % of the initial
    /// error.
    pub overshoot_pct: f64,
}

/// All metrics of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Per target segment.
    pub segments: Vec<Segment>,
    /// Settling time of the first segment, s.
    pub settling_time_s: Option<f64>,
    /// Overshoot of the first segment, %.
    pub overshoot_pct: f64,
    /// Mean error over the final window.
    pub steady_state_mean: f64,
    /// Max error over the final window.
    pub steady_state_max: f64,
    /// RMS error over [from_s, end].
    pub rms_error: f64,
    /// Max error over [from_s, end].
    pub max_error_from: f64,
    /// Largest |x| or |y| of the true feature point while a target is set.
    pub max_image_excursion: f64,
    /// Every measured frame was valid.
    pub stayed_in_view: bool,
    /// Frames flagged invalid.
    pub invalid_frames: usize,
    /// Largest commanded acceleration norm, m/s².
    pub peak_accel: f64,
    /// Largest |r(t) − r(from_s)| over [from_s, end], r = object − hand, m.
    pub offset_drift_max_m: f64,
    /// |r(end) − r(from_s)|, m.
    pub offset_drift_final_m: f64,
    /// First time the daemon reported the PI regime, s.
    pub pi_entry_s: Option<f64>,
    /// First time at or after the PI entry with error below the threshold, s.
    pub first_below_threshold_s: Option<f64>,
    /// Time from which the error stays below the threshold to the end, s.
    pub below_threshold_from_s: Option<f64>,
    /// Largest per-axis hand displacement from its start, m.
    pub hand_max_axis_excursion_m: f64,
    /// Largest per-axis object displacement from its start, m.
    pub object_max_axis_excursion_m: f64,
    /// RMS norm of the non-rest commands over the final window, m/s² (NaN: none).
    pub accel_rms_final: f64,
    /// Fraction of the commands over the final window that were rest commands.
    pub rest_fraction_final: f64,
    /// Rows evaluated.
    pub rows: usize,
}

/// The command figures of the final window: the RMS norm of the non-rest commands and the
/// fraction of rest commands, over `commands` (time s, accel, rest) with t ≥ `end` −
/// `final_window_s`. (NaN, NaN) without commands there.
pub fn command_figures(commands: &[(f64, V3, bool)], end: f64, final_window_s: f64) -> (f64, f64) {
    let w: Vec<&(f64, V3, bool)> = commands
        .iter()
        .filter(|c| c.0 >= end - final_window_s && c.0 <= end)
        .collect();
    if w.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let moving: Vec<f64> = w.iter().filter(|c| !c.2).map(|c| norm(c.1)).collect();
    let rms = if moving.is_empty() {
        f64::NAN
    } else {
        (moving.iter().map(|a| a * a).sum::<f64>() / moving.len() as f64).sqrt()
    };
    (rms, (w.len() - moving.len()) as f64 / w.len() as f64)
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn error(r: &Row) -> Option<f64> {
    r.target.map(|t| norm(sub(r.feature, t)))
}

/// Computes the metrics of `rows` (ordered by time) and the commanded accelerations.
pub fn compute(rows: &[Row], accels: &[V3], p: &MetricParams) -> Metrics {
    let end = rows.last().map(|r| r.t).unwrap_or(0.0);
    // Segments: a new one wherever the target changes.
    let mut segments = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let Some(t0) = rows[i].target else {
            i += 1;
            continue;
        };
        let mut j = i;
        while j < rows.len() && rows[j].target == Some(t0) {
            j += 1;
        }
        segments.push(segment(&rows[i..j], p.band));
        i = j;
    }
    let tracked: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| error(r).map(|e| (r.t, e)))
        .collect();
    let window: Vec<f64> = tracked
        .iter()
        .filter(|(t, _)| *t >= end - p.final_window_s)
        .map(|x| x.1)
        .collect();
    let from: Vec<f64> = tracked
        .iter()
        .filter(|(t, _)| *t >= p.from_s)
        .map(|x| x.1)
        .collect();
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let max = |v: &[f64]| v.iter().cloned().fold(f64::NAN, f64::max);
    let rms = if from.is_empty() {
        f64::NAN
    } else {
        (from.iter().map(|e| e * e).sum::<f64>() / from.len() as f64).sqrt()
    };
    let max_image_excursion = rows
        .iter()
        .filter(|r| r.target.is_some())
        .map(|r| r.feature[0].abs().max(r.feature[1].abs()))
        .fold(0.0, f64::max);
    let invalid_frames = rows.iter().filter(|r| !r.in_view).count();
    let peak_accel = accels.iter().map(|a| norm(*a)).fold(0.0, f64::max);
    let offset = |r: &Row| sub(r.object, r.hand);
    let (mut drift_max, mut drift_final) = (0.0f64, 0.0);
    if let Some(r0) = rows.iter().find(|r| r.t >= p.from_s) {
        let o0 = offset(r0);
        for r in rows.iter().filter(|r| r.t >= p.from_s) {
            let d = norm(sub(offset(r), o0));
            drift_max = drift_max.max(d);
            drift_final = d;
        }
    }
    let pi_entry_s = rows
        .iter()
        .find(|r| r.regime == 3 && r.target.is_some())
        .map(|r| r.t);
    let first_below_threshold_s = pi_entry_s.and_then(|t0| {
        tracked
            .iter()
            .find(|(t, e)| *t >= t0 && *e < p.threshold)
            .map(|x| x.0)
    });
    let below_threshold_from_s = match tracked
        .iter()
        .rposition(|(_, e)| e.is_nan() || *e >= p.threshold)
    {
        None => tracked.first().map(|x| x.0),
        Some(k) => tracked.get(k + 1).map(|x| x.0),
    };
    let excursion = |f: &dyn Fn(&Row) -> V3| match rows.first() {
        None => 0.0,
        Some(r0) => {
            let a = f(r0);
            rows.iter()
                .map(|r| {
                    let d = sub(f(r), a);
                    d[0].abs().max(d[1].abs()).max(d[2].abs())
                })
                .fold(0.0, f64::max)
        }
    };
    Metrics {
        settling_time_s: segments.first().and_then(|s| s.settling_time_s),
        overshoot_pct: segments.first().map(|s| s.overshoot_pct).unwrap_or(0.0),
        segments,
        steady_state_mean: mean(&window),
        steady_state_max: max(&window),
        rms_error: rms,
        max_error_from: max(&from),
        max_image_excursion,
        stayed_in_view: invalid_frames == 0,
        invalid_frames,
        peak_accel,
        offset_drift_max_m: drift_max,
        offset_drift_final_m: drift_final,
        pi_entry_s,
        first_below_threshold_s,
        below_threshold_from_s,
        hand_max_axis_excursion_m: excursion(&|r| r.hand),
        object_max_axis_excursion_m: excursion(&|r| r.object),
        accel_rms_final: f64::NAN,
        rest_fraction_final: f64::NAN,
        rows: rows.len(),
    }
}

fn segment(rows: &[Row], band: f64) -> Segment {
    let target = rows[0].target.unwrap_or_default();
    let e0 = sub(rows[0].feature, target);
    let n0 = norm(e0);
    let limit = band * n0;
    let errs: Vec<(f64, V3)> = rows.iter().map(|r| (r.t, sub(r.feature, target))).collect();
    let last_out = errs.iter().rposition(|(_, e)| norm(*e) > limit);
    let settling_time_s = match last_out {
        None => Some(0.0),
        Some(k) if k + 1 < errs.len() => Some(errs[k + 1].0 - rows[0].t),
        Some(_) => None,
    };
    let overshoot = if n0 > 0.0 {
        let u = [e0[0] / n0, e0[1] / n0, e0[2] / n0];
        errs.iter().map(|(_, e)| -dot(*e, u)).fold(0.0, f64::max) / n0 * 100.0
    } else {
        0.0
    };
    Segment {
        start_s: rows[0].t,
        initial_error: n0,
        settling_time_s,
        overshoot_pct: overshoot,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_figures_cover_the_final_window_only() {
        let cmds: Vec<(f64, V3, bool)> = (0..1000)
            .map(|k| {
                let t = k as f64 * 0.01;
                // 3 m/s² before t = 7 s; then 0.3 and 0.4 alternating, every 4th a rest.
                let a = if t < 7.0 {
                    [3.0, 0.0, 0.0]
                } else if k % 2 == 0 {
                    [0.3, 0.0, 0.0]
                } else {
                    [0.0, 0.4, 0.0]
                };
                (t, a, k % 4 == 3)
            })
            .collect();
        let (rms, rest) = command_figures(&cmds, 9.99, 2.0);
        // Non-rest in [7.99, 9.99]: 0.3 on even k, 0.4 on odd k with k % 4 == 1: 2 : 1.
        let want = ((2.0 * 0.09 + 0.16) / 3.0f64).sqrt();
        assert!((rms - want).abs() < 1e-3, "{rms} vs {want}");
        assert!((rest - 0.25).abs() < 0.01, "{rest}");
        let (rms, rest) = command_figures(&cmds, 50.0, 1.0);
        assert!(rms.is_nan() && rest.is_nan());
    }

    fn row(t: f64, e: V3) -> Row {
        Row {
            t,
            feature: [e[0], e[1], 0.1 + e[2]],
            target: Some([0.0, 0.0, 0.1]),
            in_view: true,
            hand: [0.0; 3],
            object: [0.0, 0.0, 1.0],
            regime: if norm(e) < 1e-3 { 3 } else { 1 },
        }
    }

    /// A damped oscillation e(t) = e0 · exp(−t) cos(2t) along x, sampled at 100 Hz for 10 s.
    fn damped() -> Vec<Row> {
        (0..1000)
            .map(|k| {
                let t = k as f64 * 0.01;
                row(t, [0.01 * (-t).exp() * (2.0 * t).cos(), 0.0, 0.0])
            })
            .collect()
    }

    #[test]
    fn settling_and_overshoot_of_a_damped_oscillation() {
        let m = compute(&damped(), &[], &MetricParams::default());
        // Overshoot: min of e^{-t} cos 2t is at tan 2t = -1/2 → t ≈ 1.339, value ≈ −0.2344.
        assert!(
            (m.overshoot_pct - 23.44).abs() < 0.05,
            "{}",
            m.overshoot_pct
        );
        // 2 % band: the envelope e^{-t} = 0.02 at t ≈ 3.91; the last excursion beyond the
        // band happens before that.
        let ts = m.settling_time_s.unwrap();
        assert!(ts > 3.0 && ts < 3.95, "{ts}");
        assert_eq!(m.segments.len(), 1);
        assert!(m.stayed_in_view);
    }

    #[test]
    fn steady_state_rms_drift_and_thresholds() {
        let mut rows = damped();
        for r in rows.iter_mut().skip(900) {
            r.hand = [0.001, 0.0, 0.0]; // the hand lags 1 mm in the final second
        }
        rows[500].in_view = false;
        let p = MetricParams {
            from_s: 5.0,
            ..Default::default()
        };
        let m = compute(&rows, &[[3.0, 4.0, 0.0], [0.1, 0.0, 0.0]], &p);
        let end = rows.last().unwrap().t;
        let final_errs: Vec<f64> = rows
            .iter()
            .filter(|r| r.t >= end - 3.0)
            .map(|r| error(r).unwrap())
            .collect();
        let mean = final_errs.iter().sum::<f64>() / final_errs.len() as f64;
        assert!((m.steady_state_mean - mean).abs() < 1e-15);
        assert!(m.steady_state_max >= m.steady_state_mean);
        let from: Vec<f64> = rows[500..].iter().map(|r| error(r).unwrap()).collect();
        let rms = (from.iter().map(|e| e * e).sum::<f64>() / from.len() as f64).sqrt();
        assert!((m.rms_error - rms).abs() < 1e-15);
        assert_eq!(m.peak_accel, 5.0);
        assert!((m.offset_drift_max_m - 0.001).abs() < 1e-12);
        assert!((m.offset_drift_final_m - 0.001).abs() < 1e-12);
        assert!(!m.stayed_in_view && m.invalid_frames == 1);
        assert!(m.pi_entry_s.is_some());
        // e^{-t}·0.01 < 1e-6 from t ≈ 9.21 (and the zero crossings of the cosine earlier).
        let from_t = m.below_threshold_from_s.unwrap();
        assert!(from_t > 8.0 && from_t < 9.3, "{from_t}");
        assert!(m.first_below_threshold_s.unwrap() <= from_t);
    }

    #[test]
    fn a_new_target_starts_a_new_segment_and_unsettled_is_none() {
        let mut rows = damped();
        for r in rows.iter_mut().skip(600) {
            r.target = Some([0.05, 0.0, 0.1]);
        }
        let m = compute(&rows, &[], &MetricParams::default());
        assert_eq!(m.segments.len(), 2);
        assert_eq!(m.segments[1].start_s, rows[600].t);
        assert_eq!(
            m.segments[1].settling_time_s, None,
            "never approaches the new target"
        );
    }
}

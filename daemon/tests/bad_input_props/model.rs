//! The independent model of the feature gate (`docs/ipc.md` §4.3) and the samples it expects
//! to be accepted or rejected.

use super::*;

/// The gate as `docs/ipc.md` §4.3 states it, tracked from the outside.
#[derive(Debug, Default)]
pub(super) struct Model {
    pub(super) last_seq: u64,
    pub(super) last_time: u64,
    /// Capture time of the newest frame taken (valid or invalid).
    pub(super) last_frame: Option<u64>,
    pub(super) rejected: u64,
    /// The freshness limit in force (the controller derives it from the measured camera and
    /// reports it; the model takes it from there).
    pub(super) max_age_ns: u64,
    pub(super) max_abs_xy: f64,
    pub(super) max_z: f64,
}

impl Model {
    fn stale(&self, now: u64) -> bool {
        self.last_frame
            .is_none_or(|t| now.saturating_sub(t) > self.max_age_ns)
    }

    /// The outcome the contract requires for `f` at `now`, and the model updated with it.
    pub(super) fn take(&mut self, f: &FeatureSample, now: u64) -> Option<Rejection> {
        if f.seq <= self.last_seq && self.stale(now) {
            // A restarted plant counts from 1 again: once the old stream is stale, its sequence
            // and time guard are forgotten (even if this sample is then rejected otherwise).
            (self.last_seq, self.last_time) = (0, 0);
        }
        let (last_seq, last_time) = (self.last_seq, self.last_time);
        let outcome = if f.seq <= last_seq || (last_time != 0 && f.capture_time_ns <= last_time) {
            Some(Rejection::OutOfOrder)
        } else if f.capture_time_ns > now.saturating_add(FUTURE_TOLERANCE_NS) {
            Some(Rejection::Future)
        } else if f.valid == validity::VALID && !is_finite(f.feature) {
            Some(Rejection::NonFinite)
        } else if f.valid == validity::VALID
            && (f.feature[0].abs() > self.max_abs_xy
                || f.feature[1].abs() > self.max_abs_xy
                || f.feature[2] <= 0.0
                || f.feature[2] > self.max_z)
        {
            Some(Rejection::OutOfRange)
        } else if now.saturating_sub(f.capture_time_ns) > self.max_age_ns {
            // Older on arrival than the freshness limit in force.
            Some(Rejection::Old)
        } else {
            None
        };
        match outcome {
            Some(_) => self.rejected += 1,
            None => {
                self.last_seq = f.seq;
                self.last_time = f.capture_time_ns;
                self.last_frame = Some(f.capture_time_ns);
            }
        }
        outcome
    }
}

/// Builds the sample for `step` at `now`, or None when nothing is fed (or a good frame is
/// impossible because the previous capture time is ahead of the clock).
pub(super) fn sample(
    step: &Step,
    m: &Model,
    now: u64,
    target: V3,
    near: bool,
) -> Option<FeatureSample> {
    let good_feature = || -> V3 {
        let [a, b, c] = step.frac;
        let z = if near {
            target[2] + (c - 0.5) * 0.02
        } else {
            1e-9 + c * (m.max_z - 1e-9)
        };
        let f = if near {
            [
                target[0] + (a - 0.5) * 0.02,
                target[1] + (b - 0.5) * 0.02,
                z,
            ]
        } else {
            [
                (2.0 * a - 1.0) * m.max_abs_xy,
                (2.0 * b - 1.0) * m.max_abs_xy,
                z,
            ]
        };
        let z = if f[2] == POISON_Z || f[2] <= 0.0 {
            m.max_z.min(0.1)
        } else {
            f[2].min(m.max_z)
        };
        [
            f[0].clamp(-m.max_abs_xy, m.max_abs_xy),
            f[1].clamp(-m.max_abs_xy, m.max_abs_xy),
            z,
        ]
    };
    let poison = [0.0, 0.0, POISON_Z];
    // A capture time after the previous one and not in the future, at about `lat` latency.
    let fresh_time = |lat: f64| -> Option<u64> {
        let latency = (lat * 1.2 * m.max_age_ns as f64) as u64;
        let t = now.saturating_sub(latency).max(m.last_time + 1);
        (t <= now + FUTURE_TOLERANCE_NS).then_some(t)
    };
    let mk = |seq: u64, t: u64, feature: V3, valid: u32| FeatureSample {
        seq,
        capture_time_ns: t,
        feature,
        valid,
        link_latency_ns: 0,
    };
    let next_seq = m.last_seq + 1;
    match step.feed {
        Feed::Nothing => None,
        Feed::Good { lat, gap } => {
            let t = fresh_time(lat)?;
            Some(mk(
                next_seq + gap as u64,
                t,
                good_feature(),
                validity::VALID,
            ))
        }
        Feed::Invalid { flag, nan } => {
            let t = fresh_time(0.1)?;
            let f = if nan {
                [f64::NAN, 0.0, POISON_Z]
            } else {
                poison
            };
            Some(mk(next_seq, t, f, flag))
        }
        Feed::NonFinite { comp, which } => {
            let t = fresh_time(0.1)?;
            let mut f = good_feature();
            f[comp as usize] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][which as usize];
            Some(mk(next_seq, t, f, validity::VALID))
        }
        Feed::Huge { comp, which } => {
            let t = fresh_time(0.1)?;
            let mut f = good_feature();
            let bound = if comp == 2 { m.max_z } else { m.max_abs_xy };
            f[comp as usize] = match which {
                0 => 1e300,
                1 => -1e300,
                2 => f64::MAX,
                3 => bound * (1.0 + 1e-12) + f64::MIN_POSITIVE,
                4 if comp == 2 => 0.0,
                4 => -bound * 2.0,
                _ if comp == 2 => -f64::MIN_POSITIVE,
                _ => f64::MIN,
            };
            f[2] = if f[2] == POISON_Z { 0.1 } else { f[2] };
            Some(mk(next_seq, t, f, validity::VALID))
        }
        // A repeated or older sequence number is a restarted plant once the old stream is stale
        // (then the frame is well-formed and accepted); before that it is poisoned and rejected.
        Feed::Repeat | Feed::Reorder { .. } => {
            let t = fresh_time(0.1)?;
            let back = match step.feed {
                Feed::Reorder { back } => back,
                _ => 0,
            };
            let f = if m.stale(now) { good_feature() } else { poison };
            Some(mk(m.last_seq.saturating_sub(back), t, f, validity::VALID))
        }
        Feed::Future { ahead } => Some(mk(
            next_seq,
            now.saturating_add(FUTURE_TOLERANCE_NS)
                .saturating_add(ahead),
            poison,
            validity::VALID,
        )),
        Feed::Past { back } => {
            if m.last_time == 0 {
                return None;
            }
            Some(mk(
                next_seq,
                m.last_time.saturating_sub(back),
                poison,
                validity::VALID,
            ))
        }
        Feed::Restart { seq, nan } => {
            let t = fresh_time(0.1)?;
            // Accepted if the old stream is stale (a good frame then), else rejected (poisoned).
            let mut f = if m.stale(now) || (seq as u64) > m.last_seq {
                good_feature()
            } else {
                poison
            };
            if nan {
                f[0] = f64::NAN;
            }
            Some(mk(seq as u64, t, f, validity::VALID))
        }
    }
}

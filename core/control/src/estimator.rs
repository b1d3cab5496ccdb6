//! Feature velocity and acceleration from timestamped frames, and the gate that rejects corrupt
//! samples before they reach the network.
//!
//! V(k) = (s(k) − s(k−1)) / (t(k) − t(k−1)) and ΔV(k) = (V(k) − V(k−1)) / (t(k) − t(k−1)), with
//! capture times from the plant, so that a 60 Hz camera under a 1 kHz loop is differentiated over
//! frame intervals, not servo cycles. Pure arithmetic.

use handeye_contract::ipc::{validity, FeatureSample};
use handeye_contract::vec3::{is_finite, scale, sub, V3};

/// Why a sample was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A component is NaN or infinite.
    NonFinite,
    /// A component is beyond the configured plausibility bounds.
    OutOfRange,
    /// Sequence number not newer than the last accepted one.
    Reordered,
    /// Capture time in the future, or not after the previous capture.
    BadTime,
}

/// Gate bounds.
#[derive(Debug, Clone, Copy)]
pub struct Gate {
    /// |x|, |y| bound.
    pub max_abs_xy: f64,
    /// z bound.
    pub max_z: f64,
    /// Allowed clock skew into the future, ns.
    pub future_tolerance_ns: u64,
}

/// The estimator state.
#[derive(Debug, Clone)]
pub struct Estimator {
    gate: Gate,
    last_seq: u64,
    last_time: u64,
    s: V3,
    v: V3,
    a: V3,
    frames: u32,
}

/// The estimate after a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// s(k).
    pub s: V3,
    /// V(k); valid once `frames >= 2`.
    pub v: V3,
    /// ΔV(k); valid once `frames >= 3`.
    pub a: V3,
    /// Frames since the last reset.
    pub frames: u32,
    /// Interval to the previous frame, s (0 for the first).
    pub dt: f64,
}

impl Estimator {
    /// A fresh estimator.
    pub fn new(gate: Gate) -> Self {
        Self {
            gate,
            last_seq: 0,
            last_time: 0,
            s: [0.0; 3],
            v: [0.0; 3],
            a: [0.0; 3],
            frames: 0,
        }
    }

    /// Forgets the history (after a gap); keeps the sequence guard.
    pub fn reset(&mut self) {
        self.frames = 0;
        self.v = [0.0; 3];
        self.a = [0.0; 3];
    }

    /// Forgets everything including the sequence guard (a new plant instance).
    pub fn reset_all(&mut self) {
        self.reset();
        self.last_seq = 0;
        self.last_time = 0;
    }

    /// Sequence number of the last accepted frame.
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// Checks a sample against the gate without changing state.
    pub fn check(&self, f: &FeatureSample, now_ns: u64) -> Result<(), Rejection> {
        if f.seq <= self.last_seq {
            return Err(Rejection::Reordered);
        }
        if f.capture_time_ns > now_ns.saturating_add(self.gate.future_tolerance_ns)
            || (self.last_time != 0 && f.capture_time_ns <= self.last_time)
        {
            return Err(Rejection::BadTime);
        }
        if f.valid == validity::VALID {
            if !is_finite(f.feature) {
                return Err(Rejection::NonFinite);
            }
            let [x, y, z] = f.feature;
            if x.abs() > self.gate.max_abs_xy
                || y.abs() > self.gate.max_abs_xy
                || z <= 0.0
                || z > self.gate.max_z
            {
                return Err(Rejection::OutOfRange);
            }
        }
        Ok(())
    }

    /// Accepts a gated, valid sample and updates V and ΔV.
    pub fn accept(&mut self, f: &FeatureSample) -> Estimate {
        let dt = if self.frames == 0 {
            0.0
        } else {
            (f.capture_time_ns - self.last_time) as f64 * 1e-9
        };
        if self.frames >= 1 && dt > 0.0 {
            let v = scale(sub(f.feature, self.s), 1.0 / dt);
            if self.frames >= 2 {
                self.a = scale(sub(v, self.v), 1.0 / dt);
            }
            self.v = v;
        }
        self.s = f.feature;
        self.frames = self.frames.saturating_add(1);
        self.last_seq = f.seq;
        self.last_time = f.capture_time_ns;
        Estimate {
            s: self.s,
            v: self.v,
            a: self.a,
            frames: self.frames,
            dt,
        }
    }

    /// Records an invalid-but-well-ordered sample: advances the sequence guard, breaks the history.
    pub fn skip_invalid(&mut self, f: &FeatureSample) {
        self.last_seq = f.seq;
        self.last_time = f.capture_time_ns;
        self.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate() -> Gate {
        Gate {
            max_abs_xy: 10.0,
            max_z: 10.0,
            future_tolerance_ns: 1_000_000,
        }
    }

    fn fs(seq: u64, t: u64, s: V3) -> FeatureSample {
        FeatureSample {
            seq,
            capture_time_ns: t,
            feature: s,
            valid: validity::VALID,
            reserved: 0,
        }
    }

    #[test]
    fn differentiates_over_capture_times() {
        let mut e = Estimator::new(gate());
        let dt = 16_666_667u64; // 60 Hz
        for k in 0..4u64 {
            let t = (k + 1) * dt;
            let tt = t as f64 * 1e-9;
            let s = [0.5 * tt * tt, tt, 0.1];
            let est = e.accept(&fs(k + 1, t, s));
            if k >= 2 {
                assert!((est.a[0] - 1.0).abs() < 1e-6, "{:?}", est.a);
                assert!((est.v[1] - 1.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn rejects_bad_samples() {
        let mut e = Estimator::new(gate());
        e.accept(&fs(5, 1000, [0.0, 0.0, 0.1]));
        let now = 2_000;
        assert_eq!(
            e.check(&fs(5, 1500, [0.0, 0.0, 0.1]), now),
            Err(Rejection::Reordered)
        );
        assert_eq!(
            e.check(&fs(4, 1500, [0.0, 0.0, 0.1]), now),
            Err(Rejection::Reordered)
        );
        assert_eq!(
            e.check(&fs(6, 900, [0.0, 0.0, 0.1]), now),
            Err(Rejection::BadTime)
        );
        assert_eq!(
            e.check(&fs(6, now + 10_000_000, [0.0, 0.0, 0.1]), now),
            Err(Rejection::BadTime)
        );
        assert_eq!(
            e.check(&fs(6, 1500, [f64::NAN, 0.0, 0.1]), now),
            Err(Rejection::NonFinite)
        );
        assert_eq!(
            e.check(&fs(6, 1500, [0.0, f64::INFINITY, 0.1]), now),
            Err(Rejection::NonFinite)
        );
        assert_eq!(
            e.check(&fs(6, 1500, [1e9, 0.0, 0.1]), now),
            Err(Rejection::OutOfRange)
        );
        assert_eq!(
            e.check(&fs(6, 1500, [0.0, 0.0, -0.1]), now),
            Err(Rejection::OutOfRange)
        );
        assert_eq!(e.check(&fs(6, 1500, [0.0, 0.0, 0.1]), now), Ok(()));
    }
}

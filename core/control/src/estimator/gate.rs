//! The gate that rejects corrupt or unusable frames before they reach the filter, with the
//! reason. Pure arithmetic.

use handeye_contract::ipc::{validity, FeatureSample};
use handeye_contract::vec3::is_finite;

/// Why a frame was not accepted. The counts by reason are in the status (`docs/ipc.md` §3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A component is NaN or infinite.
    NonFinite,
    /// A component is beyond the configured plausibility bounds.
    OutOfRange,
    /// Older, on arrival, than the freshness limit: it cannot be used any more.
    Old,
    /// Captured in the future (beyond the allowed clock skew).
    Future,
    /// Sequence number not newer than the last accepted one, or captured not after it.
    OutOfOrder,
}

impl Rejection {
    /// Every reason, in the order of the status counters.
    pub const ALL: [Rejection; 5] = [
        Rejection::NonFinite,
        Rejection::OutOfRange,
        Rejection::Old,
        Rejection::Future,
        Rejection::OutOfOrder,
    ];

    /// Index into per-reason counters.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Name used by the CLI and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Rejection::NonFinite => "non-finite",
            Rejection::OutOfRange => "out-of-range",
            Rejection::Old => "old",
            Rejection::Future => "future",
            Rejection::OutOfOrder => "out-of-order",
        }
    }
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

/// The sequence and capture-time guard, and the plausibility bounds.
#[derive(Debug, Clone)]
pub struct FrameGate {
    gate: Gate,
    last_seq: u64,
    last_time: u64,
}

impl FrameGate {
    /// A gate that has seen nothing.
    pub fn new(gate: Gate) -> Self {
        Self {
            gate,
            last_seq: 0,
            last_time: 0,
        }
    }

    /// Forgets the sequence guard (a new plant instance).
    pub fn reset(&mut self) {
        self.last_seq = 0;
        self.last_time = 0;
    }

    /// Sequence number of the last accepted frame.
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// Checks a frame without changing state. `max_age_ns`: frames older than this on arrival
    /// are [`Rejection::Old`].
    pub fn check(&self, f: &FeatureSample, now_ns: u64, max_age_ns: u64) -> Result<(), Rejection> {
        if f.seq <= self.last_seq || (self.last_time != 0 && f.capture_time_ns <= self.last_time) {
            return Err(Rejection::OutOfOrder);
        }
        if f.capture_time_ns > now_ns.saturating_add(self.gate.future_tolerance_ns) {
            return Err(Rejection::Future);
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
        if now_ns.saturating_sub(f.capture_time_ns) > max_age_ns {
            return Err(Rejection::Old);
        }
        Ok(())
    }

    /// Records a checked frame (valid or flagged invalid): advances the guards.
    pub fn pass(&mut self, f: &FeatureSample) {
        self.last_seq = f.seq;
        self.last_time = f.capture_time_ns;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate() -> FrameGate {
        FrameGate::new(Gate {
            max_abs_xy: 10.0,
            max_z: 10.0,
            future_tolerance_ns: 1_000_000,
        })
    }

    fn fs(seq: u64, t: u64, s: [f64; 3]) -> FeatureSample {
        FeatureSample {
            seq,
            capture_time_ns: t,
            feature: s,
            valid: validity::VALID,
            link_latency_ns: 0,
        }
    }

    #[test]
    fn rejects_bad_frames_by_reason() {
        let mut g = gate();
        g.pass(&fs(5, 1000, [0.0, 0.0, 0.1]));
        let now = 2_000;
        let age = u64::MAX;
        let ok = [0.0, 0.0, 0.1];
        assert_eq!(
            g.check(&fs(5, 1500, ok), now, age),
            Err(Rejection::OutOfOrder)
        );
        assert_eq!(
            g.check(&fs(4, 1500, ok), now, age),
            Err(Rejection::OutOfOrder)
        );
        assert_eq!(
            g.check(&fs(6, 900, ok), now, age),
            Err(Rejection::OutOfOrder)
        );
        assert_eq!(
            g.check(&fs(6, now + 10_000_000, ok), now, age),
            Err(Rejection::Future)
        );
        let nan = [f64::NAN, 0.0, 0.1];
        assert_eq!(
            g.check(&fs(6, 1500, nan), now, age),
            Err(Rejection::NonFinite)
        );
        let inf = [0.0, f64::INFINITY, 0.1];
        assert_eq!(
            g.check(&fs(6, 1500, inf), now, age),
            Err(Rejection::NonFinite)
        );
        let far = [1e9, 0.0, 0.1];
        assert_eq!(
            g.check(&fs(6, 1500, far), now, age),
            Err(Rejection::OutOfRange)
        );
        let neg = [0.0, 0.0, -0.1];
        assert_eq!(
            g.check(&fs(6, 1500, neg), now, age),
            Err(Rejection::OutOfRange)
        );
        assert_eq!(g.check(&fs(6, 1500, ok), now, 100), Err(Rejection::Old));
        assert_eq!(g.check(&fs(6, 1500, ok), now, 500), Ok(()));
        let names: Vec<_> = Rejection::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(
            names,
            [
                "non-finite",
                "out-of-range",
                "old",
                "future",
                "out-of-order"
            ]
        );
        assert!(Rejection::ALL
            .iter()
            .enumerate()
            .all(|(i, r)| r.index() == i));
    }
}

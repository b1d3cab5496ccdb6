//! The ring guard (`generator.ring_guard`, `docs/method.md` §3, "An arm that lags"): a loop
//! that commands a large acceleration with no mean for a second is ringing, not tracking (a lag
//! or delay in the plant it was not told of), and its bandwidth is cut. Pure arithmetic, per
//! cycle; no allocation.

use handeye_contract::vec3::{norm, V3};

/// Averaging time of the commanded acceleration's mean and power, s.
const WINDOW_S: f64 = 1.0;
/// Ringing: the commanded acceleration's RMS above this fraction of `limits.max_accel` ...
const LEVEL: f64 = 0.5;
/// ... with the norm of its mean below this fraction of the RMS (an object that accelerates
/// for a second asks for a mean, a limit cycle does not).
const ZERO_MEAN: f64 = 0.3;
/// The speed-up in force at a detection times this is the cap from then on.
const CUT: f64 = 0.7;
/// The evidence is forgotten (the cap rises by e) over this, s: a plant's lag does not come and
/// go, a false detection should not slow the loop for ever.
const FORGET_S: f64 = 300.0;
/// The cap is never below this.
const FLOOR: f64 = 0.01;

/// The ring guard's state.
#[derive(Debug, Clone, Copy)]
pub(super) struct RingGuard {
    on: bool,
    mean: V3,
    power: f64,
    /// Time since the last detection (or start), s: a new one needs a whole window of evidence.
    since_s: f64,
    cap: f64,
    detections: u32,
}

impl RingGuard {
    pub(super) fn new(on: bool) -> Self {
        Self {
            on,
            mean: [0.0; 3],
            power: 0.0,
            since_s: 0.0,
            cap: f64::INFINITY,
            detections: 0,
        }
    }

    /// One cycle of `dt_s`: the acceleration commanded in track mode (0 otherwise), the speed-up
    /// in force and the acceleration limit.
    pub(super) fn observe(&mut self, dt_s: f64, accel: V3, speedup: f64, max_accel: f64) {
        if !self.on || dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        let k = (dt_s / WINDOW_S).min(1.0);
        for (m, a) in self.mean.iter_mut().zip(accel) {
            *m += k * (a - *m);
        }
        self.power += k * (norm(accel).powi(2) - self.power);
        self.since_s += dt_s;
        self.cap *= (dt_s / FORGET_S).exp();
        let level = LEVEL * max_accel;
        let ringing = self.power > level * level
            && norm(self.mean).powi(2) < ZERO_MEAN * ZERO_MEAN * self.power
            && self.since_s >= WINDOW_S;
        if ringing && speedup.is_finite() {
            self.cap = (CUT * speedup).max(FLOOR);
            self.detections = self.detections.saturating_add(1);
            self.mean = [0.0; 3];
            self.power = 0.0;
            self.since_s = 0.0;
        }
    }

    /// The largest speed-up it allows (infinite until a detection).
    pub(super) fn cap(&self) -> f64 {
        self.cap
    }

    /// Detections since start.
    #[cfg(test)]
    pub(super) fn detections(&self) -> u32 {
        self.detections
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    #[test]
    fn a_limit_cycle_cuts_the_bandwidth_and_tracking_does_not() {
        // ±1.8 m/s² at 4 Hz: ringing. The cut comes within about a second, from the speed-up
        // in force.
        let mut g = RingGuard::new(true);
        for k in 0..1500 {
            let t = k as f64 * DT;
            let a = 1.8 * (std::f64::consts::TAU * 4.0 * t).sin();
            g.observe(DT, [a, 0.5 * a, 0.0], 1.6, 2.0);
        }
        assert_eq!(g.detections(), 1);
        assert!((g.cap() - 1.12).abs() < 5e-3, "{}", g.cap());
        // An object that accelerates at 1.5 m/s² for seconds: a mean, not a ring.
        let mut h = RingGuard::new(true);
        for _ in 0..5000 {
            h.observe(DT, [1.5, 0.0, 0.0], 1.6, 2.0);
        }
        assert_eq!(h.detections(), 0);
        // A noisy loop at a tenth of the limit: not a ring either.
        let mut n = RingGuard::new(true);
        for k in 0..5000 {
            let a = if k % 2 == 0 { 0.2 } else { -0.2 };
            n.observe(DT, [a; 3], 1.0, 2.0);
        }
        assert_eq!(n.detections(), 0);
        assert_eq!(n.cap(), f64::INFINITY);
        // Off: never.
        let mut off = RingGuard::new(false);
        for k in 0..1500 {
            let a = 1.8 * (std::f64::consts::TAU * 4.0 * k as f64 * DT).sin();
            off.observe(DT, [a; 3], 1.6, 2.0);
        }
        assert_eq!(off.cap(), f64::INFINITY);
    }

    #[test]
    fn the_cap_is_forgotten_slowly() {
        let mut g = RingGuard::new(true);
        for k in 0..1500 {
            let a = 1.8 * (std::f64::consts::TAU * 4.0 * k as f64 * DT).sin();
            g.observe(DT, [a, 0.0, 0.0], 1.0, 2.0);
        }
        let cut = g.cap();
        assert!((cut - 0.7).abs() < 5e-3, "{cut}");
        // 60 s of quiet: up by e^(60/300).
        for _ in 0..60_000 {
            g.observe(DT, [0.0; 3], cut, 2.0);
        }
        assert!((g.cap() / cut - (0.2f64).exp()).abs() < 1e-2, "{}", g.cap());
    }
}

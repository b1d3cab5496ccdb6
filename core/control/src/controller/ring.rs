//! The ring guard (`generator.ring_guard`, `docs/method.md` §3, "An arm that lags"): a loop
//! that commands a large acceleration with no mean, swinging from one sign to the other at a
//! regular rate, is ringing, not tracking (a lag or delay in the plant it was not told of), and
//! its bandwidth is cut. A noisy camera's chatter, or an approach that accelerates and brakes,
//! swings irregularly. Pure arithmetic, per cycle; no allocation.

use handeye_contract::vec3::{norm, V3};

/// Averaging time of the commanded acceleration's mean and power, s.
const WINDOW_S: f64 = 1.0;
/// Ringing: the commanded acceleration's RMS above this fraction of `limits.max_accel` ...
const LEVEL: f64 = 0.5;
/// ... with the norm of its mean below this fraction of the RMS (an object that accelerates
/// for a second asks for a mean, a limit cycle does not).
const ZERO_MEAN: f64 = 0.3;
/// A swing: the commanded acceleration on an axis passing from beyond +this fraction of
/// `limits.max_accel` to beyond −this (or back).
const SWING: f64 = 0.25;
/// Ringing needs at least this many swings on an axis over the window ...
const MIN_SWINGS: f64 = 4.0;
/// ... at regular intervals: the mean change of the interval from one swing to the next below
/// this fraction of the mean interval (measured on traces: a 50 ms arm's limit cycle has a
/// coefficient of variation of 0.04–0.14, a noisy 30 Hz camera's approach 0.4–1.1).
const MAX_DEV: f64 = 0.3;
/// Weight of each swing in the averages of its interval.
const INTERVAL_WEIGHT: f64 = 0.125;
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
    /// Time since start, s.
    t_s: f64,
    /// Per axis: the sign of the last excursion beyond the swing level, the time of the last
    /// swing, the swings over the window (exponential), the last interval between swings, and
    /// the averages of the interval and of its change from one swing to the next.
    sign: [i8; 3],
    last_swing_s: [f64; 3],
    swings: [f64; 3],
    last_interval: [f64; 3],
    interval: [f64; 3],
    deviation: [f64; 3],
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
            t_s: 0.0,
            sign: [0; 3],
            last_swing_s: [f64::NAN; 3],
            swings: [0.0; 3],
            last_interval: [0.0; 3],
            interval: [0.0; 3],
            deviation: [0.0; 3],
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
        self.t_s += dt_s;
        let decay = (-dt_s / WINDOW_S).exp();
        let swing = SWING * max_accel;
        let mut regular = false;
        for i in 0..3 {
            self.swings[i] *= decay;
            let s = if accel[i] > swing {
                1
            } else if accel[i] < -swing {
                -1
            } else {
                0
            };
            if s != 0 && s != self.sign[i] {
                if self.sign[i] != 0 && self.last_swing_s[i].is_finite() {
                    let d = self.t_s - self.last_swing_s[i];
                    if self.last_interval[i] > 0.0 {
                        let dev = (d - self.last_interval[i]).abs();
                        self.interval[i] += INTERVAL_WEIGHT * (d - self.interval[i]);
                        self.deviation[i] += INTERVAL_WEIGHT * (dev - self.deviation[i]);
                    } else {
                        (self.interval[i], self.deviation[i]) = (d, d);
                    }
                    self.last_interval[i] = d;
                    self.swings[i] += 1.0;
                }
                self.sign[i] = s;
                self.last_swing_s[i] = self.t_s;
            }
            let m = self.interval[i];
            regular |= self.swings[i] >= MIN_SWINGS && m > 0.0 && self.deviation[i] < MAX_DEV * m;
        }
        self.cap *= (dt_s / FORGET_S).exp();
        let level = LEVEL * max_accel;
        let ringing = self.power > level * level
            && norm(self.mean).powi(2) < ZERO_MEAN * ZERO_MEAN * self.power
            && regular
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
        // Large swings at irregular intervals (a noisy camera's approach): not a ring.
        let mut c = RingGuard::new(true);
        let mut x = 12345u64;
        let mut sign = 1.0;
        let mut next = 0usize;
        for k in 0..5000 {
            if k == next {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                // Half-periods of 30-330 ms.
                next = k + 30 + (x >> 33) as usize % 300;
                sign = -sign;
            }
            c.observe(DT, [1.8 * sign, 0.0, 0.0], 1.0, 2.0);
        }
        assert_eq!(c.detections(), 0);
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

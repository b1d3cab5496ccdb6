//! The process noise that follows the object's motion (`estimator.adapt_process_noise`): an
//! adjustable level, as trackers use for a manoeuvring target. q is what the filter assumes of
//! the disturbance's jerk; a still object wants it small (the filter then averages the camera's
//! noise over many frames), a moving one large (else the filter lags it). Each frame's
//! innovations, in units of their own predicted standard deviation, tell which:
//!
//! - a filter whose model holds has white innovations of unit variance;
//! - a filter that lags what it follows (the object's motion, the mapping's error, motion it
//!   was not told) has innovations of one sign frame after frame: their lag-one correlation
//!   goes toward +1, and their size grows;
//! - a filter that follows the noise (q too large, or the measurement noise taken too small)
//!   has negatively correlated innovations.
//!
//! So each axis's q is raised by [`Q_RAISE`] or more (by the innovations' mean square, up to
//! [`MAX_RAISE`]) on every frame while its innovations' average
//! lag-one correlation is above [`RHO_HIGH`] (while they are not far below their predicted
//! spread, [`RHO_MIN_NIS`]), or their average normalised square is above
//! [`NIS_HIGH`] (a lag too
//! large for a measurement noise off by the factor of 2-3 that the online measurement of
//! `adapt_noise` has from second to second); otherwise it decays by e every
//! `process_noise_time_s`, since the innovations cannot show a q that is too large (they stay
//! nearly white). It stays between `process_noise_floor` and the larger of `max_process_noise`
//! and `process_noise`, and starts at `process_noise`. Pure arithmetic, no allocation.

use handeye_contract::vec3::V3;

/// Weight of each frame in the averages of the innovations' test (per axis).
const WEIGHT: f64 = 0.0625;
/// One frame's normalised innovation counts at most this much, in standard deviations (a
/// glitch raises q by one step at most).
const CLIP: f64 = 5.0;
/// Average lag-one correlation of the normalised innovations above which the filter lags.
pub const RHO_HIGH: f64 = 0.5;
/// The correlation counts only while the average normalised innovation squared is at least
/// this: innovations far below their predicted spread (a noise-free camera, where the filter's
/// uncertainty is all process noise) say q is ample, however smooth they are.
pub const RHO_MIN_NIS: f64 = 0.5;
/// Average normalised innovation squared (1 when the model holds) above which the filter lags.
pub const NIS_HIGH: f64 = 8.0;
/// Factor of each raise, per frame: at least this, or the average normalised innovation
/// squared when larger, up to [`MAX_RAISE`].
pub const Q_RAISE: f64 = 4.0;
/// The largest factor of one raise.
pub const MAX_RAISE: f64 = 25.0;

/// The adaptation's bounds and speed, feature units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Smallest q.
    pub floor: f64,
    /// Largest q.
    pub ceiling: f64,
    /// Time constant of the decay, s per e-fold.
    pub decay_s: f64,
}

/// The adapted process noise per axis and the innovations' averages.
#[derive(Debug, Clone, Copy)]
pub struct ProcessNoise {
    q: V3,
    prev: V3,
    prev_ok: bool,
    sq: V3,
    lag: V3,
}

impl ProcessNoise {
    /// Starts at `q0`.
    pub fn new(q0: f64) -> Self {
        Self {
            q: [q0; 3],
            prev: [0.0; 3],
            prev_ok: false,
            sq: [0.0; 3],
            lag: [0.0; 3],
        }
    }

    /// The adapted q per axis.
    pub fn q(&self) -> V3 {
        self.q
    }

    /// The average lag-one correlation of an axis's normalised innovations (0 before two
    /// frames).
    pub fn correlation(&self, axis: usize) -> f64 {
        if self.sq[axis] > 0.0 {
            self.lag[axis] / self.sq[axis]
        } else {
            0.0
        }
    }

    /// The next innovation does not follow the last one (the filter was reset, frames were
    /// skipped): no lag-one product spans it.
    pub fn break_sequence(&mut self) {
        self.prev_ok = false;
    }

    /// One frame's innovations `nu` over their predicted standard deviations, `tau` seconds
    /// after the last frame.
    pub fn observe(&mut self, tau: f64, nu: V3, b: &Bounds) {
        if !(tau > 0.0 && nu.iter().all(|x| x.is_finite())) {
            self.prev_ok = false;
            return;
        }
        let nu = nu.map(|x| x.clamp(-CLIP, CLIP));
        let floor = b.floor.min(b.ceiling);
        let decay = (-tau / b.decay_s).exp();
        for i in 0..3 {
            self.sq[i] += WEIGHT * (nu[i] * nu[i] - self.sq[i]);
            if self.prev_ok {
                self.lag[i] += WEIGHT * (nu[i] * self.prev[i] - self.lag[i]);
            }
            let lagging = self.correlation(i) > RHO_HIGH && self.sq[i] >= RHO_MIN_NIS;
            let q = if lagging || self.sq[i] > NIS_HIGH {
                // By at least Q_RAISE, and by as much as the innovations are too large (a lag
                // of 10 σ is followed within a few frames, not after a decade per step).
                self.q[i].max(floor) * self.sq[i].clamp(Q_RAISE, MAX_RAISE)
            } else {
                self.q[i] * decay
            };
            self.q[i] = q.clamp(floor, b.ceiling);
        }
        self.prev = nu;
        self.prev_ok = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::test_util::gauss;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const B: Bounds = Bounds {
        floor: 1e-9,
        ceiling: 0.1,
        decay_s: 0.5,
    };

    #[test]
    fn white_innovations_let_q_decay_to_its_floor() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut p = ProcessNoise::new(1e-5);
        let mut raised = 0;
        for _ in 0..50 * 20 {
            let before = p.q();
            p.observe(
                0.02,
                [gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)],
                &B,
            );
            raised += (0..3).filter(|&i| p.q()[i] > before[i]).count();
        }
        assert_eq!(p.q(), [B.floor; 3]);
        // White noise crosses the thresholds rarely: 2 % of frames at most.
        assert!(raised <= 60, "{raised} raises in 3 × 1000 white frames");
    }

    #[test]
    fn a_lag_raises_q_within_a_few_frames() {
        let mut p = ProcessNoise::new(1e-9);
        // Innovations of one sign and growing: the filter lags an onset of motion.
        let mut frames = 0;
        while p.q()[0] < 1e-3 {
            let n = 1.0 + 0.5 * f64::from(frames);
            let w = if frames % 2 == 0 { 0.5 } else { -0.5 };
            p.observe(0.02, [n, w, -w], &B);
            frames += 1;
            assert!(frames < 20, "q {:?} after {frames} frames", p.q());
        }
        // The axes that do not lag are not raised.
        assert_eq!(p.q()[1], B.floor);
    }

    #[test]
    fn a_filter_that_follows_the_noise_is_not_raised() {
        // Measurement noise taken 3 times too small: innovations 3 times too large, and
        // negatively correlated (the filter chases each frame).
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut p = ProcessNoise::new(1e-5);
        let mut last = [0.0; 3];
        for _ in 0..500 {
            let e = [gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)];
            let nu = [0, 1, 2].map(|i| 1.7 * (e[i] - 0.5 * last[i]));
            last = e;
            p.observe(0.02, nu, &B);
        }
        assert!(p.q().iter().all(|&q| q < 1e-5), "{:?}", p.q());
        assert!((0..3).all(|i| p.correlation(i) < 0.0));
    }

    #[test]
    fn q_stays_within_its_bounds_and_ignores_non_finite_input() {
        let mut p = ProcessNoise::new(1.0);
        p.observe(0.02, [0.0; 3], &B);
        assert!(p.q().iter().all(|&q| q <= B.ceiling));
        for _ in 0..100 {
            p.observe(0.02, [1e300, 1e300, 1e300], &B);
        }
        assert_eq!(p.q(), [B.ceiling; 3]);
        let q = p.q();
        p.observe(0.02, [f64::NAN, 0.0, 0.0], &B);
        p.observe(0.0, [1.0; 3], &B);
        assert_eq!(p.q(), q);
    }
}

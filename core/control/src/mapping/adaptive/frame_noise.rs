//! The camera's noise as the frames themselves show it, over a few frames: for the adaptive
//! network's identification, which must not take a noisy camera's frames for signal before the
//! estimator has measured the noise (its measurement waits for quiet inputs, and starts at an
//! ideal camera's prior).
//!
//! Per axis, the third divided difference of four consecutive frames on their capture times,
//! normalised to unit noise gain: d = Σ cₖ sₖ / √(Σ cₖ²), cₖ = 1 / Πⱼ≠ₖ (tₖ − tⱼ). White noise
//! of variance σ² gives E[d²] = σ², and two consecutive d (three frames shared) are correlated
//! by −3/4 at equal spacing; a smooth motion gives d ≈ m, nearly the same in consecutive
//! windows. So E[d²] − E[d d′] = 1.75 σ² + m (m − m′): the motion cancels but for the change of
//! its third derivative between windows, and the noise is (E[d²] − E[d d′]) / 1.75, measured
//! within a few frames of the first, whatever the hand does. Means are exponential with weight
//! max(1/n, 1/8); a frame gap starts again. Fixed-size state, no allocation.

use handeye_contract::vec3::V3;

/// Weight of the newest sample once warmed up (a memory of about eight frames).
const WEIGHT: f64 = 1.0 / 8.0;

/// The noise estimate's state.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameNoise {
    /// The last four frames' capture times (s, relative to `t0`) and features, oldest first.
    t: [f64; 4],
    s: [V3; 4],
    frames: usize,
    t0_ns: u64,
    prev_d: V3,
    has_prev: bool,
    sq: V3,
    lag: V3,
    n: u32,
}

impl FrameNoise {
    /// Starts again (a frame gap, a reset).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Takes a frame captured at `t_ns`.
    pub fn push(&mut self, t_ns: u64, s: V3) {
        if self.frames == 0 {
            self.t0_ns = t_ns;
        }
        let t = t_ns.saturating_sub(self.t0_ns) as f64 * 1e-9;
        if self.frames > 0 && t <= self.t[(self.frames - 1).min(3)] {
            return;
        }
        if self.frames < 4 {
            self.t[self.frames] = t;
            self.s[self.frames] = s;
            self.frames += 1;
        } else {
            self.t.rotate_left(1);
            self.s.rotate_left(1);
            self.t[3] = t;
            self.s[3] = s;
        }
        if self.frames < 4 {
            return;
        }
        let c = crate::estimator::third_difference_weights(self.t);
        let gain = c.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(gain.is_finite() && gain > 0.0) {
            return;
        }
        let d: V3 =
            std::array::from_fn(|i| (0..4).map(|k| c[k] * self.s[k][i]).sum::<f64>() / gain);
        if !d.iter().all(|x| x.is_finite()) {
            return;
        }
        if self.has_prev {
            self.n = self.n.saturating_add(1);
            let w = (1.0 / self.n as f64).max(WEIGHT);
            for i in 0..3 {
                self.sq[i] += w * (d[i] * d[i] - self.sq[i]);
                self.lag[i] += w * (d[i] * self.prev_d[i] - self.lag[i]);
            }
        }
        self.prev_d = d;
        self.has_prev = true;
    }

    /// The noise's standard deviation per axis where it dominates the frames' third
    /// differences (their lag-one correlation negative: white noise gives −3/4, a smooth
    /// motion +1), else 0 (the motion hides the noise; it is then small beside the motion);
    /// None before two windows were seen.
    pub fn sigma(&self) -> Option<V3> {
        (self.n > 0).then(|| {
            std::array::from_fn(|i| {
                if self.lag[i] < 0.0 {
                    ((self.sq[i] - self.lag[i]) / 1.75).max(0.0).sqrt()
                } else {
                    0.0
                }
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::test_util::gauss;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn white_noise_on_a_smooth_motion_is_measured_within_a_few_tens_of_frames() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut f = FrameNoise::default();
        let sigma = 6e-4;
        let mut sum = [0.0; 3];
        let mut k = 0;
        for n in 0..400u64 {
            let t = n as f64 * 0.02;
            let smooth = [0.05 * (1.3 * t).sin(), 0.3 * t * t, -0.02 * t];
            let s = std::array::from_fn(|i| smooth[i] + sigma * gauss(&mut rng));
            f.push(n * 20_000_000, s);
            if n >= 40 {
                let e = f.sigma().unwrap();
                for i in 0..3 {
                    sum[i] += e[i];
                }
                k += 1;
            }
        }
        for i in 0..3 {
            let mean = sum[i] / k as f64;
            assert!((mean / sigma - 1.0).abs() < 0.25, "axis {i}: {mean:e}");
        }
    }

    #[test]
    fn a_noise_free_accelerating_motion_reads_as_almost_no_noise() {
        let mut f = FrameNoise::default();
        for n in 0..200u64 {
            let t = n as f64 * 0.01;
            // A hand accelerating and braking: the third derivative changes sign.
            let s = [0.1 * (3.0 * t).sin(), 0.02 * t * t * t, 0.0];
            f.push(n * 10_000_000, s);
        }
        let e = f.sigma().unwrap();
        assert!(e.iter().all(|&x| x < 1e-7), "{e:?}");
    }

    #[test]
    fn irregular_frame_times_keep_the_unit_gain() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut f = FrameNoise::default();
        let sigma = 1e-3;
        let mut t_ns = 0u64;
        let mut sum = 0.0;
        let mut k = 0;
        for n in 0..600 {
            t_ns += 33_000_000 + ((gauss(&mut rng) * 2e6) as i64).unsigned_abs();
            let s = [sigma * gauss(&mut rng), 0.0, 0.0];
            f.push(t_ns, s);
            if n > 40 {
                sum += f.sigma().unwrap()[0];
                k += 1;
            }
        }
        let mean = sum / k as f64;
        assert!((mean / sigma - 1.0).abs() < 0.25, "{mean:e}");
    }
}

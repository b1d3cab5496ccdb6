//! The online measurement of the camera's noise (`estimator.adapt_noise`, `docs/method.md` §3a,
//! "Measuring the noise online"): third divided differences of the frames less the motion the
//! commanded inputs caused, taken only while the inputs' own jerk is small beside them, raised
//! only while they look white, as a log-domain short average whose minimum over the window is
//! the estimate, bounded below by half their plain mean (a camera that reports whole pixels),
//! between `noise_floor` and the larger of `noise_ceiling` and ten times the prior. The
//! [`super::kalman::FeatureFilter`] owns one and uses its variance. No allocation.

use super::kalman::EstimatorParams;
use handeye_contract::vec3::V3;

/// −E[ln χ²₁] = γ + ln 2: the bias of a log-averaged single-degree variance sample.
const LN_CHI2_BIAS: f64 = 1.270_362_845_461_478;
/// Weight of each frame in the short log-domain average of the noise samples.
const SHORT_WEIGHT: f64 = 0.125;
/// Sub-windows of the minimum search over `noise_window_s`.
const MIN_BLOCKS: usize = 8;
/// The minimum of the short average lies this far (in ln σ²) below its mean, for white noise
/// (measured by the unit test `the_noise_estimate_holds_at_every_camera_rate`).
const MIN_BIAS: f64 = 1.1;
/// The noise is at least this fraction of the plain (linear-domain) mean of the samples over
/// `noise_window_s`. The log-domain minimum above is exact for Gaussian noise only: a camera
/// that reports whole pixels gives runs of identical frames, whose third differences are 0, and
/// the log average of a distribution with that much weight at 0 goes to its floor (measured:
/// 0.3 px of noise on a pixel grid was estimated at 0.000 px, 1 px at 0.12 px; the filter then
/// took every pixel flip for motion and the loop chattered at the acceleration limit). The
/// mean of the squares is the variance for any distribution; half of it leaves a Gaussian
/// camera's estimate alone (the minimum statistic's median is 0.78 of the variance) but for its
/// lowest tail. Samples enter it on the whiteness test's terms (white, or below the mean).
const LONG_FRACTION: f64 = 0.5;
/// A sample enters that mean clipped at this many times the noise already seen (the 99.7 %
/// point of a Gaussian sample's χ²₁), so that a glitch raises it by a bounded step.
const LIN_CLIP: f64 = 9.0;
/// A noise sample is taken only while the commanded inputs' own third difference is at most
/// this fraction of the larger of the sample and the noise in use: then a mapping error of up to
/// 1/INPUT_GATE (10×) of the input cannot be what the sample shows.
const INPUT_GATE: f64 = 0.1;
/// Noise samples averaged (in the log domain) before the first estimate replaces the prior.
const NOISE_WARMUP: u32 = 8;
/// Weight of each frame in the whiteness test's averages.
const WHITE_WEIGHT: f64 = 0.125;
/// The residual is taken as white noise while the lag-one estimate of σ² (from the products of
/// successive third differences, which white noise correlates at −0.75 and a smooth residual at
/// about +1) is at least this fraction of the direct one.
const WHITE_RATIO: f64 = 0.5;

/// The measurement noise in use and the state of its measurement, per axis.
#[derive(Debug, Clone)]
pub(super) struct NoiseMeter {
    /// Measurement variance in use, per axis.
    pub(super) r: V3,
    /// Running mean of ln((third difference)² / 20) of the input-compensated frames (bias
    /// corrected), per axis, and its sample count.
    msq: V3,
    /// The mean of the samples themselves (linear domain) over `noise_window_s`: the noise is
    /// at least [`LONG_FRACTION`] of it.
    long_lin: V3,
    /// Noise samples taken so far per axis (saturating), for the warm-up average.
    noise_samples: [u32; 3],
    /// The whiteness test per axis: the previous third difference and its weights (valid when
    /// `prev_ok`), the averages of the lag-one and the direct estimate of σ², and the pairs seen.
    prev_d: V3,
    prev_w: [f64; 4],
    prev_ok: bool,
    lag_var: V3,
    direct_var: V3,
    pairs: u32,
    /// Until this instant the hand moved by inputs the filter does not know (rest, braking,
    /// exploration, collect): no noise sample spans it.
    unknown_until_ns: u64,
    /// The last three input-compensated frames (time, y), oldest first, and the inputs' own
    /// motion h at each.
    recent: [(u64, V3); 3],
    recent_h: [V3; 3],
    recent_len: usize,
    /// Minima of the short average per sub-window (ln σ²), the current one, how many are
    /// complete, and when the current one started.
    blocks: [V3; MIN_BLOCKS],
    block: usize,
    blocks_used: usize,
    block_start: u64,
}

impl NoiseMeter {
    /// The prior variance `r` per axis, nothing measured yet.
    pub(super) fn new(r: V3) -> Self {
        Self {
            r,
            msq: r.map(f64::ln),
            long_lin: r,
            noise_samples: [0; 3],
            prev_d: [0.0; 3],
            prev_w: [0.0; 4],
            prev_ok: false,
            lag_var: [0.0; 3],
            direct_var: [0.0; 3],
            pairs: 0,
            unknown_until_ns: 0,
            recent: [(0, [0.0; 3]); 3],
            recent_h: [[0.0; 3]; 3],
            recent_len: 0,
            blocks: [[f64::INFINITY; 3]; MIN_BLOCKS],
            block: 0,
            blocks_used: 0,
            block_start: 0,
        }
    }

    /// Until `until_ns` the hand moves by inputs the filter is not told: no sample spans it.
    pub(super) fn inputs_unknown(&mut self, until_ns: u64) {
        self.unknown_until_ns = self.unknown_until_ns.max(until_ns);
    }

    /// The filter restarted (its h is zero again): no third difference spans the restart.
    pub(super) fn restart(&mut self) {
        self.recent_len = 0;
    }

    /// A frame's input-compensated feature `y` (the frame less `h`, the motion the commanded
    /// inputs caused) captured at `t_ns`. The measurement noise from third (divided) differences, y(k) − 3y(k−1) + 3y(k−2) − y(k−3)
    /// at equal intervals, of the frames less the motion the commanded inputs caused (y = z − h, h'' = u): their variance
    /// is 20σ² plus (jerk·T³)² of what remains, the object's own motion and the mapping's error,
    /// which is negligible at camera rates (1e-7 for 0.1 /s³ at 50 Hz). So the object's motion
    /// is not taken for noise, as the innovations would take it. The mapping's error is
    /// (G − I) times the inputs' own third difference Δ³h: a sample is taken only while |Δ³h|
    /// is at most [`INPUT_GATE`] of the larger of |Δ³y| and the noise in use, so that a
    /// mapping off by up to 200 % (a changed mount, an unseen stick) never raises the estimate,
    /// while a camera's noise, far above the inputs' jerk, is taken from the first frames.
    /// Frames at unequal intervals (a drop) are skipped; one glitch moves the estimate by at
    /// most 25 of its variances. The estimate stays between `noise_floor` and the larger of
    /// `noise_ceiling` and ten times the prior.
    pub(super) fn observe(&mut self, p: &EstimatorParams, t_ns: u64, y: V3, h: V3) {
        if p.adapt_noise && self.recent_len == 3 {
            let [(t0, y0), (t1, y1), (t2, y2)] = self.recent;
            let [h0, h1, h2] = self.recent_h;
            let d = [t1 - t0, t2 - t1, t_ns.saturating_sub(t2)];
            let (lo, hi) = (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]));
            if lo > 0 && (hi - lo) * 4 < lo && t0 > self.unknown_until_ns {
                let floor = p.noise_floor.powi(2);
                let block_ns = (p.noise_window_s * 1e9 / MIN_BLOCKS as f64) as u64;
                if self.block_start == 0 {
                    self.block_start = t_ns;
                }
                let next_block = t_ns.saturating_sub(self.block_start) >= block_ns;
                // Third divided difference on the frames' own times, weights w_k = 1/∏(t_k − t_j):
                // exact for any cubic-free signal at unequal intervals (a 60 Hz camera on a
                // 1 ms clock alternates 16 and 17 ms, where plain third differences take the
                // velocity for noise), with the variance σ²·Σw² on white noise.
                let ts = [
                    0.0,
                    d[0] as f64,
                    (d[0] + d[1]) as f64,
                    (d[0] + d[1] + d[2]) as f64,
                ]
                .map(|t| t * 1e-9);
                let w = super::third_difference_weights(ts);
                let w2: f64 = w.iter().map(|x| x * x).sum();
                let long_weight = (d[2] as f64 * 1e-9 / p.noise_window_s).min(1.0);
                // The covariance of this third difference with the previous one on white noise
                // is σ² times the products of their weights on the three frames they share.
                let pw = self.prev_w;
                let cross = w[0] * pw[1] + w[1] * pw[2] + w[2] * pw[3];
                let paired = self.prev_ok && cross < 0.0;
                if paired {
                    self.pairs = self.pairs.saturating_add(1);
                }
                let mut d3s = [0.0; 3];
                for i in 0..3 {
                    let d3 = w[0] * y0[i] + w[1] * y1[i] + w[2] * y2[i] + w[3] * y[i];
                    d3s[i] = d3;
                    let d3h = w[0] * h0[i] + w[1] * h1[i] + w[2] * h2[i] + w[3] * h[i];
                    if paired {
                        let lag = d3 * self.prev_d[i] / cross;
                        self.lag_var[i] += WHITE_WEIGHT * (lag - self.lag_var[i]);
                        self.direct_var[i] += WHITE_WEIGHT * (d3 * d3 / w2 - self.direct_var[i]);
                    }
                    // White noise, or a smooth residual (the mapping's or the model's error,
                    // a manoeuvre, the object's own jerk): the latter is only an upper bound on
                    // the noise, and may lower the estimate but never raise it.
                    let white =
                        self.pairs >= 4 && self.lag_var[i] > WHITE_RATIO * self.direct_var[i];
                    let scale = d3.abs().max((w2 * self.r[i]).sqrt());
                    if d3h.abs() <= INPUT_GATE * scale {
                        // Floored so that a residual of nothing gives the floor itself once
                        // the biases below are added back.
                        let raw = d3 * d3 / w2;
                        let sample = raw.max(floor * (-(LN_CHI2_BIAS + MIN_BIAS)).exp());
                        let l = sample.ln() + LN_CHI2_BIAS;
                        let n = self.noise_samples[i];
                        // A glitch (one wild frame) enters the plain mean clipped at
                        // [`LIN_CLIP`] times the noise already seen.
                        let lin = raw
                            .min(LIN_CLIP * self.long_lin[i].max(self.r[i]))
                            .max(floor);
                        if n < NOISE_WARMUP {
                            // The first samples replace the prior by their plain average: a
                            // prior far below the camera's noise would otherwise stay the
                            // window's minimum for a whole window.
                            let prev = if n == 0 { l } else { self.msq[i] };
                            self.msq[i] = prev + (l - prev) / f64::from(n + 1);
                        } else if white || l < self.msq[i] {
                            // A short average in the log domain, then the minimum of it over
                            // the window: what the model missed while the loop moved raises the
                            // average for a while, never the minimum.
                            self.msq[i] += SHORT_WEIGHT * (l - self.msq[i]);
                        }
                        if n == NOISE_WARMUP {
                            // From nothing after the warm-up, not through it: its first samples
                            // are the approach's transients as often as noise. The clip lets it
                            // rise by at most (1 + 8 k) per frame, k the frame interval over
                            // the window (a 60 Hz camera's real noise is reached from the floor
                            // in about 2 s).
                            self.long_lin[i] = floor;
                        }
                        if n >= NOISE_WARMUP && (white || lin < self.long_lin[i]) {
                            // A window-long exponential average.
                            self.long_lin[i] += long_weight * (lin - self.long_lin[i]);
                        }
                        self.noise_samples[i] = n.saturating_add(1);
                        if self.noise_samples[i] >= NOISE_WARMUP {
                            self.blocks[self.block][i] =
                                self.blocks[self.block][i].min(self.msq[i]);
                        }
                    }
                    let low = self
                        .blocks
                        .iter()
                        .take(self.blocks_used)
                        .fold(self.blocks[self.block][i], |m, b| m.min(b[i]));
                    if low.is_finite() {
                        let ceiling = (10.0 * p.noise[i]).max(p.noise_ceiling).powi(2);
                        self.r[i] = (low + MIN_BIAS)
                            .exp()
                            .max(LONG_FRACTION * self.long_lin[i])
                            .clamp(floor, ceiling);
                    }
                }
                self.prev_d = d3s;
                self.prev_w = w;
                self.prev_ok = true;
                if next_block {
                    self.block = (self.block + 1) % MIN_BLOCKS;
                    self.blocks_used = (self.blocks_used + 1).min(MIN_BLOCKS);
                    self.blocks[self.block] = [f64::INFINITY; 3];
                    self.block_start = t_ns;
                }
            } else {
                self.prev_ok = false;
            }
        } else {
            self.prev_ok = false;
        }
        if self.recent_len == 3 {
            self.recent = [self.recent[1], self.recent[2], (t_ns, y)];
            self.recent_h = [self.recent_h[1], self.recent_h[2], h];
        } else {
            self.recent[self.recent_len] = (t_ns, y);
            self.recent_h[self.recent_len] = h;
            self.recent_len += 1;
        }
    }
}

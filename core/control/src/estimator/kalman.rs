//! A Kalman filter of the feature, one per axis, with the state x = [s, v, d]: the feature
//! position, its velocity, and the disturbance acceleration d in s'' = u + d. u is the planned
//! feature acceleration the controller commanded (a known input, replayed from
//! [`super::inputs::Inputs`]); d is whatever else accelerates the feature: the object's own
//! motion, and the part of u that the mapping did not realise. d is a random walk driven by
//! white jerk of spectral density q (`estimator.process_noise`).
//!
//! Each frame updates the state at its capture time; [`FeatureFilter::predict`] carries it to
//! the instant of a command through the inputs commanded since, which compensates the camera's
//! latency and keeps the loop tracking between frames and across short dropouts. The
//! measurement noise starts at the configured prior and, with `adapt_noise`, follows the third
//! divided differences of the frames less the inputs' effect ([`FeatureFilter::adapt_noise`]):
//! only while the inputs' own jerk is small beside them, may rise only while they look white
//! (a smooth residual is a model error, not noise), and stays between `noise_floor` and the
//! larger of `noise_ceiling` and ten times the prior. No allocation after
//! [`FeatureFilter::new`].

use super::inputs::Inputs;
use super::process_noise::{Bounds, ProcessNoise};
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
/// camera's estimate alone (the minimum statistic's median is 0.77 of the variance) but for its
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

/// The filter's settings (validated and scaled to feature units by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorParams {
    /// Prior measurement noise, standard deviation per axis, feature units.
    pub noise: V3,
    /// Follow the measured innovations instead of keeping the prior.
    pub adapt_noise: bool,
    /// Memory of the noise adaptation, s.
    pub noise_window_s: f64,
    /// Smallest noise the adaptation goes down to, feature units.
    pub noise_floor: f64,
    /// Largest noise the adaptation goes up to, feature units (at least 10× the prior is
    /// always allowed).
    pub noise_ceiling: f64,
    /// Spectral density q of the disturbance's jerk, feature²/s⁵: the fixed value, or where
    /// the adaptation starts.
    pub process_noise: f64,
    /// Follow the object's motion: lower q while the model holds, raise it while the
    /// innovations show the filter lagging ([`super::process_noise`]).
    pub adapt_process_noise: bool,
    /// Smallest q the adaptation goes down to, feature²/s⁵.
    pub process_noise_floor: f64,
    /// Time constant of the adaptation's decay of q (per e-fold), s.
    pub process_noise_time_s: f64,
    /// The largest process noise the controller may raise q to for the loop's speed-up
    /// (`generator.max_speedup`), feature²/s⁵.
    pub max_process_noise: f64,
    /// Relative uncertainty κ of the commanded input: the realised feature acceleration is
    /// taken to differ from u by up to κ·|u| (a mapping is never exact), as a random
    /// acceleration over each propagation. Opens the filter while the loop accelerates, and
    /// leaves it smoothing when the hand is still.
    pub input_uncertainty: f64,
    /// The same for the mappings whose error the disturbance feed-forward absorbs (the network,
    /// the calibrated controllers): the part of their error that changes faster than the
    /// disturbance state follows (the controller sets the one in force by mapping).
    pub feedforward_input_uncertainty: f64,
    /// Initial standard deviation of the velocity, feature units/s.
    pub initial_velocity: f64,
    /// Initial standard deviation of the disturbance, feature units/s².
    pub initial_disturbance: f64,
    /// Commanded inputs kept (one per servo cycle at most).
    pub input_capacity: usize,
}

/// One axis: mean and covariance.
#[derive(Debug, Clone, Copy, Default)]
struct Axis {
    x: [f64; 3],
    p: [[f64; 3]; 3],
}

impl Axis {
    /// `qu`: variance of a random acceleration held over the interval (the input's uncertainty).
    fn propagate(&mut self, tau: f64, ds: f64, dv: f64, q: f64, qu: f64) {
        let [s, v, d] = self.x;
        let h = 0.5 * tau * tau;
        self.x = [s + v * tau + d * h + ds, v + d * tau + dv, d];
        let f = [[1.0, tau, h], [0.0, 1.0, tau], [0.0, 0.0, 1.0]];
        let mut fp = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                fp[i][j] = (0..3).map(|k| f[i][k] * self.p[k][j]).sum();
            }
        }
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let (t4, t5) = (t3 * tau, t3 * t2);
        let qm = [
            [t5 / 20.0, t4 / 8.0, t3 / 6.0],
            [t4 / 8.0, t3 / 3.0, t2 / 2.0],
            [t3 / 6.0, t2 / 2.0, tau],
        ];
        for i in 0..3 {
            for j in 0..3 {
                let fpf: f64 = (0..3).map(|k| fp[i][k] * f[j][k]).sum();
                self.p[i][j] = fpf + q * qm[i][j];
            }
        }
        let g = [0.5 * t2, tau];
        for i in 0..2 {
            for j in 0..2 {
                self.p[i][j] += qu * g[i] * g[j];
            }
        }
    }

    /// Variance of the position after `tau` more seconds without a frame.
    fn position_variance_after(&self, tau: f64, q: f64) -> f64 {
        let f = [1.0, tau, 0.5 * tau * tau];
        let mut v = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                v += f[i] * self.p[i][j] * f[j];
            }
        }
        v + q * tau.powi(5) / 20.0
    }

    /// Measurement update with variance r; returns the innovation and its variance.
    fn update(&mut self, z: f64, r: f64) -> (f64, f64) {
        let nu = z - self.x[0];
        let s = self.p[0][0] + r;
        let k = [self.p[0][0] / s, self.p[1][0] / s, self.p[2][0] / s];
        let row = self.p[0];
        for i in 0..3 {
            self.x[i] += k[i] * nu;
            for j in 0..3 {
                self.p[i][j] -= k[i] * row[j];
            }
        }
        // Keep P symmetric against rounding.
        for i in 0..3 {
            for j in 0..i {
                let m = 0.5 * (self.p[i][j] + self.p[j][i]);
                self.p[i][j] = m;
                self.p[j][i] = m;
            }
        }
        (nu, s)
    }
}

/// The state carried to an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Feature position.
    pub s: V3,
    /// Feature velocity, per s.
    pub v: V3,
    /// Disturbance acceleration, per s².
    pub d: V3,
    /// Largest standard deviation of the position over the axes.
    pub sigma: f64,
}

/// The filter of the three feature components.
#[derive(Debug, Clone)]
pub struct FeatureFilter {
    p: EstimatorParams,
    axes: [Axis; 3],
    t_ns: u64,
    frames: u32,
    /// Measurement variance in use, per axis.
    r: V3,
    /// Running mean of ln((third difference)² / 20) of the input-compensated frames (bias
    /// corrected), per axis, and its sample count.
    msq: V3,
    /// The mean of the samples themselves (linear domain) over `noise_window_s`: the noise is
    /// at least [`LONG_FRACTION`] of it.
    long_lin: V3,
    innovations: u32,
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
    /// The feature motion the commanded inputs alone caused since the last reset, at the last
    /// frame: position and velocity.
    h: V3,
    hv: V3,
    /// Minima of the short average per sub-window (ln σ²), the current one, how many are
    /// complete, and when the current one started.
    blocks: [V3; MIN_BLOCKS],
    block: usize,
    blocks_used: usize,
    block_start: u64,
    /// The adapted process noise, and the least one in force (the loop's speed-up).
    q_adapt: ProcessNoise,
    q_least: f64,
    /// The mean input over the last frame interval, per axis.
    mean_u: V3,
    inputs: Inputs,
}

impl FeatureFilter {
    /// A filter that has seen no frame. Allocates the input ring.
    pub fn new(p: EstimatorParams) -> Self {
        let r = [p.noise[0].powi(2), p.noise[1].powi(2), p.noise[2].powi(2)];
        Self {
            inputs: Inputs::new(p.input_capacity),
            p,
            axes: [Axis::default(); 3],
            t_ns: 0,
            frames: 0,
            r,
            msq: r.map(f64::ln),
            long_lin: r,
            innovations: 0,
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
            h: [0.0; 3],
            hv: [0.0; 3],
            blocks: [[f64::INFINITY; 3]; MIN_BLOCKS],
            block: 0,
            blocks_used: 0,
            block_start: 0,
            q_adapt: ProcessNoise::new(p.process_noise),
            q_least: 0.0,
            mean_u: [0.0; 3],
        }
    }

    /// Sets the input uncertainties in force (the controller sets them by mapping): κ of the
    /// whole input (`input_uncertainty`) and κ_d of its fast part
    /// (`feedforward_input_uncertainty`), each as a random acceleration held over an interval.
    pub fn set_input_uncertainty(&mut self, k: f64, k_d: f64) {
        self.p.input_uncertainty = k;
        self.p.feedforward_input_uncertainty = k_d;
    }

    /// Parameters.
    pub fn params(&self) -> &EstimatorParams {
        &self.p
    }

    /// Forgets the state (after a gap or a loss of the object); keeps the noise estimate.
    pub fn reset(&mut self) {
        self.frames = 0;
    }

    /// Frames since the last reset.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Capture time of the last frame, ns.
    pub fn time_ns(&self) -> u64 {
        self.t_ns
    }

    /// The measurement noise in use, standard deviation per axis.
    pub fn noise(&self) -> V3 {
        [self.r[0].sqrt(), self.r[1].sqrt(), self.r[2].sqrt()]
    }

    /// The time constant of the disturbance estimate per axis, s, for frames every
    /// `interval_s`: the per-axis model is a triple integrator driven by white jerk of density
    /// q (the axis's, in force), measured with variance r (the axis's), whose steady-state
    /// Kalman filter has its poles near (q / (r T))^(1/6) rad/s; this returns 1/ω. The
    /// estimate of d reaches 63 % of a step in 2.4-2.7 times that (unit test). 0 on an axis
    /// where any of the three is not positive.
    pub fn disturbance_time_constant(&self, interval_s: f64) -> V3 {
        let q = self.process_noise();
        let mut out = [0.0; 3];
        for i in 0..3 {
            let r = self.r[i];
            if interval_s > 0.0 && r > 0.0 && q[i] > 0.0 {
                let t = (r * interval_s / q[i]).powf(1.0 / 6.0);
                if t.is_finite() {
                    out[i] = t;
                }
            }
        }
        out
    }

    /// The bandwidth of the filter's steady state, rad/s, at process noise `q` and frames every
    /// `interval_s`: (q / (r T))^(1/6) with the largest measurement variance in use (the inverse
    /// of [`Self::disturbance_time_constant`]); 0 when any is not positive.
    pub fn bandwidth(&self, q: f64, interval_s: f64) -> f64 {
        let r = self.r[0].max(self.r[1]).max(self.r[2]);
        let w = (q / (r * interval_s)).powf(1.0 / 6.0);
        if w.is_finite() && q > 0.0 && r > 0.0 && interval_s > 0.0 {
            w
        } else {
            0.0
        }
    }

    /// The process noise at which the filter's bandwidth is `rad_s` ([`Self::bandwidth`]).
    pub fn process_noise_for(&self, rad_s: f64, interval_s: f64) -> f64 {
        let r = self.r[0].max(self.r[1]).max(self.r[2]);
        r * interval_s * rad_s.powi(6)
    }

    /// Sets the least process noise in force (the controller raises it for the loop's
    /// speed-up; 0: none).
    pub fn set_least_process_noise(&mut self, q: f64) {
        self.q_least = q;
    }

    /// The process noise in force: the larger of the least one set and the configured (or,
    /// with `adapt_process_noise`, the adapted) one.
    pub fn process_noise(&self) -> V3 {
        let base = if self.p.adapt_process_noise {
            self.q_adapt.q()
        } else {
            [self.p.process_noise; 3]
        };
        base.map(|q| q.max(self.q_least))
    }

    /// Until `until_ns`, the hand moves by inputs that the filter is not told (at rest the
    /// plant brakes; a mapping's own exploration; collect): the noise measurement skips frames
    /// that span it.
    pub fn inputs_unknown(&mut self, until_ns: u64) {
        self.unknown_until_ns = self.unknown_until_ns.max(until_ns);
    }

    /// The planned feature acceleration `u` holds from `t_ns` on (0 while resting).
    pub fn command(&mut self, t_ns: u64, u: V3) {
        self.inputs.push(t_ns, u);
    }

    /// A frame `z` captured at `t_ns` (after the last one).
    pub fn update(&mut self, t_ns: u64, z: V3) {
        if self.frames == 0 {
            self.q_adapt.break_sequence();
            self.mean_u = [0.0; 3];
            for i in 0..3 {
                self.axes[i] = Axis {
                    x: [z[i], 0.0, 0.0],
                    p: [
                        [self.r[i], 0.0, 0.0],
                        [0.0, self.p.initial_velocity.powi(2), 0.0],
                        [0.0, 0.0, self.p.initial_disturbance.powi(2)],
                    ],
                };
            }
        } else {
            let tau = t_ns.saturating_sub(self.t_ns) as f64 * 1e-9;
            let (ds, dv, energy) = self.inputs.effect_and_energy(self.t_ns, t_ns);
            let q = self.process_noise();
            let k2 = self.p.input_uncertainty * self.p.input_uncertainty;
            let kd = self.p.feedforward_input_uncertainty;
            let mut nus = [0.0; 3];
            for i in 0..3 {
                let a = &mut self.axes[i];
                // A random acceleration held over the interval: κ of the whole input (a mapping
                // learnt online), or κ_d of its fast part only, the change of its mean from the
                // last interval and its spread within this one (a mapping whose slow error the
                // disturbance state follows: what changes faster than d follows is not).
                let mean_u = if tau > 0.0 {
                    dv[i] / tau
                } else {
                    self.mean_u[i]
                };
                let spread = if tau > 0.0 {
                    (energy[i] / tau - mean_u * mean_u).max(0.0)
                } else {
                    0.0
                };
                let change = mean_u - self.mean_u[i];
                self.mean_u[i] = mean_u;
                let qu = if tau > 0.0 { k2 * energy[i] / tau } else { 0.0 }
                    + kd * kd * (spread + change * change);
                a.propagate(tau, ds[i], dv[i], q[i], qu);
                let (nu, s) = a.update(z[i], self.r[i]);
                nus[i] = if s > 0.0 { nu / s.sqrt() } else { 0.0 };
            }
            if self.p.adapt_process_noise {
                let bounds = Bounds {
                    ceiling: self.p.max_process_noise.max(self.p.process_noise),
                    floor: self.p.process_noise_floor,
                    decay_s: self.p.process_noise_time_s,
                };
                self.q_adapt.observe(tau, nus, &bounds);
            }
            for i in 0..3 {
                self.h[i] += self.hv[i] * tau + ds[i];
                self.hv[i] += dv[i];
            }
        }
        if self.frames == 0 {
            (self.h, self.hv, self.recent_len) = ([0.0; 3], [0.0; 3], 0);
        }
        let y = [z[0] - self.h[0], z[1] - self.h[1], z[2] - self.h[2]];
        self.adapt_noise(t_ns, y);
        self.t_ns = t_ns;
        self.frames = self.frames.saturating_add(1);
    }

    /// The measurement noise from third (divided) differences, y(k) − 3y(k−1) + 3y(k−2) − y(k−3)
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
    fn adapt_noise(&mut self, t_ns: u64, y: V3) {
        if self.p.adapt_noise && self.recent_len == 3 {
            let [(t0, y0), (t1, y1), (t2, y2)] = self.recent;
            let [h0, h1, h2] = self.recent_h;
            let d = [t1 - t0, t2 - t1, t_ns.saturating_sub(t2)];
            let (lo, hi) = (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]));
            if lo > 0 && (hi - lo) * 4 < lo && t0 > self.unknown_until_ns {
                let floor = self.p.noise_floor.powi(2);
                let block_ns = (self.p.noise_window_s * 1e9 / MIN_BLOCKS as f64) as u64;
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
                let long_weight = (d[2] as f64 * 1e-9 / self.p.noise_window_s).min(1.0);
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
                    let d3h = w[0] * h0[i] + w[1] * h1[i] + w[2] * h2[i] + w[3] * self.h[i];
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
                        let lin = if n < NOISE_WARMUP {
                            raw
                        } else {
                            raw.min(LIN_CLIP * self.long_lin[i].max(self.r[i]))
                        }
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
                        if n < NOISE_WARMUP || white || lin < self.long_lin[i] {
                            // The plain mean up to one window's frames, then a window-long
                            // exponential average.
                            let k = (1.0 / f64::from(n + 1)).max(long_weight);
                            self.long_lin[i] += k * (lin - self.long_lin[i]);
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
                        let ceiling = (10.0 * self.p.noise[i]).max(self.p.noise_ceiling).powi(2);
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
                self.innovations = self.innovations.saturating_add(1);
            } else {
                self.prev_ok = false;
            }
        } else {
            self.prev_ok = false;
        }
        if self.recent_len == 3 {
            self.recent = [self.recent[1], self.recent[2], (t_ns, y)];
            self.recent_h = [self.recent_h[1], self.recent_h[2], self.h];
        } else {
            self.recent[self.recent_len] = (t_ns, y);
            self.recent_h[self.recent_len] = self.h;
            self.recent_len += 1;
        }
    }

    /// The state at `now_ns` (not before the last frame), through the inputs commanded since.
    pub fn predict(&self, now_ns: u64) -> Prediction {
        let now = now_ns.max(self.t_ns);
        let tau = (now - self.t_ns) as f64 * 1e-9;
        let (ds, dv) = self.inputs.effect(self.t_ns, now);
        let q = self.process_noise();
        let mut out = Prediction {
            s: [0.0; 3],
            v: [0.0; 3],
            d: [0.0; 3],
            sigma: 0.0,
        };
        for i in 0..3 {
            let a = &self.axes[i];
            let [s, v, d] = a.x;
            out.s[i] = s + v * tau + 0.5 * d * tau * tau + ds[i];
            out.v[i] = v + d * tau + dv[i];
            out.d[i] = d;
            out.sigma = out
                .sigma
                .max(a.position_variance_after(tau, q[i]).max(0.0).sqrt());
        }
        out
    }

    /// The posterior at the last frame's capture time.
    pub fn posterior(&self) -> Prediction {
        self.predict(self.t_ns)
    }
}

#[cfg(test)]
mod tests;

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
//! differences of the frames less the inputs' effect ([`FeatureFilter::adapt_noise`]), between
//! a floor and ten times the prior. No allocation after [`FeatureFilter::new`].

use super::inputs::Inputs;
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
    /// Spectral density q of the disturbance's jerk, feature²/s⁵.
    pub process_noise: f64,
    /// Relative uncertainty κ of the commanded input: the realised feature acceleration is
    /// taken to differ from u by up to κ·|u| (a mapping is never exact), as a random
    /// acceleration over each propagation. Opens the filter while the loop accelerates, and
    /// leaves it smoothing when the hand is still.
    pub input_uncertainty: f64,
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

    /// Measurement update with variance r; returns the innovation.
    fn update(&mut self, z: f64, r: f64) -> f64 {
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
        nu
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
    innovations: u32,
    /// The last three input-compensated frames (time, y), oldest first.
    recent: [(u64, V3); 3],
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
            innovations: 0,
            recent: [(0, [0.0; 3]); 3],
            recent_len: 0,
            h: [0.0; 3],
            hv: [0.0; 3],
            blocks: [[f64::INFINITY; 3]; MIN_BLOCKS],
            block: 0,
            blocks_used: 0,
            block_start: 0,
        }
    }

    /// Sets the input uncertainty κ in force (the controller sets it by mapping).
    pub fn set_input_uncertainty(&mut self, k: f64) {
        self.p.input_uncertainty = k;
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

    /// The time constant of the disturbance estimate, s, for frames every `interval_s`: the
    /// per-axis model is a triple integrator driven by white jerk of density q, measured with
    /// variance r, whose steady-state Kalman filter has its poles near (q / (r T))^(1/6) rad/s
    /// (the largest r of the axes in use); this returns 1/ω. The estimate of d reaches 63 % of a
    /// step in 2.4-2.7 times that (unit test). 0 when any of the three is not positive.
    pub fn disturbance_time_constant(&self, interval_s: f64) -> f64 {
        let r = self.r[0].max(self.r[1]).max(self.r[2]);
        let q = self.p.process_noise;
        if interval_s > 0.0 && r > 0.0 && q > 0.0 {
            let t = (r * interval_s / q).powf(1.0 / 6.0);
            if t.is_finite() {
                return t;
            }
        }
        0.0
    }

    /// The planned feature acceleration `u` holds from `t_ns` on (0 while resting).
    pub fn command(&mut self, t_ns: u64, u: V3) {
        self.inputs.push(t_ns, u);
    }

    /// A frame `z` captured at `t_ns` (after the last one).
    pub fn update(&mut self, t_ns: u64, z: V3) {
        if self.frames == 0 {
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
            let q = self.p.process_noise;
            let k2 = self.p.input_uncertainty * self.p.input_uncertainty;
            for i in 0..3 {
                let a = &mut self.axes[i];
                let qu = if tau > 0.0 { k2 * energy[i] / tau } else { 0.0 };
                a.propagate(tau, ds[i], dv[i], q, qu);
                a.update(z[i], self.r[i]);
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

    /// The measurement noise from third differences y(k) − 3y(k−1) + 3y(k−2) − y(k−3) of the
    /// frames less the motion the commanded inputs caused (y = z − h, h'' = u): their variance
    /// is 20σ² plus (jerk·T³)² of what remains, the object's own motion and the mapping's error,
    /// which is negligible at camera rates (1e-7 for 0.1 /s³ at 50 Hz). So neither the
    /// object's motion nor the hand's commanded jerk is taken for noise, as the innovations
    /// would take them. Frames at unequal intervals (a drop) are skipped; one glitch moves the
    /// estimate by at most 25 of its variances.
    fn adapt_noise(&mut self, t_ns: u64, y: V3) {
        if self.p.adapt_noise && self.recent_len == 3 {
            let [(t0, y0), (t1, y1), (t2, y2)] = self.recent;
            let d = [t1 - t0, t2 - t1, t_ns.saturating_sub(t2)];
            let (lo, hi) = (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]));
            if lo > 0 && (hi - lo) * 4 < lo {
                let floor = self.p.noise_floor.powi(2);
                let block_ns = (self.p.noise_window_s * 1e9 / MIN_BLOCKS as f64) as u64;
                if self.block_start == 0 {
                    self.block_start = t_ns;
                }
                let next_block = t_ns.saturating_sub(self.block_start) >= block_ns;
                for i in 0..3 {
                    let d3 = y[i] - 3.0 * y2[i] + 3.0 * y1[i] - y0[i];
                    let sample = (d3 * d3 / 20.0).max(floor);
                    // A short average in the log domain (a prior far from the camera's noise
                    // is forgotten within a few frames either way), then the minimum of it over
                    // the window: what the model missed while the loop moved (the mapping's
                    // error, a manoeuvre) raises the average for a while, never the minimum.
                    self.msq[i] += SHORT_WEIGHT * (sample.ln() + LN_CHI2_BIAS - self.msq[i]);
                    self.blocks[self.block][i] = self.blocks[self.block][i].min(self.msq[i]);
                    let low = self
                        .blocks
                        .iter()
                        .take(self.blocks_used)
                        .fold(self.blocks[self.block][i], |m, b| m.min(b[i]));
                    let ceiling = (10.0 * self.p.noise[i]).powi(2);
                    self.r[i] = (low + MIN_BIAS).exp().clamp(floor, ceiling);
                }
                if next_block {
                    self.block = (self.block + 1) % MIN_BLOCKS;
                    self.blocks_used = (self.blocks_used + 1).min(MIN_BLOCKS);
                    self.blocks[self.block] = [f64::INFINITY; 3];
                    self.block_start = t_ns;
                }
                self.innovations = self.innovations.saturating_add(1);
            }
        }
        if self.recent_len == 3 {
            self.recent = [self.recent[1], self.recent[2], (t_ns, y)];
        } else {
            self.recent[self.recent_len] = (t_ns, y);
            self.recent_len += 1;
        }
    }

    /// The state at `now_ns` (not before the last frame), through the inputs commanded since.
    pub fn predict(&self, now_ns: u64) -> Prediction {
        let now = now_ns.max(self.t_ns);
        let tau = (now - self.t_ns) as f64 * 1e-9;
        let (ds, dv) = self.inputs.effect(self.t_ns, now);
        let q = self.p.process_noise;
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
                .max(a.position_variance_after(tau, q).max(0.0).sqrt());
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

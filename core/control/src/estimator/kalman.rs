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
//! divided differences of the frames less the inputs' effect ([`super::noise`]):
//! only while the inputs' own jerk is small beside them, may rise only while they look white
//! (a smooth residual is a model error, not noise), and stays between `noise_floor` and the
//! larger of `noise_ceiling` and ten times the prior. No allocation after
//! [`FeatureFilter::new`].

use super::inputs::Inputs;
use super::noise::NoiseMeter;
use super::process_noise::{Bounds, ProcessNoise};
use handeye_contract::vec3::V3;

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
    /// The measurement noise in use and its online measurement.
    noise: NoiseMeter,
    /// The feature motion the commanded inputs alone caused since the last reset, at the last
    /// frame: position and velocity.
    h: V3,
    hv: V3,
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
            noise: NoiseMeter::new(r),
            h: [0.0; 3],
            hv: [0.0; 3],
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
        [
            self.noise.r[0].sqrt(),
            self.noise.r[1].sqrt(),
            self.noise.r[2].sqrt(),
        ]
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
            let r = self.noise.r[i];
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
        let r = self.noise.r[0].max(self.noise.r[1]).max(self.noise.r[2]);
        let w = (q / (r * interval_s)).powf(1.0 / 6.0);
        if w.is_finite() && q > 0.0 && r > 0.0 && interval_s > 0.0 {
            w
        } else {
            0.0
        }
    }

    /// The process noise at which the filter's bandwidth is `rad_s` ([`Self::bandwidth`]).
    pub fn process_noise_for(&self, rad_s: f64, interval_s: f64) -> f64 {
        let r = self.noise.r[0].max(self.noise.r[1]).max(self.noise.r[2]);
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
        self.noise.inputs_unknown(until_ns);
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
                        [self.noise.r[i], 0.0, 0.0],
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
                let (nu, s) = a.update(z[i], self.noise.r[i]);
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
            (self.h, self.hv) = ([0.0; 3], [0.0; 3]);
            self.noise.restart();
        }
        let y = [z[0] - self.h[0], z[1] - self.h[1], z[2] - self.h[2]];
        self.noise.observe(&self.p, t_ns, y, self.h);
        self.t_ns = t_ns;
        self.frames = self.frames.saturating_add(1);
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

//! Drift without hand state (`docs/method.md`, "Drift without hand state"): what the features
//! reveal about the error of dead reckoning while collecting.
//!
//! While collecting, the object is static, so the feature is a fixed, smooth function of the
//! hand's true position: s = f(q). Dead reckoning gives q_dr = q + D(t), D the accumulated drift
//! (a plant that does not realise the commands exactly), e = Ḋ the drift rate. Then
//!
//!   s(t) = g(q_dr) + L·v_dr + M·a_dr + c(t),
//!
//! with g = f, expanded as a cubic polynomial in q_dr over the collect box (a gain error of the
//! arm, q = G·q_dr, is absorbed in g: it is invisible in the features, and harmless: it scales
//! the box), L·v_dr + M·a_dr the effect of a lag of the arm behind the commands to second order
//! (q ≈ q_dr − τ·v_dr + τ²·a_dr for a first-order velocity servo), and c(t) ≈ −J·D(t) the drift
//! seen in the features, J = ∂g/∂q_dr. The model is fitted in the position domain, where the
//! drift accumulates (its signal grows with time), by a Kalman filter per feature axis: the 25
//! coefficients of g, L and M are constant, c(t) is driven by a drift rate ċ that changes as a
//! random walk (`rate_walk`, in m/s per √s through ‖J‖). The drift
//! is e = −J⁻¹·ċ, in m/s, with its standard deviation from the filter's covariance; it is
//! *significant* when the χ² of ċ against its covariance exceeds `significance` (a test with a
//! known false-alarm rate, not a threshold on a biased estimate).
//!
//! The measurement noise of the filter is the larger of the feature noise the caller gives, a
//! floor (the cubic's own model error), and the noise measured from the frames' third
//! differences; no frame is fitted before that measurement has `min_noise_samples` samples, so
//! that the covariance, and the test, is honest from the first frame fitted. There is no
//! warm-up and no span rule: early in a run ċ is confounded with the cubic along the short path
//! the hand has taken, which the covariance says, and e is given as soon as every column of J
//! (a hand axis) is known to `max_jacobian_uncertainty` (each axis excited enough).
//!
//! General, not tuned to a scenario: nothing is calibrated, g is identified as the exploration
//! covers the box, and the estimate is refused while J is uncertain or badly conditioned. An
//! object at constant velocity adds a linear trend to c and reads as drift: collect runs need a
//! static object for this check to mean what it says (the collect procedure asks for one). Pure
//! arithmetic, fixed-size state, no allocation.

use crate::mapping::mat3::{self, Mat3};
use handeye_contract::vec3::{is_finite, norm, sub, V3};

/// Monomials of degree 1 to 3 in three variables.
const NM: usize = 19;
/// Velocity and acceleration regressors (the lag terms, to second order).
const NV: usize = 6;
/// Index of c (the constant and drift offset) and of ċ (the drift rate) in the state.
const IC: usize = NM + NV;
const IR: usize = NM + NV + 1;
/// State size per feature axis.
const N: usize = NM + NV + 2;

/// The estimator's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureDriftParams {
    /// Scale of the position regressors, m (the collect box's half-extent).
    pub half_extent: f64,
    /// Scale of the velocity regressors, m/s (the collect speed limit).
    pub speed_scale: f64,
    /// Scale of the acceleration regressors, m/s² (the collect acceleration limit).
    pub accel_scale: f64,
    /// How fast the drift rate may change: its random walk, m/s per √s.
    pub rate_walk: f64,
    /// Smallest measurement noise of the filter, feature units (the cubic's model error).
    pub noise_floor: f64,
    /// Memory of the noise measured from the frames' third differences, s.
    pub noise_memory_s: f64,
    /// No frame is fitted before the feature noise has been measured from this many third
    /// differences of the frames: a frame fitted with a noise not yet known (the floor, for a
    /// daemon told nothing of its camera) counts as nearly exact, and the fit's covariance,
    /// and with it the test, is then overconfident for good.
    pub min_noise_samples: u64,
    /// Largest relative standard deviation of any column of J (a hand axis) for an estimate:
    /// the drift in m/s, e = −J⁻¹·ċ, is given only once every axis has been excited enough
    /// for J to be known ([`FeatureDrift::jacobian_uncertainty`]).
    pub max_jacobian_uncertainty: f64,
    /// Smallest conditioning |det J| / (‖J‖_F/√3)³ of an identified J.
    pub min_conditioning: f64,
    /// The χ² (3 degrees of freedom) the drift rate seen in the features must exceed to be
    /// significant: 16.27 is a false-alarm probability of 10⁻³ per test on pure noise.
    pub significance: f64,
}

impl Default for FeatureDriftParams {
    fn default() -> Self {
        Self {
            half_extent: 0.2,
            speed_scale: 0.25,
            accel_scale: 1.5,
            rate_walk: 1e-3,
            noise_floor: 1e-5,
            noise_memory_s: 10.0,
            min_noise_samples: 30,
            max_jacobian_uncertainty: 0.2,
            min_conditioning: 0.05,
            significance: 16.27,
        }
    }
}

/// The fit and its newest estimate.
#[derive(Debug, Clone)]
pub struct FeatureDrift {
    p: FeatureDriftParams,
    /// Per feature axis: the state [g (19), L (3), M (3), c, ċ].
    theta: [[f64; N]; 3],
    /// Shared covariance, absolute (feature units²).
    cov: [[f64; N]; N],
    /// The first frame's dead-reckoned position (the origin of the regressors).
    origin: Option<V3>,
    /// The previous frame: (capture time, dead-reckoned position), for the velocity.
    prev: Option<(u64, V3)>,
    /// The previous pair's velocity and its midpoint, for the acceleration.
    prev_v: Option<(u64, V3)>,
    /// The time of the last fitted frame, ns.
    last_ns: u64,
    /// Measurement noise variance measured from the third differences (None: none yet).
    r_meas: Option<f64>,
    /// Variance in use at the last update.
    r: f64,
    /// Samples of the measured noise.
    noise_samples: u64,
    /// The frame of the last noise sample, ns.
    noise_ns: Option<u64>,
    /// The last four frames (time, feature), newest last, for the measured noise.
    recent: [(u64, V3); 4],
    recent_len: usize,
    estimate: Option<V3>,
    sd: f64,
    chi2: f64,
}

/// The monomials of degree 1..=3 of `u` (fixed order), and, with `d`, their derivatives.
fn monomials(u: V3, out: &mut [f64; NM], d: Option<&mut [[f64; 3]; NM]>) {
    let mut k = 0;
    let mut grads = [[0.0; 3]; NM];
    for i in 0..3 {
        out[k] = u[i];
        grads[k][i] = 1.0;
        k += 1;
    }
    for i in 0..3 {
        for j in i..3 {
            out[k] = u[i] * u[j];
            grads[k][i] += u[j];
            grads[k][j] += u[i];
            k += 1;
        }
    }
    for i in 0..3 {
        for j in i..3 {
            for l in j..3 {
                out[k] = u[i] * u[j] * u[l];
                grads[k][i] += u[j] * u[l];
                grads[k][j] += u[i] * u[l];
                grads[k][l] += u[i] * u[j];
                k += 1;
            }
        }
    }
    debug_assert_eq!(k, NM);
    if let Some(d) = d {
        *d = grads;
    }
}

impl FeatureDrift {
    /// An empty fit.
    pub fn new(p: FeatureDriftParams) -> Self {
        let mut s = Self {
            p,
            theta: [[0.0; N]; 3],
            cov: [[0.0; N]; N],
            origin: None,
            prev: None,
            prev_v: None,
            last_ns: 0,
            r_meas: None,
            r: 0.0,
            noise_samples: 0,
            noise_ns: None,
            recent: [(0, [0.0; 3]); 4],
            recent_len: 0,
            estimate: None,
            sd: 0.0,
            chi2: 0.0,
        };
        s.reset();
        s
    }

    /// The parameters.
    pub fn params(&self) -> &FeatureDriftParams {
        &self.p
    }

    /// Forgets everything (a new collect run).
    pub fn reset(&mut self) {
        self.theta = [[0.0; N]; 3];
        self.cov = [[0.0; N]; N];
        for i in 0..N {
            // Prior variances (absolute, feature units²): wide on the model, the offset
            // and the rate.
            self.cov[i][i] = 1.0;
        }
        self.origin = None;
        self.prev = None;
        self.prev_v = None;
        self.last_ns = 0;
        self.r_meas = None;
        self.r = 0.0;
        self.noise_samples = 0;
        self.noise_ns = None;
        self.recent_len = 0;
        self.estimate = None;
        self.sd = 0.0;
    }

    /// Forgets the previous frames only (a gap: the next frame gives no velocity); the fit is
    /// kept.
    pub fn break_frames(&mut self) {
        self.prev = None;
        self.prev_v = None;
        self.recent_len = 0;
    }

    /// Adds a frame to the last four; their third difference when they are equally spaced
    /// (within 10 % of their mean interval).
    fn third_difference(&mut self, t_ns: u64, s: V3) -> Option<V3> {
        self.recent = [self.recent[1], self.recent[2], self.recent[3], (t_ns, s)];
        self.recent_len = (self.recent_len + 1).min(4);
        if self.recent_len < 4 {
            return None;
        }
        let t = self.recent.map(|(t, _)| t as f64);
        let mean = (t[3] - t[0]) / 3.0;
        if mean <= 0.0 || (1..4).any(|i| ((t[i] - t[i - 1]) - mean).abs() > 0.1 * mean) {
            return None;
        }
        let f = self.recent.map(|(_, s)| s);
        Some([0, 1, 2].map(|a| f[3][a] - 3.0 * f[2][a] + 3.0 * f[1][a] - f[0][a]))
    }

    /// The Jacobian ∂g/∂q_dr at `u` (scaled position), feature units per m.
    fn jacobian(&self, u: V3) -> Mat3 {
        let mut m = [0.0; NM];
        let mut d = [[0.0; 3]; NM];
        monomials(u, &mut m, Some(&mut d));
        let mut j = [[0.0; 3]; 3];
        for (a, row) in j.iter_mut().enumerate() {
            for (b, x) in row.iter_mut().enumerate() {
                *x = (0..NM).map(|k| self.theta[a][k] * d[k][b]).sum::<f64>() / self.p.half_extent;
            }
        }
        j
    }

    /// The largest relative standard deviation of a column of J at `u` (a hand axis): the
    /// filter's covariance of the cubic's coefficients through ∂m/∂u, against the column's norm
    /// (∞ for a zero column). Small once the hand has moved along that axis enough, against
    /// the noise, for the features' gradient there to be known.
    fn jacobian_uncertainty(&self, u: V3, j: &Mat3) -> f64 {
        let mut m = [0.0; NM];
        let mut d = [[0.0; 3]; NM];
        monomials(u, &mut m, Some(&mut d));
        let mut worst = 0.0f64;
        for b in 0..3 {
            let mut var = 0.0;
            for (k, dk) in d.iter().enumerate() {
                let row: f64 = (0..NM).map(|l| self.cov[k][l] * d[l][b]).sum();
                var += dk[b] * row;
            }
            // Each of the three rows has this variance (shared covariance).
            let sd = (3.0 * var.max(0.0)).sqrt() / self.p.half_extent;
            let col = (j[0][b] * j[0][b] + j[1][b] * j[1][b] + j[2][b] * j[2][b]).sqrt();
            worst = worst.max(if col > 0.0 { sd / col } else { f64::INFINITY });
        }
        worst
    }

    /// A valid frame `s` captured at `t_ns`, with the dead-reckoned hand position `q` at that
    /// instant; `noise` is the feature noise the caller knows (standard deviation, feature
    /// units; the configured or measured camera noise).
    pub fn frame(&mut self, t_ns: u64, s: V3, q: V3, noise: f64) {
        if !is_finite(s) || !is_finite(q) {
            return;
        }
        let Some((t0, q0)) = self.prev.filter(|(t0, _)| t_ns > *t0) else {
            if self.prev.is_none_or(|(t0, _)| t_ns > t0) {
                self.prev = Some((t_ns, q));
            }
            return;
        };
        self.prev = Some((t_ns, q));
        // The noise measured from the frames themselves: third differences of equally spaced
        // frames (the hand's smooth motion cancels to its jerk), var(Δ³s) = 20σ².
        if let Some(d3) = self.third_difference(t_ns, s) {
            let sample = (d3[0] * d3[0] + d3[1] * d3[1] + d3[2] * d3[2]) / 60.0;
            self.noise_samples += 1;
            let since = self
                .noise_ns
                .map_or(0.0, |t| t_ns.saturating_sub(t) as f64 * 1e-9);
            self.noise_ns = Some(t_ns);
            let w = (since / self.p.noise_memory_s)
                .max(1.0 / self.noise_samples as f64)
                .min(1.0);
            self.r_meas = Some(match self.r_meas {
                Some(x) => x + w * (sample - x),
                None => sample,
            });
        }
        let dt_pair = (t_ns - t0) as f64 * 1e-9;
        let v = sub(q, q0).map(|d| d / dt_pair);
        // The acceleration between this pair's velocity and the previous pair's (centred at the
        // pairs' midpoints).
        let mid = t0 / 2 + t_ns / 2;
        let prev_v = self.prev_v.replace((mid, v));
        let Some((m0, v0)) = prev_v.filter(|(m0, _)| mid > *m0) else {
            return;
        };
        let a = sub(v, v0).map(|d| d / ((mid - m0) as f64 * 1e-9));
        if self.noise_samples < self.p.min_noise_samples {
            return;
        }
        let origin = *self.origin.get_or_insert(q);
        let h = self.p.half_extent;
        let u = sub(q, origin).map(|d| d / h);
        // Predict: c += ċ·dt; ċ random walk, its density through the current ‖J‖.
        let dt = if self.last_ns == 0 {
            0.0
        } else {
            t_ns.saturating_sub(self.last_ns) as f64 * 1e-9
        };
        self.last_ns = t_ns;
        if dt > 0.0 {
            for th in self.theta.iter_mut() {
                th[IC] += th[IR] * dt;
            }
            // P ← F P Fᵀ with F = I + dt·e_IC e_IRᵀ.
            for j in 0..N {
                self.cov[IC][j] += dt * self.cov[IR][j];
            }
            for i in 0..N {
                self.cov[i][IC] += dt * self.cov[i][IR];
            }
            let jn = mat3::frobenius(&self.jacobian(u)) / 3f64.sqrt();
            let walk = self.p.rate_walk * jn.max(1e-6);
            self.cov[IR][IR] += walk * walk * dt;
        }
        let mut phi = [0.0; N];
        let mut m = [0.0; NM];
        monomials(u, &mut m, None);
        phi[..NM].copy_from_slice(&m);
        for i in 0..3 {
            phi[NM + i] = v[i] / self.p.speed_scale;
            phi[NM + 3 + i] = a[i] / self.p.accel_scale;
        }
        phi[IC] = 1.0;
        let mut pp = [0.0; N];
        for i in 0..N {
            pp[i] = (0..N).map(|j| self.cov[i][j] * phi[j]).sum();
        }
        let php: f64 = (0..N).map(|i| phi[i] * pp[i]).sum();
        let mut inn = [0.0; 3];
        for (a, x) in inn.iter_mut().enumerate() {
            *x = s[a] - (0..N).map(|i| self.theta[a][i] * phi[i]).sum::<f64>();
        }
        let floor = noise.max(self.p.noise_floor);
        let r = floor * floor;
        let r_meas = self.r_meas.unwrap_or(r);
        let r = r.max(r_meas);
        self.r = r;
        let denom = php + r;
        if !(denom.is_finite() && denom > 0.0) {
            self.reset();
            return;
        }
        for (a, th) in self.theta.iter_mut().enumerate() {
            for i in 0..N {
                th[i] += pp[i] / denom * inn[a];
            }
        }
        for i in 0..N {
            for j in 0..N {
                self.cov[i][j] -= pp[i] * pp[j] / denom;
            }
        }
        if !(0..N).all(|i| self.cov[i][i].is_finite() && self.cov[i][i] < 1e8) {
            self.reset();
            return;
        }
        self.solve(u);
    }

    fn solve(&mut self, u: V3) {
        self.estimate = None;
        self.sd = 0.0;
        self.chi2 = 0.0;
        let j = self.jacobian(u);
        if !mat3::is_finite(&j)
            || mat3::conditioning(&j) < self.p.min_conditioning
            || self.jacobian_uncertainty(u, &j) > self.p.max_jacobian_uncertainty
        {
            return;
        }
        let Some(inv) = mat3::inverse(&j) else {
            return;
        };
        let c = [self.theta[0][IR], self.theta[1][IR], self.theta[2][IR]];
        let e = [
            -(inv[0][0] * c[0] + inv[0][1] * c[1] + inv[0][2] * c[2]),
            -(inv[1][0] * c[0] + inv[1][1] * c[1] + inv[1][2] * c[2]),
            -(inv[2][0] * c[0] + inv[2][1] * c[1] + inv[2][2] * c[2]),
        ];
        // Each axis's ċ has variance P[ċ,ċ] (shared covariance, equal noise per axis), so
        // cov(e) = P[ċ,ċ]·J⁻¹J⁻ᵀ; its trace is the expected |e|² of pure noise.
        let tr: f64 = inv.iter().flatten().map(|x| x * x).sum();
        let sd = (self.cov[IR][IR].max(0.0) * tr).sqrt();
        // The test is on ċ itself, in the features (no J⁻¹ that an uncertain J would make
        // heavy-tailed): χ² = Σ ċ_a² / P[ċ,ċ].
        let chi2 = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) / self.cov[IR][IR].max(1e-300);
        if is_finite(e) && sd.is_finite() && chi2.is_finite() {
            self.estimate = Some(e);
            self.sd = sd;
            self.chi2 = chi2;
        }
    }

    /// The drift e = v_dr − v_true the features reveal, m/s (None: not identified yet).
    pub fn estimate(&self) -> Option<V3> {
        self.estimate
    }

    /// |e|, m/s (0 when not estimated).
    pub fn speed(&self) -> f64 {
        self.estimate.map_or(0.0, norm)
    }

    /// The standard deviation of |e| from the filter's covariance, m/s (0 when not estimated).
    pub fn sd(&self) -> f64 {
        self.sd
    }

    /// The measurement noise in use (standard deviation, feature units).
    pub fn noise(&self) -> f64 {
        self.r.sqrt()
    }

    /// The χ² of the drift rate seen in the features (0 when not estimated).
    pub fn chi2(&self) -> f64 {
        self.chi2
    }

    /// True when the drift exceeds `limit` (m/s) and is significant (its χ² above
    /// `significance`).
    pub fn drifting(&self, limit: f64) -> bool {
        self.estimate.is_some() && self.speed() > limit && self.chi2 > self.p.significance
    }
}

#[cfg(test)]
mod tests;

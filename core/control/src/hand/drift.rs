//! Drift without hand state (`docs/method.md`, "Drift without hand state"): what the features
//! reveal about the error of dead reckoning while collecting.
//!
//! While collecting, the object is static (or moves at a constant velocity), so the feature
//! velocity is the hand velocity seen through the local interaction matrix J:
//! ṡ = J·v_true (+ a constant for an object at constant velocity). Dead reckoning gives
//! v_dr = v_true + e, with e the drift (a plant that does not realise the commands exactly);
//! then ṡ = J·v_dr − J·e. Fitting the affine model ṡ = J·v_dr + c by recursive least squares
//! with forgetting, over pairs of frames a few frames apart (the feature displacement and the
//! dead-reckoned hand displacement over the same capture interval, as the online Broyden
//! estimators pair them), gives J and c; the drift is e = −J⁻¹·c, in m/s.
//!
//! General, not tuned to a scenario: nothing is calibrated, J is identified as it is needed
//! (the exploration excites every axis), and the estimate is refused while J is not
//! identified (too few pairs, or badly conditioned). An object at constant velocity adds a
//! constant to c and reads as drift: collect runs need a static object for this check to mean
//! what it says (the collect procedure asks for one). Pure arithmetic, fixed-size state.

use crate::mapping::mat3::{self, Mat3};
use handeye_contract::vec3::{is_finite, norm, sub, V3};

/// Frames kept: a pair spans `span` frame intervals.
const RING: usize = 8;

/// Regressors: v_dr (3) and 1. (A J linear in the hand's position, with the 9 regressors
/// v_dr ⊗ (q − q_ref) more, was tried and identified worse in the same time: more false drift.)
const N: usize = 4;

/// The estimator's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureDriftParams {
    /// Memory of the fit, s (the forgetting factor per pair is exp(−Δt / this)).
    pub memory_s: f64,
    /// Frame intervals spanned by one pair (≥ 1): longer spans average the feature noise.
    pub span: usize,
    /// Pairs fitted before an estimate is given.
    pub min_pairs: u64,
    /// Smallest conditioning |det J| / (‖J‖_F/√3)³ of an identified J.
    pub min_conditioning: f64,
}

impl Default for FeatureDriftParams {
    fn default() -> Self {
        Self {
            memory_s: 10.0,
            span: 3,
            min_pairs: 100,
            min_conditioning: 0.05,
        }
    }
}

/// The fit and its newest estimate.
#[derive(Debug, Clone)]
pub struct FeatureDrift {
    p: FeatureDriftParams,
    /// (capture time, feature, dead-reckoned hand position at it).
    ring: [(u64, V3, V3); RING],
    len: usize,
    head: usize,
    /// Per feature axis: [J row (3), c].
    theta: [[f64; N]; 3],
    /// Shared covariance of the regressors [v_dr, 1].
    cov: [[f64; N]; N],
    pairs: u64,
    estimate: Option<V3>,
}

impl FeatureDrift {
    /// An empty fit.
    pub fn new(p: FeatureDriftParams) -> Self {
        let mut s = Self {
            p,
            ring: [(0, [0.0; 3], [0.0; 3]); RING],
            len: 0,
            head: 0,
            theta: [[0.0; N]; 3],
            cov: [[0.0; N]; N],
            pairs: 0,
            estimate: None,
        };
        s.reset();
        s
    }

    /// Forgets everything (a new collect run, a gap in the frames).
    pub fn reset(&mut self) {
        self.len = 0;
        self.theta = [[0.0; N]; 3];
        self.cov = [[0.0; N]; N];
        for i in 0..N {
            self.cov[i][i] = 1e4;
        }
        self.pairs = 0;
        self.estimate = None;
    }

    /// Forgets the frames only (a gap: the next pair must not span it); the fit is kept.
    pub fn break_frames(&mut self) {
        self.len = 0;
    }

    /// A valid frame `s` captured at `t_ns`, with the dead-reckoned hand position `q` at that
    /// instant.
    pub fn frame(&mut self, t_ns: u64, s: V3, q: V3) {
        if !is_finite(s) || !is_finite(q) {
            return;
        }
        if self.len > 0 && t_ns <= self.ring[self.head].0 {
            return;
        }
        self.head = (self.head + 1) % RING;
        self.ring[self.head] = (t_ns, s, q);
        self.len = (self.len + 1).min(RING);
        let span = self.p.span.clamp(1, RING - 1);
        if self.len <= span {
            return;
        }
        let (t0, s0, q0) = self.ring[(self.head + RING - span) % RING];
        let dt = (t_ns - t0) as f64 * 1e-9;
        if dt <= 0.0 {
            return;
        }
        let v = sub(q, q0).map(|d| d / dt);
        let y = sub(s, s0).map(|d| d / dt);
        let x = [v[0], v[1], v[2], 1.0];
        let lambda = (-(dt / span as f64) / self.p.memory_s).exp();
        // RLS: k = P x / (λ + xᵀ P x); θ_j += k (y_j − θ_jᵀ x); P = (P − k xᵀ P) / λ.
        let mut px = [0.0; N];
        for i in 0..N {
            px[i] = (0..N).map(|j| self.cov[i][j] * x[j]).sum();
        }
        let denom = lambda + (0..N).map(|i| x[i] * px[i]).sum::<f64>();
        if !(denom.is_finite() && denom > 0.0) {
            self.reset();
            return;
        }
        let k = px.map(|v| v / denom);
        for j in 0..3 {
            let e = y[j] - (0..N).map(|i| self.theta[j][i] * x[i]).sum::<f64>();
            for i in 0..N {
                self.theta[j][i] += k[i] * e;
            }
        }
        for i in 0..N {
            for j in 0..N {
                self.cov[i][j] = (self.cov[i][j] - k[i] * px[j]) / lambda;
            }
        }
        // Keep the covariance bounded (no excitation for a long time makes it grow by 1/λ).
        for i in 0..N {
            if self.cov[i][i] > 1e8 || !self.cov[i][i].is_finite() {
                self.reset();
                return;
            }
        }
        self.pairs += 1;
        self.estimate = self.solve();
    }

    fn solve(&self) -> Option<V3> {
        if self.pairs < self.p.min_pairs {
            return None;
        }
        let j: Mat3 = [
            [self.theta[0][0], self.theta[0][1], self.theta[0][2]],
            [self.theta[1][0], self.theta[1][1], self.theta[1][2]],
            [self.theta[2][0], self.theta[2][1], self.theta[2][2]],
        ];
        if !mat3::is_finite(&j) || mat3::conditioning(&j) < self.p.min_conditioning {
            return None;
        }
        let inv = mat3::inverse(&j)?;
        let c = [self.theta[0][3], self.theta[1][3], self.theta[2][3]];
        let e = [
            -(inv[0][0] * c[0] + inv[0][1] * c[1] + inv[0][2] * c[2]),
            -(inv[1][0] * c[0] + inv[1][1] * c[1] + inv[1][2] * c[2]),
            -(inv[2][0] * c[0] + inv[2][1] * c[1] + inv[2][2] * c[2]),
        ];
        is_finite(e).then_some(e)
    }

    /// The drift e = v_dr − v_true the features reveal, m/s (None: J not identified yet).
    pub fn estimate(&self) -> Option<V3> {
        self.estimate
    }

    /// |e|, m/s (0 when not estimated).
    pub fn speed(&self) -> f64 {
        self.estimate.map_or(0.0, norm)
    }
}

#[cfg(test)]
mod tests;

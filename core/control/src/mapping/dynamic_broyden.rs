//! `dynamic-broyden`: the image Jacobian and the object-motion term estimated together by
//! recursive least squares with exponential forgetting, after Piepmeier, McMurray & Lipkin,
//! "Uncalibrated dynamic visual servoing", IEEE Trans. Robotics and Automation 20(1), 2004.
//!
//! Their model of the feature change between two frames separates the hand's share from the
//! target's: Δs ≈ J Δq + (∂s/∂t) Δt. With a target that moves, static Broyden attributes the
//! whole Δs to Δq and corrupts Ĵ; the dynamic update subtracts the target term. Piepmeier et
//! al. measure ∂s/∂t from the target's own image in a fixed camera; an eye-in-hand camera sees
//! only the relative motion, so here ∂s/∂t is a fourth column b of the estimate, identified
//! together with J (a choice of this implementation, stated in `docs/method.md`):
//!
//! ```text
//! Θ = [Ĵ | b̂] (3×4),  φ = [Δq; Δt] (4),  y = Δs − Θ φ,
//! k = P φ / (λ + φᵀ P φ),  Θ ← Θ + y kᵀ,  P ← (P − k φᵀ P) / λ,
//! ```
//!
//! λ ∈ (0, 1] the forgetting factor (Piepmeier et al.'s eq. for the RLS Jacobian update with
//! the Δt term). Guards: the covariance is not inflated (λ = 1 for that step) while trace(P) is
//! above `max_covariance` (covariance wind-up when the motion does not excite every direction,
//! e.g. hand and object moving together); an update whose Ĵ part falls below
//! `min_conditioning` times the initial estimate's conditioning is refused (the guard of
//! [`GuardedInverse`], shared with `broyden`); the initial Ĵ comes from the exploratory motion,
//! b̂ = 0, P = `initial_covariance`·I.
//!
//! The mapping is a = Ĵ⁻¹ A'. The generator's A' is formed against the measured V, which
//! already contains the object's share b, so b is not fed forward a second time.

use super::explore::{Explore, ExploreParams, ExploreStep};
use super::mat3::{GuardedInverse, Mat3};
use crate::mapping::Observation;
use handeye_contract::vec3::{sub, V3};

/// RLS parameters (validated by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsParams {
    /// Forgetting factor λ ∈ (0, 1] per frame.
    pub forgetting: f64,
    /// Initial covariance P = p0·I.
    pub initial_covariance: f64,
    /// trace(P) above which the covariance is no longer inflated.
    pub max_covariance: f64,
    /// Smallest conditioning of Ĵ accepted after an update, as a fraction of the initial
    /// estimate's.
    pub min_conditioning: f64,
    /// The initial exploratory motion.
    pub explore: ExploreParams,
}

impl Default for RlsParams {
    fn default() -> Self {
        Self {
            forgetting: 0.98,
            initial_covariance: 1e4,
            max_covariance: 1e6,
            min_conditioning: 0.5,
            explore: ExploreParams::default(),
        }
    }
}

type M34 = [[f64; 4]; 3];
type M44 = [[f64; 4]; 4];

/// The estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicBroyden {
    p: RlsParams,
    explore: Option<Explore>,
    theta: M34,
    cov: M44,
    /// Ĵ⁻¹ and the conditioning guard.
    inv: GuardedInverse,
    prev: Option<(u64, V3, V3)>,
    updates: u64,
    refused: u64,
}

fn jac(theta: &M34) -> Mat3 {
    [
        [theta[0][0], theta[0][1], theta[0][2]],
        [theta[1][0], theta[1][1], theta[1][2]],
        [theta[2][0], theta[2][1], theta[2][2]],
    ]
}

impl DynamicBroyden {
    /// An estimator that explores first.
    pub fn new(p: RlsParams) -> Self {
        let mut cov = [[0.0; 4]; 4];
        for (i, row) in cov.iter_mut().enumerate() {
            row[i] = p.initial_covariance;
        }
        Self {
            explore: Some(Explore::new(p.explore)),
            p,
            theta: [[0.0; 4]; 3],
            cov,
            inv: GuardedInverse::UNSET,
            prev: None,
            updates: 0,
            refused: 0,
        }
    }

    /// An estimator starting from a known Ĵ (no exploration); None if Ĵ is not invertible.
    pub fn with_jacobian(p: RlsParams, j: Mat3) -> Option<Self> {
        let mut d = Self::new(p);
        d.explore = None;
        d.set_jacobian(j).then_some(d)
    }

    fn set_jacobian(&mut self, j: Mat3) -> bool {
        let ok = self.inv.start(&j, self.p.min_conditioning);
        if ok {
            for r in 0..3 {
                self.theta[r][..3].copy_from_slice(&j[r]);
            }
        }
        ok
    }

    /// The current Ĵ.
    pub fn jacobian(&self) -> Mat3 {
        jac(&self.theta)
    }

    /// The current object-motion term b̂ = ∂s/∂t, 1/s.
    pub fn target_term(&self) -> V3 {
        [self.theta[0][3], self.theta[1][3], self.theta[2][3]]
    }

    /// True while the exploratory motion runs.
    pub fn exploring(&self) -> bool {
        self.explore.is_some()
    }

    /// Updates applied and refused so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.updates, self.refused)
    }

    /// Sees a frame: explores, or runs one RLS step. Returns the exploration command, if any.
    pub fn observe(&mut self, o: &Observation) -> Option<V3> {
        if let Some(e) = self.explore.as_mut() {
            match e.step(o) {
                ExploreStep::Command(a) => return Some(a),
                ExploreStep::Done(j) => {
                    self.explore = None;
                    if !self.set_jacobian(j) {
                        self.explore = Some(Explore::new(self.p.explore));
                        return Some([0.0; 3]);
                    }
                    self.prev = Some((o.time_ns, o.s, o.hand_pos));
                    return None;
                }
            }
        }
        if let (Some((pt, ps, pq)), false) = (self.prev, o.first) {
            let dq = sub(o.hand_pos, pq);
            let dt = o.time_ns.saturating_sub(pt) as f64 * 1e-9;
            if dt > 0.0 {
                self.update(sub(o.s, ps), [dq[0], dq[1], dq[2], dt]);
            }
        }
        self.prev = Some((o.time_ns, o.s, o.hand_pos));
        None
    }

    fn update(&mut self, ds: V3, phi: [f64; 4]) {
        let p = &self.cov;
        let mut pphi = [0.0; 4];
        for i in 0..4 {
            pphi[i] = (0..4).map(|j| p[i][j] * phi[j]).sum();
        }
        let trace: f64 = (0..4).map(|i| p[i][i]).sum();
        let lambda = if trace > self.p.max_covariance {
            1.0
        } else {
            self.p.forgetting
        };
        let denom = lambda + (0..4).map(|i| phi[i] * pphi[i]).sum::<f64>();
        if denom.is_nan() || denom <= 0.0 || !denom.is_finite() {
            self.refused += 1;
            return;
        }
        let k = pphi.map(|x| x / denom);
        let mut theta = self.theta;
        for r in 0..3 {
            let pred: f64 = (0..4).map(|c| self.theta[r][c] * phi[c]).sum();
            let y = ds[r] - pred;
            for c in 0..4 {
                theta[r][c] += y * k[c];
            }
        }
        // The b̂ column must stay finite too; Ĵ itself is checked by the guard.
        if theta.iter().flatten().all(|x| x.is_finite()) && self.inv.accept(&jac(&theta)) {
            self.theta = theta;
            self.updates += 1;
        } else {
            self.refused += 1;
            return;
        }
        // P ← (P − k (Pφ)ᵀ) / λ   (P symmetric, so φᵀP = (Pφ)ᵀ).
        let mut np = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                np[i][j] = (p[i][j] - k[i] * pphi[j]) / lambda;
            }
        }
        // Keep it symmetric against rounding.
        for i in 0..4 {
            for j in 0..i {
                let m = 0.5 * (np[i][j] + np[j][i]);
                np[i][j] = m;
                np[j][i] = m;
            }
        }
        self.cov = np;
    }

    /// a = Ĵ⁻¹ A'.
    pub fn map(&self, planned: V3) -> V3 {
        self.inv.solve(planned)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::mat3;
    use handeye_contract::vec3::{add, norm, scale};

    fn obs(k: u64, s: V3, q: V3) -> Observation {
        Observation {
            time_ns: k * 10_000_000,
            s,
            v: [0.0; 3],
            first: false,
            hand_pos: q,
            hand_vel: [0.0; 3],
            error: [0.0; 3],
            ..Default::default()
        }
    }

    #[test]
    fn separates_the_jacobian_from_the_target_motion() {
        let j = [[-1.0, 0.2, 0.3], [0.1, -0.9, 0.4], [0.02, 0.05, -0.1]];
        let b_true = [0.01, -0.02, 0.003];
        let start = [[-0.8, 0.0, 0.0], [0.0, -0.8, 0.0], [0.0, 0.0, -0.2]];
        // The start is better conditioned than the truth: allow the estimate to get worse.
        let p = RlsParams {
            min_conditioning: 0.05,
            ..Default::default()
        };
        let mut d = DynamicBroyden::with_jacobian(p, start).unwrap();
        let (mut q, mut s) = ([0.0; 3], [0.0, 0.0, 0.1]);
        for k in 0..2000u64 {
            let t = k as f64 * 0.01;
            let dq = [
                1e-3 * (t * 3.1).sin(),
                1e-3 * (t * 1.7).cos(),
                1e-3 * (t * 4.3).sin(),
            ];
            q = add(q, dq);
            s = add(add(s, mat3::mul_vec(&j, dq)), scale(b_true, 0.01));
            d.observe(&obs(k, s, q));
        }
        let e = mat3::frobenius(&mat3::add_scaled(&d.jacobian(), &j, -1.0));
        assert!(e < 1e-6, "Jacobian error {e}: {:?}", d.jacobian());
        assert!(
            norm(sub(d.target_term(), b_true)) < 1e-6,
            "{:?}",
            d.target_term()
        );
        assert!(d.cov.iter().flatten().all(|x| x.is_finite()));
    }

    #[test]
    fn hand_and_object_moving_together_do_not_corrupt_the_jacobian() {
        // Perfect tracking of an object at constant velocity: Δs = 0, Δq = v Δt. The truth
        // satisfies J v + b = 0; static Broyden would collapse Ĵ along v instead.
        let j = [[-1.0, 0.2, 0.3], [0.1, -0.9, 0.4], [0.02, 0.05, -0.1]];
        let mut d = DynamicBroyden::with_jacobian(RlsParams::default(), j).unwrap();
        let v = [0.02, -0.01, 0.015];
        let mut q = [0.0; 3];
        for k in 0..3000u64 {
            q = add(q, scale(v, 0.01));
            d.observe(&obs(k, [0.0, 0.0, 0.1], q));
        }
        let jv = mat3::mul_vec(&d.jacobian(), v);
        let r = norm(add(jv, d.target_term()));
        assert!(
            r < 1e-4 * norm(jv),
            "J v + b = {r}; {:?} {:?} {:?}",
            d.jacobian(),
            d.target_term(),
            d.counts()
        );
        assert!(mat3::conditioning(&d.jacobian()) > 0.5 * mat3::conditioning(&j));
        let trace: f64 = (0..4).map(|i| d.cov[i][i]).sum();
        assert!(trace.is_finite() && trace < 1e7, "wind-up bounded: {trace}");
    }
}

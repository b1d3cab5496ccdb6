//! `p-ibvs`: plain proportional image-based visual servoing with the **calibrated** (oracle)
//! Jacobian and no PI, the textbook law of Hutchinson, Hager & Corke 1996 (the paper's
//! ref. [1]; also Chaumette & Hutchinson 2006): the hand velocity that would make the error
//! decay exponentially,
//!
//! ```text
//! v* = J⁻¹ (−λ e),
//! ```
//!
//! tracked on this acceleration-commanded arm by a velocity loop on the dead-reckoned hand
//! velocity v̂: a = (v* − v̂) / τ. It bypasses the velocity generator (no regimes, no PI, no
//! measured feature velocity). With λ = 5 /s and τ = 0.05 s (the defaults) the static-target
//! loop has the same poles as the generator's PI regime (A' = −100 e − 20 V), so the two differ
//! only on moving targets: for an object moving at v_o, P-IBVS settles where v* = v_o, i.e.
//! with the lag e ≈ −J v_o / λ that the paper's PI removes.

use super::oracle::Oracle;
use crate::mapping::Observation;
use handeye_contract::vec3::{scale, sub, V3};

/// P-IBVS parameters (validated by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PIbvsParams {
    /// λ, 1/s.
    pub gain: f64,
    /// τ, s.
    pub velocity_time_s: f64,
}

impl Default for PIbvsParams {
    fn default() -> Self {
        Self {
            gain: 5.0,
            velocity_time_s: 0.05,
        }
    }
}

/// The law.
#[derive(Debug, Clone, PartialEq)]
pub struct PIbvs {
    /// The calibrated interaction model.
    pub oracle: Oracle,
    p: PIbvsParams,
}

impl PIbvs {
    /// P-IBVS with a calibrated model.
    pub fn new(oracle: Oracle, p: PIbvsParams) -> Self {
        Self { oracle, p }
    }

    /// The command for a frame: a = (J⁻¹(−λ e) − v̂) / τ (NaN where J is singular).
    pub fn command(&self, o: &Observation) -> V3 {
        let v_star = self.oracle.hand_velocity(o.s, scale(o.error, -self.p.gain));
        scale(sub(v_star, o.hand_vel), 1.0 / self.p.velocity_time_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{mount_rotation, StickView};
    use handeye_contract::vec3::{add, norm};

    #[test]
    fn lags_a_moving_object_by_its_feature_velocity_over_lambda() {
        // Closed loop on the true projection: object moving at constant velocity.
        let r = mount_rotation(30.0, 20.0, 0.0);
        let stick = crate::mapping::mat3::mul_vec(&r, [0.0, 0.1, 0.0]);
        let law = PIbvs::new(Oracle::new(r, stick), PIbvsParams::default());
        let p0 = crate::mapping::mat3::mul_vec(&r, [0.0, 0.0, 1.0]);
        let vo = [0.01, -0.01, 0.005];
        let target = [0.0, 0.0, 0.1];
        let (mut hand, mut vh) = ([0.0; 3], [0.0; 3]);
        let dt = 0.001;
        let mut e = [0.0; 3];
        for k in 0..20_000u64 {
            let t = k as f64 * dt;
            let p = add(p0, scale(vo, t));
            let s = StickView::project(&r, hand, p, add(p, stick)).feature();
            e = sub(s, target);
            let o = Observation {
                time_ns: k * 1_000_000,
                s,
                v: [0.0; 3],
                first: false,
                hand_pos: hand,
                hand_vel: vh,
                error: e,
                ..Default::default()
            };
            let a = law.command(&o);
            vh = add(vh, scale(a, dt));
            hand = add(hand, scale(vh, dt));
        }
        // Expected lag: |J v_o| / λ with |J| ≈ 1/depth ≈ 1.
        let lag = norm(e);
        assert!(lag > 1e-3 && lag < 4e-3, "steady lag {lag}");
    }
}

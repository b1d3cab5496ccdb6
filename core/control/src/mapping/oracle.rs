//! `jacobian-oracle`: **calibrated** IBVS, the yardstick. It knows what the method does not: the
//! plant's real mount rotation R, the stick length L and direction u (read from the plant's own
//! config file, `mapping.oracle_plant`). It computes the true interaction relation and inverts
//! it exactly; it is not the paper's method.
//!
//! With p the stick's feature point in camera coordinates (X, Y, Z) and the other end q = p + w,
//! w = L·Rᵀu (constant: the object only translates), the features are x = X/Z, y = Y/Z and
//! z = |π(q) − π(p)|. From s alone the depth follows in closed form:
//!
//! π(q) − π(p) = ((w_x − x w_z), (w_y − y w_z)) / (Z + w_z), so Z = n/z − w_z with
//! n = |(w_x − x w_z, w_y − y w_z)|.
//!
//! Differentiating twice along the motion, s̈ = M(p)·p̈ + h(p, ṗ), where M (3×3) is the feature
//! Jacobian w.r.t. the camera-frame point and h the velocity-dependent (Coriolis-like) term
//! (paper eq. 1's Δ·_co). The hand only translates, so p̈ = Rᵀ(a_object − a_hand), and with
//! a_object = 0 (the paper's assumption for the mapping) the feature Jacobian w.r.t. the hand
//! translation is J = −M·Rᵀ. Given the planned feature acceleration A' the oracle commands
//!
//! ```text
//! a = J⁻¹ (A' − h(s, V)),   with ṗ = M⁻¹ V.
//! ```
//!
//! The camera offset does not enter: a translating camera sees only the relative position.

use super::mat3::{self, Mat3};
use handeye_contract::vec3::{self, V3};

/// The calibrated interaction model of one plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Oracle {
    /// Mount rotation R (camera → base).
    r: Mat3,
    /// Stick vector from the feature point to the other end, camera frame, m.
    w: V3,
}

/// Projection of a camera-frame point and its Jacobian rows.
fn proj(p: V3) -> ([f64; 2], [[f64; 3]; 2]) {
    let iz = 1.0 / p[2];
    let (x, y) = (p[0] * iz, p[1] * iz);
    ([x, y], [[iz, 0.0, -x * iz], [0.0, iz, -y * iz]])
}

fn row_dot(r: &[f64; 3], v: V3) -> f64 {
    r[0] * v[0] + r[1] * v[1] + r[2] * v[2]
}

impl Oracle {
    /// The oracle of a mount `r` and a stick of base-frame vector `stick` (direction × length).
    pub fn new(r: Mat3, stick: V3) -> Self {
        Self {
            r,
            w: mat3::mul_t_vec(&r, stick),
        }
    }

    /// The feature point in camera coordinates recovered from s = (x, y, z), or None when the
    /// depth is not positive or z is not.
    pub fn point(&self, s: V3) -> Option<V3> {
        let [x, y, z] = s;
        let w = self.w;
        let n = (w[0] - x * w[2]).hypot(w[1] - y * w[2]);
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let depth = n / z - w[2];
        (depth > 0.0 && depth + w[2] > 0.0 && depth.is_finite()).then_some([
            x * depth,
            y * depth,
            depth,
        ])
    }

    /// M(p) and h(p, ṗ): s̈ = M·p̈ + h. Also ṡ = M·ṗ.
    pub fn interaction(&self, p: V3, pdot: V3) -> (Mat3, V3) {
        let q = vec3::add(p, self.w);
        let (pp, jp) = proj(p);
        let (pq, jq) = proj(q);
        let d = [pq[0] - pp[0], pq[1] - pp[1]];
        let dn = d[0].hypot(d[1]);
        let u = [d[0] / dn, d[1] / dn];
        let mut zrow = [0.0; 3];
        for c in 0..3 {
            zrow[c] = u[0] * (jq[0][c] - jp[0][c]) + u[1] * (jq[1][c] - jp[1][c]);
        }
        let m = [jp[0], jp[1], zrow];
        // Velocity terms: π̈ = J_π·P̈ − 2 (Ż/Z)·π̇ for a point P.
        let vp = [row_dot(&jp[0], pdot), row_dot(&jp[1], pdot)];
        let vq = [row_dot(&jq[0], pdot), row_dot(&jq[1], pdot)];
        let kp = -2.0 * pdot[2] / p[2];
        let kq = -2.0 * pdot[2] / q[2];
        let hp = [kp * vp[0], kp * vp[1]];
        let hq = [kq * vq[0], kq * vq[1]];
        let dd = [vq[0] - vp[0], vq[1] - vp[1]];
        let ddh = [hq[0] - hp[0], hq[1] - hp[1]];
        let d_dd = d[0] * dd[0] + d[1] * dd[1];
        let hz = (dd[0] * dd[0] + dd[1] * dd[1] + d[0] * ddh[0] + d[1] * ddh[1]) / dn
            - d_dd * d_dd / (dn * dn * dn);
        (m, [hp[0], hp[1], hz])
    }

    /// The feature Jacobian w.r.t. the hand translation at s (ṡ = J·v_hand for a static
    /// object), or None where it is not defined.
    pub fn hand_jacobian(&self, s: V3) -> Option<Mat3> {
        let p = self.point(s)?;
        let (m, _) = self.interaction(p, [0.0; 3]);
        Some(mat3::scale(&mat_mul_rt(&m, &self.r), -1.0))
    }

    /// The hand acceleration a = J⁻¹ (A' − h(s, V)) that gives the feature acceleration
    /// `planned` at feature s moving at V (static object). NaN where the relation is singular
    /// (the controller then rests and counts a fault).
    pub fn accel(&self, s: V3, v: V3, planned: V3) -> V3 {
        let nan = [f64::NAN; 3];
        let Some(p) = self.point(s) else { return nan };
        let (m, _) = self.interaction(p, [0.0; 3]);
        let Some(mi) = mat3::inverse(&m) else {
            return nan;
        };
        let pdot = mat3::mul_vec(&mi, v);
        let (_, h) = self.interaction(p, pdot);
        // p̈ = M⁻¹ (A' − h) = −Rᵀ a  ⇒  a = −R M⁻¹ (A' − h).
        let pdd = mat3::mul_vec(&mi, vec3::sub(planned, h));
        vec3::scale(mat3::mul_vec(&self.r, pdd), -1.0)
    }

    /// The hand velocity that produces the feature velocity `v` (static object): J⁻¹ v.
    pub fn hand_velocity(&self, s: V3, v: V3) -> V3 {
        let nan = [f64::NAN; 3];
        let Some(p) = self.point(s) else { return nan };
        let (m, _) = self.interaction(p, [0.0; 3]);
        let Some(mi) = mat3::inverse(&m) else {
            return nan;
        };
        vec3::scale(mat3::mul_vec(&self.r, mat3::mul_vec(&mi, v)), -1.0)
    }
}

/// A·Rᵀ.
fn mat_mul_rt(a: &Mat3, r: &Mat3) -> Mat3 {
    mat3::mat_mul(a, &mat3::transpose(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{mount_rotation, StickView};

    /// The paper's mount, and a stick that is not along any camera axis.
    fn setup() -> (Mat3, V3, V3) {
        let r = mount_rotation(30.0, 20.0, 0.0);
        let stick = vec3::scale([0.2, 0.9, 0.4], 0.1 / vec3::norm([0.2, 0.9, 0.4]));
        // Object 1 m ahead and a little off-axis.
        let p = vec3::add(mat3::mul_vec(&r, [0.05, -0.03, 1.1]), [0.0; 3]);
        (r, stick, p)
    }

    fn features(r: &Mat3, stick: V3, hand: V3, p: V3) -> V3 {
        StickView::project(r, hand, p, vec3::add(p, stick)).feature()
    }

    #[test]
    fn recovers_the_camera_frame_point() {
        let (r, stick, p) = setup();
        let o = Oracle::new(r, stick);
        let hand = [0.02, -0.01, 0.03];
        let s = features(&r, stick, hand, p);
        let pc = o.point(s).unwrap();
        let want = mat3::mul_t_vec(&r, vec3::sub(p, hand));
        assert!(vec3::norm(vec3::sub(pc, want)) < 1e-12, "{pc:?} {want:?}");
    }

    #[test]
    fn hand_jacobian_matches_finite_differences_of_the_projection() {
        let (r, stick, p) = setup();
        let o = Oracle::new(r, stick);
        let hand = [0.01, 0.02, -0.02];
        let s = features(&r, stick, hand, p);
        let j = o.hand_jacobian(s).unwrap();
        let h = 1e-6;
        for c in 0..3 {
            let mut hp = hand;
            let mut hm = hand;
            hp[c] += h;
            hm[c] -= h;
            let fd = vec3::scale(
                vec3::sub(features(&r, stick, hp, p), features(&r, stick, hm, p)),
                0.5 / h,
            );
            for row in 0..3 {
                assert!(
                    (j[row][c] - fd[row]).abs() < 1e-7,
                    "J[{row}][{c}] = {} vs {}",
                    j[row][c],
                    fd[row]
                );
            }
        }
    }

    #[test]
    fn velocity_term_matches_the_second_difference_of_a_uniform_motion() {
        // Hand moving at constant velocity, static object: s̈ = h(s, V) exactly.
        let (r, stick, p) = setup();
        let o = Oracle::new(r, stick);
        let (h0, vh) = ([0.0, 0.01, 0.0], [0.12, -0.08, 0.15]);
        let at = |t: f64| features(&r, stick, vec3::add(h0, vec3::scale(vh, t)), p);
        let dt = 1e-4;
        let (sm, s0, sp) = (at(-dt), at(0.0), at(dt));
        let v = vec3::scale(vec3::sub(sp, sm), 0.5 / dt);
        let acc = vec3::scale(
            vec3::sub(vec3::add(sp, sm), vec3::scale(s0, 2.0)),
            1.0 / (dt * dt),
        );
        let pc = o.point(s0).unwrap();
        let (m, _) = o.interaction(pc, [0.0; 3]);
        let pdot = mat3::mul_vec(&mat3::inverse(&m).unwrap(), v);
        // ṗ = −Rᵀ v_hand.
        let want_pdot = vec3::scale(mat3::mul_t_vec(&r, vh), -1.0);
        assert!(vec3::norm(vec3::sub(pdot, want_pdot)) < 1e-6, "{pdot:?}");
        let (_, h) = o.interaction(pc, pdot);
        for i in 0..3 {
            assert!(
                (h[i] - acc[i]).abs() < 1e-5 * (1.0 + acc[i].abs()),
                "h {h:?} vs {acc:?}"
            );
        }
        assert!(
            vec3::norm(h) > 1e-3,
            "the test exercises a non-zero term: {h:?}"
        );
    }

    #[test]
    fn commanded_acceleration_produces_the_planned_feature_acceleration() {
        let (r, stick, p) = setup();
        let o = Oracle::new(r, stick);
        let (h0, vh) = ([0.01, 0.0, -0.01], [0.05, 0.1, -0.07]);
        let s0 = features(&r, stick, h0, p);
        let j = o.hand_jacobian(s0).unwrap();
        let v = mat3::mul_vec(&j, vh);
        let planned = [0.3, -0.2, 0.05];
        let a = o.accel(s0, v, planned);
        let at = |t: f64| {
            let hand = vec3::add(
                h0,
                vec3::add(vec3::scale(vh, t), vec3::scale(a, 0.5 * t * t)),
            );
            features(&r, stick, hand, p)
        };
        let dt = 1e-4;
        let acc = vec3::scale(
            vec3::sub(vec3::add(at(dt), at(-dt)), vec3::scale(at(0.0), 2.0)),
            1.0 / (dt * dt),
        );
        for i in 0..3 {
            assert!((acc[i] - planned[i]).abs() < 1e-4, "{acc:?} vs {planned:?}");
        }
        // At rest a zero plan is a zero command: no bias.
        assert!(vec3::norm(o.accel(s0, [0.0; 3], [0.0; 3])) < 1e-15);
        // Hand velocity inverse.
        let back = o.hand_velocity(s0, v);
        assert!(vec3::norm(vec3::sub(back, vh)) < 1e-12);
    }

    #[test]
    fn undefined_features_give_nan() {
        let (r, stick, _) = setup();
        let o = Oracle::new(r, stick);
        assert!(o.point([0.0, 0.0, -0.1]).is_none());
        assert!(o
            .accel([0.0, 0.0, 0.0], [0.0; 3], [0.0; 3])
            .iter()
            .all(|x| x.is_nan()));
    }
}

//! `broyden`: the image Jacobian estimated online by Broyden's rank-1 update (Broyden 1965;
//! for visual servoing Hosoda & Asada 1994, Jägersand, Fuentes & Nelson 1997), from the feature
//! change Δs between two frames and the hand displacement Δq over the same capture interval,
//! which the daemon knows by dead reckoning of its own commands:
//!
//! ```text
//! Ĵ ← Ĵ + α · (Δs − Ĵ Δq) Δqᵀ / (Δqᵀ Δq).
//! ```
//!
//! Guards: no update when |Δq| is below `min_motion` (the quotient would amplify noise); the
//! step α ∈ (0, 1] and the change ‖ΔĴ‖_F ≤ ½‖Ĵ‖_F bound each update; an update whose result has
//! a conditioning |det Ĵ| / (‖Ĵ‖_F/√3)³ below `min_conditioning` times that of the initial
//! estimate is refused ([`mat3::GuardedInverse`], shared with `dynamic-broyden`), so Ĵ stays
//! invertible and never much worse conditioned than the exploration found it. The initial Ĵ
//! comes from the exploratory motion of [`super::explore`], run once when tracking first starts
//! (no calibration and no config matrix needed).
//!
//! The mapping is a = Ĵ⁻¹ A': the velocity-dependent term h and the object's motion are not
//! modelled. This is the static Broyden estimator: a moving object's share of Δs is attributed
//! to the hand (the reason for `dynamic-broyden`).

use super::explore::{Explore, ExploreParams, ExploreStep};
use super::mat3::{self, GuardedInverse, Mat3};
use crate::mapping::Observation;
use handeye_contract::vec3::{norm, sub, V3};

/// Broyden parameters (validated by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroydenParams {
    /// Step α ∈ (0, 1].
    pub step: f64,
    /// Smallest hand displacement between frames that updates Ĵ, m.
    pub min_motion_m: f64,
    /// Smallest conditioning of Ĵ accepted after an update, as a fraction of the initial
    /// estimate's.
    pub min_conditioning: f64,
    /// The initial exploratory motion.
    pub explore: ExploreParams,
}

impl Default for BroydenParams {
    fn default() -> Self {
        Self {
            step: 0.1,
            min_motion_m: 1e-5,
            min_conditioning: 0.5,
            explore: ExploreParams::default(),
        }
    }
}

/// The estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Broyden {
    p: BroydenParams,
    explore: Option<Explore>,
    j: Mat3,
    /// Ĵ⁻¹ and the conditioning guard.
    inv: GuardedInverse,
    prev: Option<(V3, V3)>,
    updates: u64,
    refused: u64,
}

impl Broyden {
    /// An estimator that explores first.
    pub fn new(p: BroydenParams) -> Self {
        Self {
            explore: Some(Explore::new(p.explore)),
            p,
            j: mat3::IDENTITY,
            inv: GuardedInverse::UNSET,
            prev: None,
            updates: 0,
            refused: 0,
        }
    }

    /// An estimator starting from a known Ĵ (no exploration); None if Ĵ is not invertible.
    pub fn with_jacobian(p: BroydenParams, j: Mat3) -> Option<Self> {
        let mut b = Self::new(p);
        b.explore = None;
        b.init(j).then_some(b)
    }

    fn init(&mut self, j: Mat3) -> bool {
        let ok = self.inv.start(&j, self.p.min_conditioning);
        if ok {
            self.j = j;
        }
        ok
    }

    fn set(&mut self, j: Mat3) -> bool {
        let ok = self.inv.accept(&j);
        if ok {
            self.j = j;
        }
        ok
    }

    /// The current estimate Ĵ.
    pub fn jacobian(&self) -> Mat3 {
        self.j
    }

    /// True while the exploratory motion runs.
    pub fn exploring(&self) -> bool {
        self.explore.is_some()
    }

    /// Updates applied and refused so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.updates, self.refused)
    }

    /// Sees a frame: explores, or updates Ĵ. Returns the exploration command, if exploring.
    pub fn observe(&mut self, o: &Observation) -> Option<V3> {
        if let Some(e) = self.explore.as_mut() {
            match e.step(o) {
                ExploreStep::Command(a) => return Some(a),
                ExploreStep::Done(j) => {
                    self.explore = None;
                    if !self.init(j) {
                        self.explore = Some(Explore::new(self.p.explore));
                        return Some([0.0; 3]);
                    }
                    self.prev = Some((o.s, o.hand_pos));
                    return None;
                }
            }
        }
        if let (Some((ps, pq)), false) = (self.prev, o.first) {
            let ds = sub(o.s, ps);
            let dq = sub(o.hand_pos, pq);
            let n = norm(dq);
            if n >= self.p.min_motion_m {
                let y = sub(ds, mat3::mul_vec(&self.j, dq));
                let mut dj = mat3::scale(&mat3::outer(y, dq), self.p.step / (n * n));
                let (fd, fj) = (mat3::frobenius(&dj), mat3::frobenius(&self.j));
                if fd > 0.5 * fj {
                    dj = mat3::scale(&dj, 0.5 * fj / fd);
                }
                if self.set(mat3::add_scaled(&self.j, &dj, 1.0)) {
                    self.updates += 1;
                } else {
                    self.refused += 1;
                }
            }
        }
        self.prev = Some((o.s, o.hand_pos));
        None
    }

    /// a = Ĵ⁻¹ A'.
    pub fn map(&self, planned: V3) -> V3 {
        self.inv.solve(planned)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::vec3::{add, scale};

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
    fn converges_to_a_constant_jacobian_under_rich_motion() {
        let j = [[-1.0, 0.2, 0.3], [0.1, -0.9, 0.4], [0.02, 0.05, -0.1]];
        // The start is better conditioned than the truth: allow the estimate to get worse.
        let p = BroydenParams {
            step: 1.0,
            min_conditioning: 0.05,
            ..Default::default()
        };
        let start = [[-0.8, 0.0, 0.0], [0.0, -0.8, 0.0], [0.0, 0.0, -0.2]];
        let mut b = Broyden::with_jacobian(p, start).unwrap();
        let (mut q, mut s) = ([0.0; 3], [0.0, 0.0, 0.1]);
        for k in 0..600u64 {
            // Directions that change from frame to frame (rank-1 updates need them).
            let t = k as f64;
            let dq = [
                1e-3 * (t * 1.3).sin(),
                1e-3 * (t * 2.1).cos(),
                1e-3 * (t * 0.7 + 1.0).sin(),
            ];
            q = add(q, dq);
            s = add(s, mat3::mul_vec(&j, dq));
            b.observe(&obs(k, s, q));
        }
        let e = mat3::frobenius(&mat3::add_scaled(&b.jacobian(), &j, -1.0));
        assert!(e < 1e-6, "estimate error {e}: {:?}", b.jacobian());
        let a = b.map([0.1, 0.2, 0.3]);
        let back = mat3::mul_vec(&j, a);
        assert!(norm(sub(back, [0.1, 0.2, 0.3])) < 1e-5);
    }

    #[test]
    fn tiny_motions_do_not_update_and_singular_updates_are_refused() {
        let j0 = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -0.1]];
        let mut b = Broyden::with_jacobian(BroydenParams::default(), j0).unwrap();
        b.observe(&obs(0, [0.0; 3], [0.0; 3]));
        b.observe(&obs(1, [0.5, 0.0, 0.0], [1e-7, 0.0, 0.0]));
        assert_eq!(b.jacobian(), j0, "motion below min_motion_m");
        // An object moving with the hand: Δs = 0 while Δq ≠ 0 drives Ĵ toward singular along
        // the motion; the conditioning guard stops it.
        let p = BroydenParams {
            step: 1.0,
            ..Default::default()
        };
        let mut b = Broyden::with_jacobian(p, j0).unwrap();
        let mut q = [0.0; 3];
        for k in 0..100 {
            q = add(q, scale([1.0, 0.0, 0.0], 1e-3));
            b.observe(&obs(k, [0.0; 3], q));
        }
        assert!(mat3::conditioning(&b.jacobian()) >= 0.5 * mat3::conditioning(&j0));
        assert!(b.counts().1 > 0, "refused updates counted");
    }

    #[test]
    fn explores_before_tracking() {
        let mut b = Broyden::new(BroydenParams::default());
        assert!(b.exploring());
        assert!(b.observe(&obs(0, [0.0, 0.0, 0.1], [0.0; 3])).is_some());
    }
}

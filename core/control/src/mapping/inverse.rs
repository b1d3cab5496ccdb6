//! The seam between the controller and its mappings: [`InverseMapping`] turns a planned feature
//! acceleration into a hand acceleration, and [`Observation`] is what a mapping that learns
//! online sees at each tracked frame. Every controller of [`super::Mapping`] implements it.

use crate::network::Mlp;
use handeye_contract::vec3::V3;

/// Maps (s, V, ΔV') to a hand acceleration ΔT_h' (eq. 5). The network is one implementation;
/// calibrated and estimated Jacobians are others.
pub trait InverseMapping {
    /// ΔT_h' = f(s, V, ΔV'). Must not allocate.
    fn map(&mut self, s: V3, v: V3, dv: V3) -> V3;

    /// Sees every new tracked frame before the generator plans (online estimators update
    /// here). `Some(a)` commands `a` for this frame instead of generator + [`Self::map`]
    /// (an exploratory motion, or a law that bypasses the generator). Must not allocate.
    fn observe(&mut self, _o: &Observation) -> Option<V3> {
        None
    }

    /// True when the mapping can have a learned output bias that `mapping.cancel_bias`
    /// should remove (the network); a Jacobian law maps a zero plan at rest to zero anyway.
    fn has_bias(&self) -> bool {
        true
    }

    /// True when the controller may feed the estimated disturbance forward
    /// (`estimator.feedforward`). A mapping that identifies the Jacobian online from the hand's
    /// motion and the feature change says false: with the feed-forward the hand cancels the
    /// object's motion, the feature barely changes while the hand moves, and the estimate is
    /// driven toward zero (`docs/method.md` §3).
    fn feedforward(&self) -> bool {
        true
    }

    /// True for a mapping that changes while it tracks and may learn the object's motion as
    /// its own (Broyden, the adaptive network's first-difference model): the loop then keeps
    /// its configured gains (no speed-up), since what it learns may be wrong. The adaptive
    /// network's second-difference identification (the default) says false.
    fn learns_online(&self) -> bool {
        false
    }

    /// The factor in (0, 1] that brings a planned feature acceleration `dv` at `s` into the
    /// range the mapping was trained on (a trained network's box of ΔV); 1 for a mapping valid
    /// everywhere.
    fn plan_scale(&self, _s: V3, _dv: V3) -> f64 {
        1.0
    }

    /// Which inputs of the last [`Self::map`] lay outside the range the mapping knows
    /// (`Status::extrapolating`); 0 for a mapping valid everywhere.
    fn outside(&self) -> u32 {
        0
    }

    /// The online correction's state, for a mapping that refines the network online
    /// (`network-adaptive`); None for every other.
    fn adaptation(&self) -> Option<super::adaptive::AdaptiveStatus> {
        None
    }

    /// Drops the online correction (back to the trained network); false when the mapping has
    /// none. Not called in the cycle's hot path, but allocation-free anyway.
    fn reset_adaptation(&mut self) -> bool {
        false
    }
}

/// What the controller knows at a new tracked frame, for [`InverseMapping::observe`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Observation {
    /// Capture time of the frame, ns.
    pub time_ns: u64,
    /// s(k).
    pub s: V3,
    /// V(k).
    pub v: V3,
    /// True when the previous frame is not usable (first frame with a velocity after a reset).
    pub first: bool,
    /// Dead-reckoned hand position at the capture time, m (relative to the daemon's start).
    pub hand_pos: V3,
    /// Dead-reckoned hand velocity now, m/s.
    pub hand_vel: V3,
    /// e = s(k) − s*.
    pub error: V3,
    /// The estimator's posterior standard deviation at this frame (largest axis), feature
    /// units.
    pub sigma: f64,
    /// The measurement noise the estimator uses, standard deviation per axis, feature units.
    pub noise: V3,
    /// True when frames were missing just before this one (a dropout): the change since the
    /// previous frame spans the gap.
    pub gap: bool,
}

impl InverseMapping for Mlp {
    #[inline]
    fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        self.evaluate(s, v, dv)
    }

    #[inline]
    fn outside(&self) -> u32 {
        Mlp::outside(self)
    }
}

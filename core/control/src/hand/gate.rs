//! The gate for the plant's [`HandState`]s (`docs/ipc.md` §3.8 `hand_reject`, §4.6): a state
//! that is non-finite, from the future, out of order, older than its freshness limit or faster
//! than the arm can move is rejected, with the reason. Pure arithmetic.

use handeye_contract::ipc::{hand_reject, hand_valid, HandState};
use handeye_contract::vec3::{is_finite, norm};

/// Why a hand state was not accepted; [`HandRejection::index`] is its slot in
/// `Status::hand_rejected_by_reason`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandRejection {
    /// A component of a field flagged valid is NaN or infinite.
    NonFinite,
    /// A time stamp of a valid field lies ahead of the clock beyond the tolerance.
    Future,
    /// `seq` or the velocity's time not after the previous accepted state's.
    OutOfOrder,
    /// Older on arrival than the freshness limit.
    Old,
    /// A speed beyond the arm's limit.
    OverLimit,
}

impl HandRejection {
    /// Every reason, in the order of the status counters.
    pub const ALL: [HandRejection; 5] = [
        HandRejection::NonFinite,
        HandRejection::Future,
        HandRejection::OutOfOrder,
        HandRejection::Old,
        HandRejection::OverLimit,
    ];

    /// Index into the per-reason counters ([`hand_reject`]).
    pub fn index(self) -> usize {
        match self {
            HandRejection::NonFinite => hand_reject::NON_FINITE,
            HandRejection::Future => hand_reject::FUTURE,
            HandRejection::OutOfOrder => hand_reject::OUT_OF_ORDER,
            HandRejection::Old => hand_reject::OLD,
            HandRejection::OverLimit => hand_reject::OVER_LIMIT,
        }
    }
}

/// The gate's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandGateParams {
    /// A state older than this on arrival is rejected, and an accepted one is fresh this long,
    /// ns.
    pub max_age_ns: u64,
    /// Largest plausible hand speed, m/s.
    pub max_speed: f64,
    /// Allowed clock skew into the future, ns.
    pub future_tolerance_ns: u64,
}

/// The sequence and time guard of the hand-state stream.
#[derive(Debug, Clone)]
pub struct HandGate {
    p: HandGateParams,
    last_seq: u64,
    last_time: u64,
    seen: bool,
}

/// The time a state is dated by: its velocity's when it has one, else its position's.
pub fn state_time(h: &HandState) -> u64 {
    if h.valid & hand_valid::VELOCITY != 0 {
        h.vel_time_ns
    } else {
        h.pos_time_ns
    }
}

impl HandGate {
    /// A gate that has seen nothing.
    pub fn new(p: HandGateParams) -> Self {
        Self {
            p,
            last_seq: 0,
            last_time: 0,
            seen: false,
        }
    }

    /// The bounds.
    pub fn params(&self) -> &HandGateParams {
        &self.p
    }

    /// Checks `h` at `now_ns` and, when it passes, takes it as the newest accepted state. A
    /// restarted plant (its `seq` from 1 again) is accepted once the previous stream is older
    /// than the freshness limit.
    pub fn admit(&mut self, h: &HandState, now_ns: u64) -> Result<(), HandRejection> {
        let mut r = self.check(h, now_ns);
        if r == Err(HandRejection::OutOfOrder)
            && h.seq <= self.last_seq
            && now_ns.saturating_sub(self.last_time) > self.p.max_age_ns
        {
            self.seen = false;
            r = self.check(h, now_ns);
        }
        if r.is_ok() {
            self.last_seq = h.seq;
            self.last_time = state_time(h);
            self.seen = true;
        }
        r
    }

    fn check(&self, h: &HandState, now_ns: u64) -> Result<(), HandRejection> {
        let has_vel = h.valid & hand_valid::VELOCITY != 0;
        let has_pos = h.valid & hand_valid::POSITION != 0;
        if (has_vel && !is_finite(h.vel)) || (has_pos && !is_finite(h.pos)) {
            return Err(HandRejection::NonFinite);
        }
        let ahead = now_ns.saturating_add(self.p.future_tolerance_ns);
        if (has_vel && h.vel_time_ns > ahead) || (has_pos && h.pos_time_ns > ahead) {
            return Err(HandRejection::Future);
        }
        let t = state_time(h);
        if self.seen && (h.seq <= self.last_seq || t <= self.last_time) {
            return Err(HandRejection::OutOfOrder);
        }
        if (has_vel || has_pos) && now_ns.saturating_sub(t) > self.p.max_age_ns {
            return Err(HandRejection::Old);
        }
        if has_vel && norm(h.vel) > self.p.max_speed {
            return Err(HandRejection::OverLimit);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn gate() -> HandGate {
        HandGate::new(HandGateParams {
            max_age_ns: 20 * MS,
            max_speed: 0.5,
            future_tolerance_ns: MS,
        })
    }

    fn state(seq: u64, t: u64, vel: [f64; 3]) -> HandState {
        HandState {
            seq,
            vel_time_ns: t,
            pos_time_ns: t,
            vel,
            pos: [0.1, 0.2, 0.3],
            valid: hand_valid::VELOCITY | hand_valid::POSITION,
            reserved: 0,
        }
    }

    #[test]
    fn each_bad_state_is_rejected_with_its_reason() {
        let mut g = gate();
        let now = 1000 * MS;
        assert_eq!(g.admit(&state(1, now - MS, [0.1, 0.0, 0.0]), now), Ok(()));
        let nan = state(2, now, [f64::NAN, 0.0, 0.0]);
        assert_eq!(g.admit(&nan, now), Err(HandRejection::NonFinite));
        let mut pos_inf = state(2, now, [0.0; 3]);
        pos_inf.pos[2] = f64::INFINITY;
        assert_eq!(g.admit(&pos_inf, now), Err(HandRejection::NonFinite));
        // A non-finite position that is not flagged valid is not looked at.
        pos_inf.valid = hand_valid::VELOCITY;
        assert_eq!(g.admit(&pos_inf, now), Ok(()));
        assert_eq!(
            g.admit(&state(3, now + 2 * MS, [0.0; 3]), now),
            Err(HandRejection::Future)
        );
        // Within the tolerance ahead is fine.
        assert_eq!(g.admit(&state(3, now + MS / 2, [0.0; 3]), now), Ok(()));
        assert_eq!(
            g.admit(&state(3, now + MS, [0.0; 3]), now + MS),
            Err(HandRejection::OutOfOrder),
            "the same seq again"
        );
        assert_eq!(
            g.admit(&state(4, now, [0.0; 3]), now + MS),
            Err(HandRejection::OutOfOrder),
            "a time not after the last accepted"
        );
        let later = now + 10 * MS;
        assert_eq!(
            g.admit(&state(5, later - 21 * MS, [0.0; 3]), later),
            Err(HandRejection::OutOfOrder),
            "older than the last accepted is out of order before it is old"
        );
        assert_eq!(
            g.admit(&state(5, later, [0.6, 0.0, 0.0]), later),
            Err(HandRejection::OverLimit)
        );
        assert_eq!(g.admit(&state(5, later, [0.0, 0.5, 0.0]), later), Ok(()));
        let mut g = gate();
        assert_eq!(
            g.admit(&state(1, now - 21 * MS, [0.0; 3]), now),
            Err(HandRejection::Old)
        );
    }

    #[test]
    fn a_restarted_plant_is_accepted_once_the_old_stream_is_stale() {
        let mut g = gate();
        let now = 1000 * MS;
        assert_eq!(g.admit(&state(500, now, [0.0; 3]), now), Ok(()));
        let t = now + 5 * MS;
        assert_eq!(
            g.admit(&state(1, t, [0.0; 3]), t),
            Err(HandRejection::OutOfOrder)
        );
        let t = now + 21 * MS;
        assert_eq!(g.admit(&state(2, t, [0.0; 3]), t), Ok(()));
    }

    #[test]
    fn indices_are_the_contract_s() {
        let idx: Vec<usize> = HandRejection::ALL.iter().map(|r| r.index()).collect();
        assert_eq!(idx, vec![0, 1, 2, 3, 4]);
        assert_eq!(
            hand_reject::NAMES[HandRejection::OverLimit.index()],
            "over-limit"
        );
    }
}

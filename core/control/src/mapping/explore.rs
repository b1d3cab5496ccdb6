//! The short exploratory motion that gives the Broyden estimators their initial Jacobian
//! (Sutanto, Sharma & Varma 1997, the paper's ref. [6]: "exploratory motion" to estimate the
//! image Jacobian without calibration).
//!
//! Along each hand axis in turn the hand is driven +a for T, −a for 2T, +a for T: it leaves
//! and comes back to rest where it started, having moved up to a·T² (1 cm with the defaults
//! a = 1 m/s², T = 0.1 s). Every frame pair gives (Δs, Δq), Δq the dead-reckoned hand
//! displacement over the same capture interval, and after the 12 T of the motion the Jacobian
//! is the least-squares fit J = (Σ Δs Δqᵀ)(Σ Δq Δqᵀ)⁻¹. A fit whose Σ Δq Δqᵀ is ill-conditioned
//! (the hand did not move, e.g. it was held at a limit) is discarded and the motion repeated.

use super::mat3::{self, Mat3};
use crate::mapping::Observation;
use handeye_contract::vec3::{sub, V3};

/// Exploration parameters (validated by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreParams {
    /// Acceleration magnitude a, m/s².
    pub accel: f64,
    /// Phase length T, s.
    pub step_s: f64,
}

impl Default for ExploreParams {
    fn default() -> Self {
        Self {
            accel: 1.0,
            step_s: 0.1,
        }
    }
}

/// What the exploration asks for after a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExploreStep {
    /// Command this hand acceleration until the next frame.
    Command(V3),
    /// Finished: the fitted Jacobian (ṡ = J·v_hand).
    Done(Mat3),
}

/// The exploration in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct Explore {
    p: ExploreParams,
    start_ns: Option<u64>,
    prev: Option<(V3, V3)>,
    sq: Mat3,
    qq: Mat3,
    pairs: u32,
    attempts: u32,
}

impl Explore {
    /// Not started yet (starts at the first frame it sees).
    pub fn new(p: ExploreParams) -> Self {
        Self {
            p,
            start_ns: None,
            prev: None,
            sq: [[0.0; 3]; 3],
            qq: [[0.0; 3]; 3],
            pairs: 0,
            attempts: 0,
        }
    }

    /// Completed attempts that were discarded.
    pub fn failed_attempts(&self) -> u32 {
        self.attempts
    }

    /// Feeds one frame and returns what to do.
    pub fn step(&mut self, o: &Observation) -> ExploreStep {
        let start = *self.start_ns.get_or_insert(o.time_ns);
        if let (Some((ps, pq)), false) = (self.prev, o.first) {
            let ds = sub(o.s, ps);
            let dq = sub(o.hand_pos, pq);
            self.sq = mat3::add_scaled(&self.sq, &mat3::outer(ds, dq), 1.0);
            self.qq = mat3::add_scaled(&self.qq, &mat3::outer(dq, dq), 1.0);
            self.pairs += 1;
        }
        self.prev = Some((o.s, o.hand_pos));
        let step_ns = (self.p.step_s * 1e9) as u64;
        let t = o.time_ns.saturating_sub(start);
        if t < 12 * step_ns {
            let axis = (t / (4 * step_ns)) as usize;
            let phase = (t % (4 * step_ns)) / step_ns;
            let sign = if phase == 1 || phase == 2 { -1.0 } else { 1.0 };
            let mut a = [0.0; 3];
            a[axis] = sign * self.p.accel;
            return ExploreStep::Command(a);
        }
        let fit = (mat3::conditioning(&self.qq) > 1e-3)
            .then(|| mat3::inverse(&self.qq))
            .flatten()
            .map(|qi| mat3::mat_mul(&self.sq, &qi))
            .filter(|j| mat3::is_finite(j) && mat3::conditioning(j) > 1e-3);
        match fit {
            Some(j) => ExploreStep::Done(j),
            None => {
                // Start over from this frame.
                self.attempts += 1;
                self.start_ns = Some(o.time_ns);
                self.sq = [[0.0; 3]; 3];
                self.qq = [[0.0; 3]; 3];
                self.pairs = 0;
                ExploreStep::Command([0.0; 3])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::vec3::{add, scale};

    /// Simulates a linear plant ṡ = J v against the exploration at 100 Hz.
    pub(crate) fn run_against(j_true: Mat3) -> (Mat3, u32) {
        let mut e = Explore::new(ExploreParams::default());
        let (mut q, mut v, mut s) = ([0.0; 3], [0.0; 3], [0.1, -0.05, 0.1]);
        let mut a: V3;
        let dt = 0.01;
        for k in 0..1000u64 {
            let o = Observation {
                time_ns: k * 10_000_000,
                s,
                v: [0.0; 3],
                first: k == 0,
                hand_pos: q,
                hand_vel: v,
                error: [0.0; 3],
                ..Default::default()
            };
            match e.step(&o) {
                ExploreStep::Command(c) => a = c,
                ExploreStep::Done(j) => return (j, k as u32),
            }
            let q1 = add(add(q, scale(v, dt)), scale(a, 0.5 * dt * dt));
            s = add(s, mat3::mul_vec(&j_true, sub(q1, q)));
            q = q1;
            v = add(v, scale(a, dt));
        }
        panic!("exploration never finished");
    }

    #[test]
    fn fits_a_linear_plant_and_returns_to_rest() {
        let j = [[-1.0, 0.2, 0.3], [0.1, -0.9, 0.4], [0.02, 0.05, -0.1]];
        let (fit, frames) = run_against(j);
        assert_eq!(frames, 120, "12 phases of 100 ms at 100 Hz");
        for r in 0..3 {
            for c in 0..3 {
                assert!((fit[r][c] - j[r][c]).abs() < 1e-9, "{fit:?}");
            }
        }
    }
}

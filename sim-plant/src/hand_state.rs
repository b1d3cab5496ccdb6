//! The simulated arm's measured state, published on `hand_state` (contract 6,
//! `docs/ipc.md` §3.12): what a real arm controller reports from its encoders, here read from the
//! simulated arm's public state ([`crate::arm::SimArm::p`], [`crate::arm::SimArm::v`]) at the start of
//! a physics step, stamped with that step's time. Off (`hand_state.publish = false`), the plant
//! is a plant of contract 5.

use crate::arm::SimArm;
use handeye_config::plant::HandStateConfig;
use handeye_contract::ipc::{hand_valid, HandState};

/// Numbers the states and thins them to the configured rate.
#[derive(Debug, Clone, PartialEq)]
pub struct HandStatePublisher {
    cfg: HandStateConfig,
    seq: u64,
}

impl HandStatePublisher {
    /// A publisher that has published nothing.
    pub fn new(cfg: &HandStateConfig) -> Self {
        Self { cfg: *cfg, seq: 0 }
    }

    /// The state of `arm` at physics step `step`, time `time_ns`, when one is due (every
    /// `every_steps` steps, when publishing).
    pub fn measure(&mut self, step: u64, time_ns: u64, arm: &SimArm) -> Option<HandState> {
        if !self.cfg.publish
            || !step.is_multiple_of(self.cfg.every_steps)
            || self.cfg.stop_after_step.is_some_and(|s| step >= s)
        {
            return None;
        }
        self.seq += 1;
        Some(HandState {
            seq: self.seq,
            vel_time_ns: time_ns,
            pos_time_ns: time_ns,
            vel: arm.v,
            pos: arm.p,
            valid: hand_valid::VELOCITY | hand_valid::POSITION,
            reserved: 0,
        })
    }

    /// States published so far.
    pub fn published(&self) -> u64 {
        self.seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_config::plant::RawPlantConfig;

    #[test]
    fn states_are_numbered_thinned_and_switchable() {
        let mut raw = RawPlantConfig::default();
        raw.hand_state.rate_hz = 250.0;
        let cfg = raw.validate("t").unwrap();
        let mut arm = SimArm::new(&cfg.arm);
        arm.v = [0.1, 0.0, 0.0];
        let mut p = HandStatePublisher::new(&cfg.hand_state);
        let got: Vec<HandState> = (0..12)
            .filter_map(|k| p.measure(k, k * 1_000_000, &arm))
            .collect();
        assert_eq!(got.len(), 3, "every 4th step of a 1 kHz physics");
        assert_eq!(got.iter().map(|h| h.seq).collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(got[1].vel_time_ns, 4_000_000);
        assert_eq!(got[1].vel, [0.1, 0.0, 0.0]);
        raw.hand_state.stop_after_s = 0.006;
        let cfg = raw.validate("t").unwrap();
        let mut p = HandStatePublisher::new(&cfg.hand_state);
        let n = (0..12).filter_map(|k| p.measure(k, k, &arm)).count();
        assert_eq!(n, 2, "steps 0 and 4 only: stopped at 6 ms");
        raw.hand_state.stop_after_s = 0.0;
        raw.hand_state.publish = false;
        let cfg = raw.validate("t").unwrap();
        let mut p = HandStatePublisher::new(&cfg.hand_state);
        assert!((0..12).all(|k| p.measure(k, k, &arm).is_none()));
        raw.hand_state.rate_hz = 5000.0;
        let e = raw.validate("t").unwrap_err().to_string();
        assert!(e.contains("hand_state.rate_hz"), "{e}");
    }
}

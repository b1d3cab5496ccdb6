//! The simulated arm's measured state, published on `hand_state` (contract 6,
//! `docs/ipc.md` §3.12): what a real arm controller reports from its encoders, here read from the
//! simulated arm's public state ([`crate::arm::SimArm::p`], [`crate::arm::SimArm::v`]) at the start of
//! a physics step, stamped with that step's time. Off (`hand_state.publish = false`), the plant
//! is a plant of contract 5.

use crate::arm::SimArm;
use crate::camera::Noise;
use handeye_config::plant::HandStateConfig;
use handeye_contract::ipc::{hand_valid, HandState};

/// Numbers the states, thins them to the configured rate and adds the velocity noise.
#[derive(Debug, Clone)]
pub struct HandStatePublisher {
    cfg: HandStateConfig,
    seq: u64,
    noise: Noise,
}

impl HandStatePublisher {
    /// A publisher that has published nothing.
    pub fn new(cfg: &HandStateConfig) -> Self {
        Self {
            cfg: *cfg,
            seq: 0,
            noise: Noise::new(cfg.vel_noise, cfg.noise_seed),
        }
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
        let n = self.noise.draw();
        Some(HandState {
            seq: self.seq,
            vel_time_ns: time_ns,
            pos_time_ns: time_ns,
            vel: [arm.v[0] + n[0], arm.v[1] + n[1], arm.v[2] + n[2]],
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

    #[test]
    fn the_velocity_noise_has_its_deviation_and_repeats_with_its_seed() {
        let mut raw = RawPlantConfig::default();
        raw.hand_state.vel_noise = 0.002;
        let cfg = raw.validate("t").unwrap();
        let mut arm = SimArm::new(&cfg.arm);
        arm.v = [0.1, 0.0, 0.0];
        let draw = |p: &mut HandStatePublisher| -> Vec<[f64; 3]> {
            (0..20_000)
                .filter_map(|k| p.measure(k, k, &arm))
                .map(|h| h.vel)
                .collect()
        };
        let a = draw(&mut HandStatePublisher::new(&cfg.hand_state));
        let b = draw(&mut HandStatePublisher::new(&cfg.hand_state));
        assert_eq!(a, b, "the same seed, the same noise");
        let n = a.len() as f64;
        let mean = a.iter().map(|v| v[0]).sum::<f64>() / n;
        let sd = (a.iter().map(|v| (v[1]).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 0.1).abs() < 1e-4, "{mean}");
        assert!((sd - 0.002).abs() < 1e-4, "{sd}");
        assert!(a[0][2] != 0.0, "every component is noisy");
        raw.hand_state.vel_noise = -1.0;
        let e = raw.validate("t").unwrap_err().to_string();
        assert!(e.contains("hand_state.vel_noise"), "{e}");
    }
}

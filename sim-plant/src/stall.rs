//! Stalls of the simulated plant process (`arm.stalls`, `arm.stall_rate_hz`, `arm.stall_ms`):
//! physics steps during which the process is frozen, as a plant that is descheduled, swaps or
//! waits on a lock is.
//!
//! While stalled the plant takes in no command (the newest one that arrives meanwhile is held,
//! and taken in at the first step after the stall, with that step's receipt time), so the arm
//! keeps applying the last command it had until the watchdog times it out; and it publishes no
//! frame (frames captured meanwhile wait in the camera's queue and are published, late, when
//! the stall ends; the queue is sized for the longest stall, and timed stalls back to back
//! beyond it lose their oldest frames, counted as dropped). The world goes on: the arm, the
//! object, the camera's captures and the ground truth (the simulation's instrument, not the
//! plant's output). Deterministic: timed stalls are fixed steps, random ones draw from their
//! own seeded stream, one draw per physics step outside a stall (a draw at the step right after
//! a stall is made but cannot start one).

use crate::arm::{rng, stream};
use handeye_config::plant::ArmConfig;
use handeye_contract::ipc::Command;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// The stall schedule and the command held during a stall.
#[derive(Debug, Clone)]
pub struct Stalls {
    /// Timed stalls as physics-step intervals [start, end).
    timed: Vec<(u64, u64)>,
    /// Probability per physics step that a random stall starts (0: none).
    probability: f64,
    /// Length of a random stall, physics steps (>= 1).
    random_steps: u64,
    /// The current random stall lasts up to (excluding) this step.
    random_until: u64,
    rng: ChaCha8Rng,
    /// The newest command received during the current stall.
    held: Option<Command>,
    /// Whether the step last judged was stalled.
    stalled: bool,
    /// Physics steps spent stalled so far.
    stalled_steps: u64,
}

impl PartialEq for Stalls {
    fn eq(&self, o: &Self) -> bool {
        self.timed == o.timed
            && self.random_until == o.random_until
            && self.held == o.held
            && self.stalled == o.stalled
            && self.stalled_steps == o.stalled_steps
    }
}

impl Stalls {
    /// The stalls of a validated `[arm]` on a `physics_rate_hz` plant.
    pub fn new(cfg: &ArmConfig, physics_rate_hz: f64) -> Self {
        // A stall covers the steps whose time lies in [start, start + duration).
        let step = |t: f64| (t * physics_rate_hz - 1e-9).ceil().max(0.0) as u64;
        Self {
            timed: cfg
                .stalls
                .iter()
                .map(|&[start, len]| (step(start), step(start + len)))
                .collect(),
            probability: cfg.stall_rate_hz / physics_rate_hz,
            random_steps: ((cfg.stall_ms * 1e-3 * physics_rate_hz).round() as u64).max(1),
            random_until: 0,
            rng: rng(cfg.seed, stream::STALL),
            held: None,
            stalled: false,
            stalled_steps: 0,
        }
    }

    /// Judges physics step `k` (call once per step, in order) with the command `received` at
    /// it (a random stall starts only after a step that was not stalled): returns the command the plant takes in at this step (None while stalled; after a
    /// stall, the newest of `received` and the one held during it).
    pub fn filter(&mut self, k: u64, received: Option<&Command>) -> Option<Command> {
        let timed = self.timed.iter().any(|&(a, b)| k >= a && k < b);
        let mut random = k < self.random_until;
        // A random stall starts only at a step after a step that ran, so that the frames held
        // by one stall are published before the next (the camera's queue holds one stall's).
        if !timed && !random && self.probability > 0.0 {
            let u: f64 = self.rng.random();
            if u < self.probability && !self.stalled {
                self.random_until = k + self.random_steps;
                random = true;
            }
        }
        self.stalled = timed || random;
        if self.stalled {
            self.stalled_steps += 1;
            if let Some(c) = received {
                self.held = Some(*c);
            }
            None
        } else {
            received.copied().or(self.held.take())
        }
    }

    /// True when the step last judged was stalled (the plant publishes no frame after it).
    pub fn stalled(&self) -> bool {
        self.stalled
    }

    /// Physics steps spent stalled so far.
    pub fn stalled_steps(&self) -> u64 {
        self.stalled_steps
    }
}

//! What is wrong with frames: the seeded random streams, Gaussian noise, lost frames (drops,
//! bursts) and the rolling-shutter readout in flight (`super` for the camera as a whole).

use handeye_config::plant::CameraConfig;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The random stream of each camera process (ChaCha8 stream ids of the one `noise_seed`).
pub(super) mod stream {
    /// The Gaussian noise (stream 0: the sequence of the original noise-only camera).
    pub const NOISE: u64 = 0;
    /// Frame-time jitter.
    pub const FRAME_JITTER: u64 = 1;
    /// Latency jitter.
    pub const LATENCY_JITTER: u64 = 2;
    /// Independent drops.
    pub const DROP: u64 = 3;
    /// Burst starts and lengths.
    pub const BURST: u64 = 4;
}

pub(super) fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Seeded Gaussian measurement noise (ChaCha8 + Box–Muller); the same seed gives the same
/// sequence, one draw of three values per frame (valid or not).
#[derive(Debug, Clone)]
pub struct Noise {
    std: f64,
    rng: ChaCha8Rng,
}

impl Noise {
    /// Noise with standard deviation `std` (0 = none) from `seed`.
    pub fn new(std: f64, seed: u64) -> Self {
        Self {
            std,
            rng: rng(seed, stream::NOISE),
        }
    }

    /// One standard-normal pair.
    fn normal_pair(&mut self) -> (f64, f64) {
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        (r * c, r * s)
    }

    /// Three independent N(0, std²) values (all zero, drawing nothing, when std = 0).
    pub fn draw(&mut self) -> [f64; 3] {
        if self.std == 0.0 {
            return [0.0; 3];
        }
        let (a, b) = self.normal_pair();
        let (c, _) = self.normal_pair();
        [a * self.std, b * self.std, c * self.std]
    }
}

/// Which frames are lost: independent drops, bursts and timed dropouts.
#[derive(Debug, Clone)]
pub(super) struct Losses {
    drop_probability: f64,
    burst_probability: f64,
    burst_max_frames: u64,
    drop_rng: ChaCha8Rng,
    burst_rng: ChaCha8Rng,
    burst_left: u64,
    pub(super) lost: u64,
}

impl Losses {
    pub(super) fn new(cam: &CameraConfig) -> Self {
        Self {
            drop_probability: cam.drop_probability,
            burst_probability: cam.burst_probability,
            burst_max_frames: cam.burst_max_frames,
            drop_rng: rng(cam.noise_seed, stream::DROP),
            burst_rng: rng(cam.noise_seed, stream::BURST),
            burst_left: 0,
            lost: 0,
        }
    }

    /// Decides whether the next frame is lost (one fixed set of draws per enabled process).
    pub(super) fn next_is_lost(&mut self) -> bool {
        let mut lost = false;
        if self.burst_probability > 0.0 {
            let start = self.burst_rng.random::<f64>() < self.burst_probability;
            let len = self.burst_rng.random_range(1..=self.burst_max_frames);
            if self.burst_left == 0 && start {
                self.burst_left = len;
            }
            if self.burst_left > 0 {
                self.burst_left -= 1;
                lost = true;
            }
        }
        if self.drop_probability > 0.0 && self.drop_rng.random::<f64>() < self.drop_probability {
            lost = true;
        }
        lost
    }
}

/// A frame whose feature point is still being read out (rolling shutter).
#[derive(Debug, Clone, Copy)]
pub(super) struct Readout {
    /// The step at which the feature point's row is read.
    pub(super) sample_step: u64,
    /// The step at which the frame is due for publication (before the readout bound).
    pub(super) due_step: u64,
    pub(super) seq: u64,
    pub(super) capture_time_ns: u64,
    pub(super) noise: [f64; 3],
    pub(super) lost: bool,
}

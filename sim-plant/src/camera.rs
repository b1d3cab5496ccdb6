//! The simulated camera's timing and imperfections: when frames are taken, how long they take to
//! reach the wire, and measurement noise.
//!
//! The camera runs slower than the physics (100 Hz against 1 kHz by default, and the ratio need
//! not be an integer: a 60 Hz camera under 1 kHz physics takes frames 16 or 17 steps apart).
//! Frame times are derived from simulation time alone, so a run is reproducible; a frame is
//! captured at every physics step where floor(t·camera_rate) increments, starting at step 0.
//! Frames are published after a configurable latency through a fixed-capacity ring, sized once
//! at start-up so that nothing allocates in the loop.

use crate::hardware::feature_sample;
use handeye_config::plant::{CameraConfig, PhysicsConfig};
use handeye_contract::ipc::FeatureSample;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Decides at which physics steps a frame is captured.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameClock {
    physics_rate_hz: f64,
    camera_rate_hz: f64,
    last_index: Option<u64>,
}

impl FrameClock {
    /// A clock for a camera at `camera_rate_hz` under physics at `physics_rate_hz`.
    pub fn new(physics_rate_hz: f64, camera_rate_hz: f64) -> Self {
        Self {
            physics_rate_hz,
            camera_rate_hz,
            last_index: None,
        }
    }

    /// floor(t·camera_rate) for t = step / physics_rate. Computed as (step·camera)/physics so that
    /// integer rates give exact results at frame boundaries.
    pub fn frame_index(&self, step: u64) -> u64 {
        ((step as f64 * self.camera_rate_hz) / self.physics_rate_hz).floor() as u64
    }

    /// True when a frame is due at `step` (the frame index changed since the last call). Call
    /// once per step, with increasing steps.
    pub fn is_frame(&mut self, step: u64) -> bool {
        let i = self.frame_index(step);
        if self.last_index == Some(i) {
            false
        } else {
            self.last_index = Some(i);
            true
        }
    }
}

/// A frame waiting for its publish step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Pending {
    due_step: u64,
    sample: FeatureSample,
}

/// A fixed-capacity FIFO of frames in flight between capture and publication.
#[derive(Debug, Clone)]
pub struct LatencyQueue {
    buf: Box<[Pending]>,
    head: usize,
    len: usize,
    dropped: u64,
}

impl LatencyQueue {
    /// A queue holding at most `capacity` (>= 1) frames; allocates once, here.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            buf: vec![Pending::default(); capacity.max(1)].into_boxed_slice(),
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Capacity in frames.
    pub fn capacity(&self) -> usize {
        self.buf.len()
    }

    /// Frames waiting.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no frame is waiting.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Frames discarded because the queue was full (zero when it is sized by [`Camera::new`]).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Queues `sample` for publication at `due_step` (due steps must not decrease). When full,
    /// the oldest frame is discarded and counted.
    pub fn push(&mut self, due_step: u64, sample: FeatureSample) {
        if self.len == self.buf.len() {
            self.head = (self.head + 1) % self.buf.len();
            self.len -= 1;
            self.dropped += 1;
        }
        let tail = (self.head + self.len) % self.buf.len();
        self.buf[tail] = Pending { due_step, sample };
        self.len += 1;
    }

    /// Removes and returns the oldest frame if it is due at or before `step`.
    pub fn pop_due(&mut self, step: u64) -> Option<FeatureSample> {
        if self.len == 0 || self.buf[self.head].due_step > step {
            return None;
        }
        let s = self.buf[self.head].sample;
        self.head = (self.head + 1) % self.buf.len();
        self.len -= 1;
        Some(s)
    }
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
            rng: ChaCha8Rng::seed_from_u64(seed),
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

/// The camera: frame timing, sequence numbers, noise and latency.
#[derive(Debug, Clone)]
pub struct Camera {
    clock: FrameClock,
    queue: LatencyQueue,
    noise: Noise,
    latency_steps: u64,
    frames: u64,
}

impl Camera {
    /// A camera per the validated configuration; sizes the latency ring for the worst case.
    pub fn new(cam: &CameraConfig, physics: &PhysicsConfig) -> Self {
        let latency_steps = latency_steps(cam.latency_s(), physics.rate_hz);
        // Frames in flight right after a capture were captured in the last latency_steps + 1
        // steps; n consecutive steps hold at most floor(n·camera/physics) + 1 frames.
        let capacity =
            ((latency_steps + 1) as f64 * cam.rate_hz / physics.rate_hz).ceil() as usize + 1;
        Self {
            clock: FrameClock::new(physics.rate_hz, cam.rate_hz),
            queue: LatencyQueue::with_capacity(capacity),
            noise: Noise::new(cam.noise_std, cam.noise_seed),
            latency_steps,
            frames: 0,
        }
    }

    /// True when a frame is captured at `step`; call once per step.
    pub fn is_frame(&mut self, step: u64) -> bool {
        self.clock.is_frame(step)
    }

    /// Captures a frame at `step`: `feature` is the true projection (None = invalid). Assigns
    /// the next seq (from 1, also for invalid frames), adds noise to valid frames, and queues
    /// it for publication `latency` later. Invalid frames carry a zero feature. Returns the seq.
    pub fn capture(&mut self, step: u64, feature: Option<[f64; 3]>, capture_time_ns: u64) -> u64 {
        self.frames += 1;
        let n = self.noise.draw();
        let feature = feature.map(|f| [f[0] + n[0], f[1] + n[1], f[2] + n[2]]);
        self.queue.push(
            step + self.latency_steps,
            feature_sample(self.frames, capture_time_ns, feature),
        );
        self.frames
    }

    /// The next frame due for publication at `step`, oldest first.
    pub fn pop_due(&mut self, step: u64) -> Option<FeatureSample> {
        self.queue.pop_due(step)
    }

    /// Frames captured so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Latency in physics steps.
    pub fn latency_steps(&self) -> u64 {
        self.latency_steps
    }

    /// The latency ring.
    pub fn queue(&self) -> &LatencyQueue {
        &self.queue
    }
}

/// Latency in whole physics steps: the first step at or after capture + latency.
pub fn latency_steps(latency_s: f64, physics_rate_hz: f64) -> u64 {
    (latency_s * physics_rate_hz - 1e-9).ceil().max(0.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_config::plant::PlantConfig;
    use handeye_contract::ipc::validity;

    fn frame_steps(physics: f64, camera: f64, steps: u64) -> Vec<u64> {
        let mut c = FrameClock::new(physics, camera);
        (0..steps).filter(|&k| c.is_frame(k)).collect()
    }

    #[test]
    fn integer_ratio_frames() {
        let f = frame_steps(1000.0, 100.0, 1000);
        assert_eq!(f.len(), 100);
        assert!(
            f.iter().enumerate().all(|(i, &k)| k == 10 * i as u64),
            "{f:?}"
        );
    }

    #[test]
    fn sixty_hz_under_one_kilohertz() {
        let f = frame_steps(1000.0, 60.0, 10_000);
        assert_eq!(f.len(), 600, "60 frames per simulated second");
        assert_eq!(&f[..4], &[0, 17, 34, 50]);
        for w in f.windows(2) {
            let gap = w[1] - w[0];
            assert!(gap == 16 || gap == 17, "gap {gap}");
        }
        // Every frame is the first step with floor(t·60) = n, i.e. k = ceil(n·1000/60).
        for (n, &k) in f.iter().enumerate() {
            assert_eq!(k, (n as u64 * 1000).div_ceil(60));
        }
    }

    #[test]
    fn camera_at_physics_rate_and_odd_rates() {
        assert_eq!(frame_steps(1000.0, 1000.0, 500).len(), 500);
        let f = frame_steps(997.0, 33.3, 99_700);
        assert_eq!(f.len(), 3330);
        let f = frame_steps(20_000.0, 1.0, 60_001);
        assert_eq!(f, vec![0, 20_000, 40_000, 60_000]);
    }

    #[test]
    fn latency_steps_rounding() {
        assert_eq!(latency_steps(0.0, 1000.0), 0);
        assert_eq!(latency_steps(0.010, 1000.0), 10);
        assert_eq!(latency_steps(0.0105, 1000.0), 11);
        assert_eq!(latency_steps(0.0001, 1000.0), 1);
    }

    #[test]
    fn ring_is_fifo_and_bounded() {
        let mut q = LatencyQueue::with_capacity(3);
        let s = |seq| FeatureSample {
            seq,
            ..Default::default()
        };
        q.push(5, s(1));
        q.push(6, s(2));
        assert_eq!(q.pop_due(4), None);
        assert_eq!(q.pop_due(5).map(|x| x.seq), Some(1));
        assert_eq!(q.pop_due(5), None);
        q.push(7, s(3));
        q.push(8, s(4));
        assert_eq!(q.len(), 3);
        q.push(9, s(5));
        assert_eq!(q.dropped(), 1);
        let out: Vec<u64> = std::iter::from_fn(|| q.pop_due(100))
            .map(|x| x.seq)
            .collect();
        assert_eq!(out, vec![3, 4, 5]);
        assert!(q.is_empty());
    }

    fn run_camera(toml: &str, steps: u64) -> (Camera, Vec<(u64, FeatureSample)>) {
        let cfg = PlantConfig::from_toml_str(toml, "t", &Default::default()).unwrap();
        let mut cam = Camera::new(&cfg.camera, &cfg.physics);
        let mut out = Vec::new();
        for k in 0..steps {
            if cam.is_frame(k) {
                let f = if k % 70 == 0 {
                    None
                } else {
                    Some([0.1, 0.2, 0.3])
                };
                cam.capture(k, f, k * 1000);
            }
            while let Some(s) = cam.pop_due(k) {
                out.push((k, s));
            }
        }
        (cam, out)
    }

    #[test]
    fn zero_latency_publishes_at_capture() {
        let (cam, out) = run_camera("", 100);
        assert_eq!(out.len(), 10);
        for (i, (k, s)) in out.iter().enumerate() {
            assert_eq!(s.seq, i as u64 + 1);
            assert_eq!(*k, 10 * i as u64);
            assert_eq!(s.capture_time_ns, k * 1000);
        }
        assert_eq!(out[0].1.valid, validity::INVALID);
        assert_eq!(out[0].1.feature, [0.0; 3]);
        assert_eq!(out[1].1.valid, validity::VALID);
        assert_eq!(out[1].1.feature, [0.1, 0.2, 0.3]);
        assert_eq!(cam.frames(), 10);
    }

    #[test]
    fn latency_delays_every_frame_and_never_drops() {
        // Worst case for the ring: camera at the physics rate, maximum latency.
        let (cam, out) = run_camera(
            "[physics]\nrate_hz = 1000.0\n[camera]\nrate_hz = 1000.0\nlatency_ms = 999.0\n",
            5000,
        );
        assert_eq!(cam.queue().dropped(), 0);
        assert_eq!(out.len(), 5000 - 999);
        for (k, s) in &out {
            assert_eq!(*k, s.capture_time_ns / 1000 + 999);
        }
        let (cam, out) = run_camera("[camera]\nrate_hz = 60.0\nlatency_ms = 25.0\n", 2000);
        assert_eq!(cam.queue().dropped(), 0);
        assert!(out.windows(2).all(|w| w[1].1.seq == w[0].1.seq + 1));
        for (k, s) in &out {
            assert_eq!(*k, s.capture_time_ns / 1000 + 25);
        }
    }

    #[test]
    fn noise_is_seeded_and_gaussian() {
        let mut a = Noise::new(0.01, 7);
        let mut b = Noise::new(0.01, 7);
        let mut c = Noise::new(0.01, 8);
        let xa: Vec<[f64; 3]> = (0..20_000).map(|_| a.draw()).collect();
        let xb: Vec<[f64; 3]> = (0..20_000).map(|_| b.draw()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa[0], c.draw());
        for i in 0..3 {
            let n = xa.len() as f64;
            let mean = xa.iter().map(|v| v[i]).sum::<f64>() / n;
            let var = xa.iter().map(|v| (v[i] - mean).powi(2)).sum::<f64>() / n;
            assert!(mean.abs() < 3e-4, "mean {mean}");
            assert!((var.sqrt() - 0.01).abs() < 3e-4, "std {}", var.sqrt());
        }
        assert_eq!(Noise::new(0.0, 1).draw(), [0.0; 3]);
    }

    #[test]
    fn noise_applies_to_valid_frames_only() {
        let (_, out) = run_camera("[camera]\nnoise_std = 0.001\n", 1000);
        assert_eq!(out[0].1.feature, [0.0; 3], "invalid frame stays zero");
        let f = out[1].1.feature;
        assert!(f != [0.1, 0.2, 0.3] && (f[0] - 0.1).abs() < 0.01);
    }
}

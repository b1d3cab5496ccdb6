//! The simulated camera's timing and imperfections: when frames are taken, how long they take to
//! reach the wire, and what is wrong with them.
//!
//! The camera runs slower than the physics (100 Hz against 1 kHz by default, and the ratio need
//! not be an integer: a 60 Hz camera under 1 kHz physics takes frames 16 or 17 steps apart).
//! Frame times are derived from simulation time alone, so a run is reproducible; without
//! jitter a frame is captured at every physics step where floor(t·camera_rate) increments,
//! starting at step 0. Frames are published after a configurable latency through a
//! fixed-capacity ring, sized once at start-up so that nothing allocates in the loop.
//!
//! What a real camera adds, each a `[camera]` key and off by default (`config/README.md`):
//! Gaussian noise, quantisation to whole pixels, frame-time jitter, latency jitter (frames stay
//! in order), random frame drops and drop bursts, a rolling-shutter readout delay, timed
//! dropouts, and output in pixels. Every random process draws from its own ChaCha8 stream of
//! the one `noise_seed`, a fixed number of values per frame, so the same configuration gives
//! the same frames, and turning one process on does not change the draws of another (the noise
//! sequence is the one of the ideal camera with the same seed).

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

/// The random stream of each camera process (ChaCha8 stream ids of the one `noise_seed`).
mod stream {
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

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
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

/// Frame times with jitter: frame n is captured at the first physics step at or after
/// n / camera_rate + u_n, u_n uniform in [-jitter, +jitter] (one draw per frame), and always
/// at least one step after the previous frame.
#[derive(Debug, Clone)]
pub struct JitterClock {
    physics_rate_hz: f64,
    camera_rate_hz: f64,
    jitter_s: f64,
    rng: ChaCha8Rng,
    next_index: u64,
    next_step: u64,
}

impl JitterClock {
    /// A clock for a camera at `camera_rate_hz` with frame-time jitter ±`jitter_s`.
    pub fn new(physics_rate_hz: f64, camera_rate_hz: f64, jitter_s: f64, seed: u64) -> Self {
        let mut c = Self {
            physics_rate_hz,
            camera_rate_hz,
            jitter_s,
            rng: rng(seed, stream::FRAME_JITTER),
            next_index: 0,
            next_step: 0,
        };
        c.next_step = c.draw_step(0);
        c
    }

    fn draw_step(&mut self, earliest: u64) -> u64 {
        let u = self.rng.random_range(-1.0..=1.0) * self.jitter_s;
        let t = self.next_index as f64 / self.camera_rate_hz + u;
        let k = (t * self.physics_rate_hz - 1e-9).ceil().max(0.0) as u64;
        k.max(earliest)
    }

    /// True when a frame is due at `step`. Call once per step, with increasing steps.
    pub fn is_frame(&mut self, step: u64) -> bool {
        if step < self.next_step {
            return false;
        }
        self.next_index += 1;
        self.next_step = self.draw_step(step + 1);
        true
    }
}

/// Which frame clock a camera runs on.
#[derive(Debug, Clone)]
enum Clock {
    /// Exact frame times (no jitter).
    Exact(FrameClock),
    /// Jittered frame times (boxed: the exact clock is the common case).
    Jitter(Box<JitterClock>),
}

/// Which frames are lost: independent drops, bursts and timed dropouts.
#[derive(Debug, Clone)]
struct Losses {
    drop_probability: f64,
    burst_probability: f64,
    burst_max_frames: u64,
    drop_rng: ChaCha8Rng,
    burst_rng: ChaCha8Rng,
    burst_left: u64,
    lost: u64,
}

impl Losses {
    fn new(cam: &CameraConfig) -> Self {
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
    fn next_is_lost(&mut self) -> bool {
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
struct Readout {
    /// The step at which the feature point's row is read.
    sample_step: u64,
    /// The step at which the frame is due for publication (before the readout bound).
    due_step: u64,
    seq: u64,
    capture_time_ns: u64,
    noise: [f64; 3],
    lost: bool,
}

/// The camera: frame timing, sequence numbers, imperfections and latency.
#[derive(Debug, Clone)]
pub struct Camera {
    cfg: CameraConfig,
    clock: Clock,
    queue: LatencyQueue,
    noise: Noise,
    latency_rng: ChaCha8Rng,
    losses: Losses,
    latency_steps: u64,
    physics_rate_hz: f64,
    last_due: u64,
    readout: Option<Readout>,
    frames: u64,
}

impl Camera {
    /// A camera per the validated configuration; sizes the latency ring for the worst case.
    pub fn new(cam: &CameraConfig, physics: &PhysicsConfig) -> Self {
        Self::with_hold(cam, physics, 0.0)
    }

    /// [`Camera::new`] with a latency ring that also holds the frames captured while
    /// publication is held up for `hold_s` seconds (the plant-process stalls, [`crate::stall`]).
    pub fn with_hold(cam: &CameraConfig, physics: &PhysicsConfig, hold_s: f64) -> Self {
        let hold = latency_steps(hold_s, physics.rate_hz);
        let latency = latency_steps(cam.latency_s(), physics.rate_hz);
        // Frames in flight right after a capture were captured within the longest delay (latency,
        // its jitter, the readout) plus one step; frames are at least `gap` steps apart (the
        // frame period less twice the jitter), so n consecutive steps hold at most n / gap + 1.
        let longest = latency_steps(
            (cam.latency_ms + cam.latency_jitter_ms + cam.rolling_shutter_ms) / 1000.0,
            physics.rate_hz,
        );
        let gap_steps = ((1.0 / cam.rate_hz - 2.0 * cam.frame_jitter_ms / 1000.0)
            * physics.rate_hz)
            .floor()
            .max(1.0);
        let capacity = ((longest + hold + 1) as f64 / gap_steps).ceil() as usize + 2;
        let clock = if cam.frame_jitter_ms > 0.0 {
            Clock::Jitter(Box::new(JitterClock::new(
                physics.rate_hz,
                cam.rate_hz,
                cam.frame_jitter_ms / 1000.0,
                cam.noise_seed,
            )))
        } else {
            Clock::Exact(FrameClock::new(physics.rate_hz, cam.rate_hz))
        };
        Self {
            cfg: cam.clone(),
            clock,
            queue: LatencyQueue::with_capacity(capacity),
            noise: Noise::new(cam.noise_std, cam.noise_seed),
            latency_rng: rng(cam.noise_seed, stream::LATENCY_JITTER),
            losses: Losses::new(cam),
            latency_steps: latency,
            physics_rate_hz: physics.rate_hz,
            last_due: 0,
            readout: None,
            frames: 0,
        }
    }

    /// True when a frame is captured at `step`; call once per step.
    pub fn is_frame(&mut self, step: u64) -> bool {
        match &mut self.clock {
            Clock::Exact(c) => c.is_frame(step),
            Clock::Jitter(c) => c.is_frame(step),
        }
    }

    /// Captures a frame at `step`: `feature` is the true projection (None = invalid). Assigns
    /// the next seq (from 1, also for invalid and lost frames), draws its noise, loss and
    /// latency, and queues it for publication `latency` later. Invalid frames carry a zero
    /// feature. With a rolling shutter the feature point of a valid frame is read later: the
    /// frame then waits for [`Camera::read_out`] at [`Camera::readout_step`]. Returns the seq.
    pub fn capture(&mut self, step: u64, feature: Option<[f64; 3]>, capture_time_ns: u64) -> u64 {
        if self.readout.is_some() {
            // Readouts end before the next frame by validation; should steps round them into
            // one, the pending one is read out now.
            self.read_out(step, feature);
        }
        self.frames += 1;
        let noise = self.noise.draw();
        let mut lost = self.losses.next_is_lost();
        if !self.cfg.dropouts.is_empty() && self.cfg.in_dropout(step as f64 / self.physics_rate_hz)
        {
            lost = true;
        }
        if lost {
            self.losses.lost += 1;
        }
        let mut latency = self.latency_steps;
        if self.cfg.latency_jitter_ms > 0.0 {
            let u = self.latency_rng.random::<f64>();
            latency = latency_steps(
                (self.cfg.latency_ms + u * self.cfg.latency_jitter_ms) / 1000.0,
                self.physics_rate_hz,
            );
        }
        let readout = match feature {
            Some(f) if self.cfg.rolling_shutter_ms > 0.0 => {
                let h = self.cfg.fov_half_width;
                let row = ((f[1] + h) / (2.0 * h)).clamp(0.0, 1.0);
                latency_steps(
                    row * self.cfg.rolling_shutter_ms / 1000.0,
                    self.physics_rate_hz,
                )
            }
            _ => 0,
        };
        let r = Readout {
            sample_step: step + readout,
            due_step: step + latency,
            seq: self.frames,
            capture_time_ns,
            noise,
            lost,
        };
        if readout == 0 {
            self.finish(r, feature);
        } else {
            self.readout = Some(r);
        }
        self.frames
    }

    /// The step at which the feature point of the frame being read out must be measured
    /// (rolling shutter), if one is.
    pub fn readout_step(&self) -> Option<u64> {
        self.readout.map(|r| r.sample_step)
    }

    /// Completes the frame being read out with the true projection at `step` (None = invalid).
    pub fn read_out(&mut self, step: u64, feature: Option<[f64; 3]>) {
        if let Some(mut r) = self.readout.take() {
            r.sample_step = step;
            self.finish(r, feature);
        }
    }

    /// Applies noise, quantisation and units, and queues the frame (unless lost).
    fn finish(&mut self, r: Readout, feature: Option<[f64; 3]>) {
        if r.lost {
            return;
        }
        let n = r.noise;
        let feature = feature.map(|f| {
            let mut m = [f[0] + n[0], f[1] + n[1], f[2] + n[2]];
            if self.cfg.quantise {
                m = self.cfg.quantised(m);
            }
            self.cfg.to_output_units(m)
        });
        // Published in capture order, not before the feature point was read.
        let due = r.due_step.max(r.sample_step).max(self.last_due);
        self.last_due = due;
        self.queue
            .push(due, feature_sample(r.seq, r.capture_time_ns, feature));
    }

    /// The next frame due for publication at `step`, oldest first.
    pub fn pop_due(&mut self, step: u64) -> Option<FeatureSample> {
        self.queue.pop_due(step)
    }

    /// Frames captured so far (lost ones included).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Frames lost by the camera model (drops, bursts, dropouts) so far.
    pub fn lost(&self) -> u64 {
        self.losses.lost
    }

    /// Latency in physics steps (without jitter).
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

    /// Runs a camera for `steps` physics steps on a fixed feature (`feature(k)` at step k);
    /// returns it and every publication (step, sample).
    fn run_with(
        toml: &str,
        steps: u64,
        feature: impl Fn(u64) -> Option<[f64; 3]>,
    ) -> (Camera, Vec<(u64, FeatureSample)>) {
        let cfg = PlantConfig::from_toml_str(toml, "t", &Default::default()).unwrap();
        let mut cam = Camera::new(&cfg.camera, &cfg.physics);
        let mut out = Vec::new();
        for k in 0..steps {
            if cam.readout_step().is_some_and(|r| r <= k) {
                cam.read_out(k, feature(k));
            }
            if cam.is_frame(k) {
                cam.capture(k, feature(k), k * 1_000_000);
            }
            while let Some(s) = cam.pop_due(k) {
                out.push((k, s));
            }
        }
        (cam, out)
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn quantisation_rounds_to_the_pixel_grid() {
        let toml = "[camera]\nnoise_std = 0.002\nquantise = true\nfocal_px = 800.0\n\
                    principal_point = [320.5, 240.0]\n";
        let (_, out) = run_with(toml, 5000, |_| Some([0.0123, -0.0456, 0.1]));
        let (_, raw) = run_with(
            "[camera]\nnoise_std = 0.002\nfocal_px = 800.0\n",
            5000,
            |_| Some([0.0123, -0.0456, 0.1]),
        );
        assert_eq!(out.len(), 500);
        let mut distinct = std::collections::BTreeSet::new();
        for ((_, q), (_, r)) in out.iter().zip(&raw) {
            let px = [800.0 * q.feature[0] + 320.5, 800.0 * q.feature[1] + 240.0];
            let pz = 800.0 * q.feature[2];
            for v in [px[0], px[1], pz] {
                assert!((v - v.round()).abs() < 1e-9, "{v} is not a whole pixel");
            }
            // The same noise draw, rounded: at most half a pixel away.
            for i in 0..3 {
                assert!((q.feature[i] - r.feature[i]).abs() <= 0.5 / 800.0 + 1e-12);
            }
            distinct.insert(px[0] as i64);
        }
        // 0.002 normalised is 1.6 px of noise: several pixel values occur.
        assert!(distinct.len() >= 5, "{distinct:?}");
    }

    #[test]
    fn pixel_units_put_the_origin_at_the_corner() {
        let f = [0.05, -0.1, 0.1];
        let (_, out) = run_with(
            "[camera]\nunits = \"pixels\"\nfocal_px = 600.0\nprincipal_point = [320.0, 240.0]\n",
            100,
            |_| Some(f),
        );
        assert_eq!(
            out[0].1.feature,
            [600.0 * 0.05 + 320.0, 600.0 * -0.1 + 240.0, 60.0]
        );
        let (_, out) = run_with(
            "[camera]\nunits = \"pixels\"\nquantise = true\nnoise_std = 0.001\n",
            1000,
            |_| Some(f),
        );
        for (_, s) in &out {
            assert!(
                s.feature.iter().all(|v| v.fract() == 0.0),
                "{:?}",
                s.feature
            );
            assert!((s.feature[0] - 360.0).abs() <= 5.0 && (s.feature[2] - 80.0).abs() <= 5.0);
        }
        // Invalid frames stay zero in any units.
        let (_, out) = run_with("[camera]\nunits = \"pixels\"\n", 20, |_| None);
        assert!(out
            .iter()
            .all(|(_, s)| s.feature == [0.0; 3] && s.valid == 0));
    }

    /// Lengths of the runs of consecutive missing sequence numbers.
    fn gaps(out: &[(u64, FeatureSample)]) -> Vec<u64> {
        out.windows(2)
            .map(|w| w[1].1.seq - w[0].1.seq - 1)
            .filter(|&g| g > 0)
            .collect()
    }

    #[test]
    fn drops_happen_at_the_configured_rate_and_skip_seq_numbers() {
        let n = 20_000u64;
        let (cam, out) = run_with(
            "[camera]\nrate_hz = 1000.0\ndrop_probability = 0.1\n",
            n,
            |_| Some([0.0, 0.0, 0.1]),
        );
        assert_eq!(cam.frames(), n);
        assert_eq!(cam.lost() + out.len() as u64, n);
        let rate = cam.lost() as f64 / n as f64;
        // Binomial: std = sqrt(0.1·0.9/20000) = 0.0021; 5 sigma.
        assert!((rate - 0.1).abs() < 0.011, "drop rate {rate}");
        // Seq numbers are those of the captured frames: the gaps add up to the losses.
        assert!(out.windows(2).all(|w| w[1].1.seq > w[0].1.seq));
        let missing: u64 =
            gaps(&out).iter().sum::<u64>() + out[0].1.seq - 1 + n - out.last().unwrap().1.seq;
        assert_eq!(missing, cam.lost());
        assert_eq!(cam.queue().dropped(), 0);
    }

    #[test]
    fn bursts_lose_runs_of_frames_at_the_expected_rate() {
        let n = 50_000u64;
        let (cam, out) = run_with(
            "[camera]\nrate_hz = 1000.0\nburst_probability = 0.02\nburst_max_frames = 5\n",
            n,
            |_| Some([0.0, 0.0, 0.1]),
        );
        // Renewal: (1 - p)/p received frames on average between bursts of mean length 3.
        let expected = 3.0 / ((1.0 - 0.02) / 0.02 + 3.0);
        let rate = cam.lost() as f64 / n as f64;
        assert!(
            (rate - expected).abs() < 0.1 * expected,
            "{rate} vs {expected}"
        );
        let g = gaps(&out);
        // Every length 1..=5 occurs; longer runs only where a burst starts right after another.
        for len in 1..=5 {
            assert!(g.contains(&len), "no gap of {len}: {g:?}");
        }
        let long = g.iter().filter(|&&x| x > 5).count();
        assert!(
            (long as f64) < 0.1 * g.len() as f64,
            "{long} of {}",
            g.len()
        );
    }

    #[test]
    fn dropouts_remove_exactly_the_frames_in_their_intervals() {
        let (cam, out) = run_with(
            "[camera]\ndropouts = [[0.5, 0.15], [2.0, 0.001]]\n",
            3000,
            |_| Some([0.0, 0.0, 0.1]),
        );
        let times: Vec<u64> = out.iter().map(|(_, s)| s.capture_time_ns / MS).collect();
        let expected: Vec<u64> = (0..300)
            .map(|i| 10 * i)
            .filter(|&t| !(500..650).contains(&t) && t != 2000)
            .collect();
        assert_eq!(times, expected);
        assert_eq!(cam.lost(), 16);
    }

    #[test]
    fn frame_jitter_stays_within_its_bound_and_keeps_the_rate() {
        let (_, ideal) = run_with("[camera]\nrate_hz = 50.0\n", 10_000, |_| {
            Some([0.0, 0.0, 0.1])
        });
        let (cam, out) = run_with(
            "[camera]\nrate_hz = 50.0\nframe_jitter_ms = 4.0\n",
            10_000,
            |_| Some([0.0, 0.0, 0.1]),
        );
        assert_eq!(cam.frames(), 500);
        assert_eq!(out.len(), ideal.len());
        let mut moved = 0;
        for (n, (_, s)) in out.iter().enumerate() {
            let t = s.capture_time_ns as f64 / MS as f64;
            let nominal = 20.0 * n as f64;
            // ±4 ms, plus the rounding up to the next 1 ms physics step.
            assert!(
                t >= (nominal - 4.0).max(0.0) - 1e-9 && t <= nominal + 5.0,
                "frame {n} at {t}"
            );
            moved += usize::from(t != nominal);
        }
        assert!(moved > 400, "{moved} of 500 frames moved");
        let intervals: Vec<u64> = out
            .windows(2)
            .map(|w| (w[1].1.capture_time_ns - w[0].1.capture_time_ns) / MS)
            .collect();
        assert!(
            intervals.iter().all(|&i| (11..=29).contains(&i)),
            "{intervals:?}"
        );
        assert!(intervals.iter().min() < Some(&16) && intervals.iter().max() > Some(&24));
    }

    #[test]
    fn latency_jitter_stays_within_its_bound_and_keeps_frames_in_order() {
        let (cam, out) = run_with(
            "[camera]\nrate_hz = 200.0\nlatency_ms = 15.0\nlatency_jitter_ms = 10.0\n",
            20_000,
            |_| Some([0.0, 0.0, 0.1]),
        );
        assert_eq!(cam.queue().dropped(), 0);
        let delays: Vec<u64> = out
            .iter()
            .map(|(k, s)| k - s.capture_time_ns / MS)
            .collect();
        assert!(delays.iter().all(|d| (15..=25).contains(d)), "{delays:?}");
        // 15 + U(0, 10) ms rounded up to whole steps: 16 ..= 25, each about equally often.
        assert!((16..=25).all(|d| delays.contains(&d)), "{delays:?}");
        let mean = delays.iter().sum::<u64>() as f64 / delays.len() as f64;
        assert!((mean - 20.5).abs() < 0.3, "mean delay {mean}");
        assert!(out.windows(2).all(|w| w[1].1.seq == w[0].1.seq + 1));
    }

    #[test]
    fn rolling_shutter_measures_the_feature_point_when_its_row_is_read() {
        // The feature moves along x by 1e-3 per step; its row is 3/4 down the image (y = 0.5
        // with fov_half_width 1), so it is read 0.75 · 8 ms = 6 ms after the time stamp.
        let toml = "[camera]\nrolling_shutter_ms = 8.0\nlatency_ms = 2.0\n";
        let (_, out) = run_with(toml, 200, |k| Some([1e-3 * k as f64, 0.5, 0.1]));
        assert_eq!(out.len(), 20);
        for (k, s) in &out {
            let stamp = s.capture_time_ns / MS;
            assert!(
                (s.feature[0] - 1e-3 * (stamp + 6) as f64).abs() < 1e-12,
                "{s:?}"
            );
            // Published once read (6 ms), which is after the 2 ms latency.
            assert_eq!(*k, stamp + 6);
        }
        // The top row is read at the time stamp: no delay at y = -1.
        let (_, out) = run_with(toml, 200, |k| Some([1e-3 * k as f64, -1.0, 0.1]));
        assert!(out.iter().all(|(k, s)| *k == s.capture_time_ns / MS + 2
            && (s.feature[0] - 1e-3 * (s.capture_time_ns / MS) as f64).abs() < 1e-12));
    }

    #[test]
    fn every_process_is_seeded_and_independent_of_the_others() {
        let all = "[camera]\nrate_hz = 60.0\nnoise_std = 0.001\nframe_jitter_ms = 3.0\n\
                   latency_ms = 20.0\nlatency_jitter_ms = 8.0\ndrop_probability = 0.05\n\
                   burst_probability = 0.01\nrolling_shutter_ms = 5.0\nquantise = true\n\
                   dropouts = [[1.0, 0.2]]\n";
        let f = |k: u64| Some([1e-4 * k as f64, 0.1, 0.1]);
        let (ca, a) = run_with(all, 5000, f);
        let (_, b) = run_with(all, 5000, f);
        assert_eq!(a, b, "same config, same frames");
        assert_eq!(ca.queue().dropped(), 0);
        let (_, c) = run_with(&format!("{all}noise_seed = 2\n"), 5000, f);
        assert_ne!(a, c);
        // Drops do not change the noise of the frames that are kept.
        let (_, ideal) = run_with("[camera]\nnoise_std = 0.001\n", 5000, |_| Some([0.0; 3]));
        let (_, dropping) = run_with(
            "[camera]\nnoise_std = 0.001\ndrop_probability = 0.3\nlatency_jitter_ms = 5.0\n",
            5000,
            |_| Some([0.0; 3]),
        );
        assert!(dropping.len() < ideal.len());
        for (_, s) in &dropping {
            let same = ideal.iter().find(|(_, i)| i.seq == s.seq).unwrap();
            assert_eq!(same.1.feature, s.feature);
        }
    }
}

//! When frames are taken and when they reach the wire: the exact and the jittered frame clocks,
//! and the fixed-capacity latency ring (`super` for the camera as a whole).

use super::imperfections::{rng, stream};
use handeye_contract::ipc::FeatureSample;
use rand::RngExt;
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

    /// Frames discarded because the queue was full (zero when it is sized by
    /// [`Camera::new`](super::Camera::new)).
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
pub(super) enum Clock {
    /// Exact frame times (no jitter).
    Exact(FrameClock),
    /// Jittered frame times (boxed: the exact clock is the common case).
    Jitter(Box<JitterClock>),
}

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

mod imperfections;
mod timing;

use crate::hardware::feature_sample;
use handeye_config::plant::{CameraConfig, PhysicsConfig};
use handeye_contract::ipc::FeatureSample;
pub use imperfections::Noise;
use imperfections::{rng, stream, Losses, Readout};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use timing::Clock;
pub use timing::{FrameClock, JitterClock, LatencyQueue};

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
mod tests;

//! The camera's frame interval and latency, measured from the frames themselves, and the
//! freshness limit that follows from them.
//!
//! The interval is a running average of the capture-time differences of consecutive frames
//! (a difference beyond 2.5 intervals is a dropout and is not averaged in); the latency is a
//! running average of the age of each frame when the loop first saw it. A frame is overdue once
//! its successor should have arrived (latency + 1.5 intervals); the loop bridges the gap on the
//! filter's prediction until the newest frame is older than latency + interval + the allowed
//! dropout, capped by the configured maximum age. Pure arithmetic.

/// Averaging weight of each new interval or latency (about 20 frames of memory).
const WEIGHT: f64 = 0.05;
/// Frames measured before the derived limit replaces the configured cap.
const MIN_FRAMES: u32 = 5;

/// The measurement.
#[derive(Debug, Clone)]
pub struct FrameTiming {
    max_age_ns: u64,
    max_dropout_ns: u64,
    last_capture: Option<u64>,
    interval_ns: f64,
    latency_ns: f64,
    intervals: u32,
    latencies: u32,
}

impl FrameTiming {
    /// `max_age_ns`: the hard cap on the newest frame's age; `max_dropout_ns`: how long a gap
    /// of missing frames may be bridged on prediction.
    pub fn new(max_age_ns: u64, max_dropout_ns: u64) -> Self {
        Self {
            max_age_ns,
            max_dropout_ns,
            last_capture: None,
            interval_ns: 0.0,
            latency_ns: 0.0,
            intervals: 0,
            latencies: 0,
        }
    }

    /// Forgets the frame history but keeps what was measured (a restarted stream of the same
    /// camera).
    pub fn restart(&mut self) {
        self.last_capture = None;
    }

    /// A frame captured at `capture_ns`, first seen at `now_ns`.
    pub fn frame(&mut self, capture_ns: u64, now_ns: u64) {
        if let Some(prev) = self.last_capture {
            let d = capture_ns.saturating_sub(prev) as f64;
            if d > 0.0 && (self.intervals == 0 || d < 2.5 * self.interval_ns) {
                self.interval_ns = average(self.interval_ns, d, self.intervals);
                self.intervals = self.intervals.saturating_add(1);
            }
        }
        self.last_capture = Some(capture_ns);
        let age = now_ns.saturating_sub(capture_ns) as f64;
        self.latency_ns = average(self.latency_ns, age, self.latencies);
        self.latencies = self.latencies.saturating_add(1);
    }

    /// True once enough frames were measured for the derived limit.
    pub fn measured(&self) -> bool {
        self.intervals >= MIN_FRAMES
    }

    /// Measured frame interval, ns (0 until measured).
    pub fn interval_ns(&self) -> u64 {
        if self.measured() {
            self.interval_ns as u64
        } else {
            0
        }
    }

    /// Measured latency (age of a frame when first seen), ns (0 until measured).
    pub fn latency_ns(&self) -> u64 {
        if self.measured() {
            self.latency_ns as u64
        } else {
            0
        }
    }

    /// The newest frame may be this old before the loop rests: latency + interval + the allowed
    /// dropout once measured, never beyond the configured cap.
    pub fn limit_ns(&self) -> u64 {
        if !self.measured() {
            return self.max_age_ns;
        }
        let derived = self.latency_ns + self.interval_ns + self.max_dropout_ns as f64;
        (derived as u64).min(self.max_age_ns)
    }

    /// True when a frame of this age should have had a successor by now.
    pub fn overdue(&self, age_ns: u64) -> bool {
        self.measured() && age_ns as f64 > self.latency_ns + 1.5 * self.interval_ns
    }
}

fn average(mean: f64, x: f64, n: u32) -> f64 {
    // The plain mean of the first samples, then a running average.
    let w = (1.0 / (f64::from(n) + 1.0)).max(WEIGHT);
    mean + w * (x - mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn measures_interval_and_latency_and_derives_the_limit() {
        let mut t = FrameTiming::new(500 * MS, 200 * MS);
        assert_eq!(t.limit_ns(), 500 * MS, "the cap until measured");
        // A 30 Hz camera with 40 ms latency.
        let iv = 33_333_333u64;
        for k in 1..40u64 {
            t.frame(k * iv, k * iv + 40 * MS);
        }
        assert!((t.interval_ns() as i64 - iv as i64).abs() < 10);
        assert_eq!(t.latency_ns(), 40 * MS);
        assert_eq!(t.limit_ns(), 40 * MS + iv + 200 * MS);
        assert!(!t.overdue(40 * MS + iv));
        assert!(t.overdue(40 * MS + 2 * iv));
        // A dropout of 10 frames is not averaged into the interval.
        t.frame(50 * iv, 50 * iv + 40 * MS);
        assert!((t.interval_ns() as i64 - iv as i64).abs() < 10);
        // The cap wins over a derived limit beyond it.
        let mut slow = FrameTiming::new(100 * MS, 200 * MS);
        for k in 1..10u64 {
            slow.frame(k * iv, k * iv + 40 * MS);
        }
        assert_eq!(slow.limit_ns(), 100 * MS);
    }
}

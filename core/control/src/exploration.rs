//! Random exploration for collecting training samples (paper §4.2: "we ask the manipulator to
//! execute some random motion in the whole 3-D workspace").
//!
//! Nothing is calibrated, so the only knowledge of where the hand is comes from dead reckoning
//! of the daemon's own acceleration commands, relative to the pose where collection started.
//! The generator draws smooth random accelerations and brakes early enough to keep the
//! dead-reckoned position inside the training box. Pure arithmetic, seeded, no allocation.

use handeye_contract::vec3::{clamp_norm, norm, V3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The exploration's parameters (`[collect]` in the daemon's config).
#[derive(Debug, Clone, PartialEq)]
pub struct CollectParams {
    /// m.
    pub half_extent: f64,
    /// m/s.
    pub max_speed: f64,
    /// m/s².
    pub max_accel: f64,
    /// s.
    pub segment_s: f64,
    /// s.
    pub smoothing_s: f64,
    /// s.
    pub sample_interval_s: f64,
    /// count.
    pub max_samples: u64,
}

/// The exploration state.
#[derive(Debug, Clone)]
pub struct Exploration {
    p: CollectParams,
    rng: ChaCha8Rng,
    pos: V3,
    vel: V3,
    accel: V3,
    target: V3,
    segment_left: f64,
}

impl Exploration {
    /// Starts at the current pose (origin of the box), at rest.
    pub fn new(p: CollectParams, seed: u64) -> Self {
        Self {
            p,
            rng: ChaCha8Rng::seed_from_u64(seed),
            pos: [0.0; 3],
            vel: [0.0; 3],
            accel: [0.0; 3],
            target: [0.0; 3],
            segment_left: 0.0,
        }
    }

    /// Dead-reckoned position relative to the start, m.
    pub fn position(&self) -> V3 {
        self.pos
    }

    /// Dead-reckoned velocity, m/s.
    pub fn velocity(&self) -> V3 {
        self.vel
    }

    /// Replaces the dead-reckoned state by a measured one (position relative to the box's
    /// centre, m; velocity, m/s): the box is then enforced on the measurement.
    pub fn set_state(&mut self, pos: V3, vel: V3) {
        self.pos = pos;
        self.vel = vel;
    }

    fn draw_target(&mut self) {
        // Uniform direction, magnitude in [0.3, 1] · max_accel.
        let mut d = [0.0; 3];
        loop {
            for x in d.iter_mut() {
                *x = self.rng.random_range(-1.0..1.0);
            }
            let n = norm(d);
            if n > 1e-3 && n <= 1.0 {
                for x in d.iter_mut() {
                    *x /= n;
                }
                break;
            }
        }
        let m = self.rng.random_range(0.3..1.0) * self.p.max_accel;
        self.target = [d[0] * m, d[1] * m, d[2] * m];
        self.segment_left = self.p.segment_s * self.rng.random_range(0.5..1.5);
    }

    /// Dead reckoning: the acceleration `a` was in force for the last `dt` seconds.
    pub fn advance(&mut self, a: V3, dt: f64) {
        for i in 0..3 {
            self.pos[i] += self.vel[i] * dt + 0.5 * a[i] * dt * dt;
            self.vel[i] += a[i] * dt;
        }
    }

    /// The acceleration to command next, expected to be in force for about `dt` seconds.
    pub fn next(&mut self, dt: f64) -> V3 {
        self.segment_left -= dt;
        if self.segment_left <= 0.0 {
            self.draw_target();
        }
        let k = (dt / self.p.smoothing_s).min(1.0);
        for i in 0..3 {
            self.accel[i] += (self.target[i] - self.accel[i]) * k;
        }
        let mut a = self.accel;
        let h = self.p.half_extent;
        let brake = 0.5 * self.p.max_accel;
        for i in 0..3 {
            let v = self.vel[i];
            let stop = self.pos[i] + v * v.abs() / (2.0 * brake);
            if stop.abs() > 0.9 * h && stop * v > 0.0 {
                // Would leave the box: brake along this axis, and aim the next draw inward.
                a[i] = -v.signum() * self.p.max_accel;
                self.target[i] = -self.target[i].abs() * self.pos[i].signum();
                self.accel[i] = a[i];
            } else if self.pos[i].abs() > h {
                a[i] = -self.pos[i].signum() * brake;
            }
        }
        a = clamp_norm(a, self.p.max_accel);
        // Speed limit on the dead-reckoned velocity.
        let mut v_next = [0.0; 3];
        for i in 0..3 {
            v_next[i] = self.vel[i] + a[i] * dt;
        }
        if norm(v_next) > self.p.max_speed {
            let v_lim = clamp_norm(v_next, self.p.max_speed);
            for i in 0..3 {
                a[i] = (v_lim[i] - self.vel[i]) / dt;
            }
            a = clamp_norm(a, self.p.max_accel);
        }
        a
    }

    /// One nominal step: integrate `next(dt)` over `dt` (for tests and simulations).
    pub fn step(&mut self, dt: f64) -> V3 {
        let a = self.next(dt);
        self.advance(a, dt);
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> CollectParams {
        CollectParams {
            half_extent: 0.2,
            max_speed: 0.25,
            max_accel: 1.5,
            segment_s: 0.4,
            smoothing_s: 0.08,
            sample_interval_s: 0.02,
            max_samples: 1000,
        }
    }

    #[test]
    fn stays_in_box_and_within_limits_and_covers_it() {
        let mut e = Exploration::new(params(), 7);
        let dt = 0.001;
        let mut lo = [0.0f64; 3];
        let mut hi = [0.0f64; 3];
        for _ in 0..120_000 {
            let a = e.step(dt);
            assert!(norm(a) <= 1.5 * (1.0 + 1e-9) || norm(e.velocity()) <= 0.25 + 1e-9);
            assert!(norm(e.velocity()) <= 0.25 + 1e-9);
            for i in 0..3 {
                assert!(e.position()[i].abs() <= 0.2 * 1.05, "{:?}", e.position());
                lo[i] = lo[i].min(e.position()[i]);
                hi[i] = hi[i].max(e.position()[i]);
            }
        }
        for i in 0..3 {
            assert!(
                lo[i] < -0.12 && hi[i] > 0.12,
                "axis {i} covered {} .. {}",
                lo[i],
                hi[i]
            );
        }
    }

    #[test]
    fn seeded() {
        let mut a = Exploration::new(params(), 3);
        let mut b = Exploration::new(params(), 3);
        for _ in 0..1000 {
            assert_eq!(a.step(0.001), b.step(0.001));
        }
    }
}

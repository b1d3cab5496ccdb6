//! The dead-reckoned hand position over the last few hundred servo cycles, so that the online
//! estimators can pair a frame's feature change with the hand displacement over the same
//! *capture* interval (frames arrive after the camera latency; the daemon knows its own
//! commands). Fixed-size ring, no allocation.

use handeye_contract::vec3::V3;

/// Ring length: 0.5 s of history at 1 kHz.
pub const HISTORY_LEN: usize = 512;

/// Dead-reckoned hand positions (relative to where the daemon started), by time.
#[derive(Debug, Clone)]
pub struct HandHistory {
    t: [u64; HISTORY_LEN],
    q: [V3; HISTORY_LEN],
    head: usize,
    len: usize,
    pos: V3,
}

impl Default for HandHistory {
    fn default() -> Self {
        Self {
            t: [0; HISTORY_LEN],
            q: [[0.0; 3]; HISTORY_LEN],
            head: 0,
            len: 0,
            pos: [0.0; 3],
        }
    }
}

impl HandHistory {
    /// Integrates the dead-reckoned velocity `vel` (m/s) over `dt` (s) and records the position
    /// at `now_ns`.
    pub fn advance(&mut self, now_ns: u64, vel: V3, dt: f64) {
        for i in 0..3 {
            self.pos[i] += vel[i] * dt;
        }
        self.head = (self.head + 1) % HISTORY_LEN;
        self.t[self.head] = now_ns;
        self.q[self.head] = self.pos;
        self.len = (self.len + 1).min(HISTORY_LEN);
    }

    /// Records the position `pos` (measured, in this history's origin) at `now_ns`.
    pub fn advance_to(&mut self, now_ns: u64, pos: V3) {
        self.pos = pos;
        self.head = (self.head + 1) % HISTORY_LEN;
        self.t[self.head] = now_ns;
        self.q[self.head] = self.pos;
        self.len = (self.len + 1).min(HISTORY_LEN);
    }

    /// The newest position.
    pub fn now(&self) -> V3 {
        self.pos
    }

    /// The position at `t_ns`, linearly interpolated; clamped to the oldest and newest entries.
    pub fn at(&self, t_ns: u64) -> V3 {
        if self.len == 0 {
            return self.pos;
        }
        let mut newer = self.head;
        for k in 0..self.len {
            let i = (self.head + HISTORY_LEN - k) % HISTORY_LEN;
            if self.t[i] <= t_ns {
                if k == 0 {
                    return self.q[i];
                }
                let (t0, t1) = (self.t[i], self.t[newer]);
                let f = if t1 > t0 {
                    (t_ns - t0) as f64 / (t1 - t0) as f64
                } else {
                    0.0
                };
                let (a, b) = (self.q[i], self.q[newer]);
                return [
                    a[0] + f * (b[0] - a[0]),
                    a[1] + f * (b[1] - a[1]),
                    a[2] + f * (b[2] - a[2]),
                ];
            }
            newer = i;
        }
        self.q[newer]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_cycles_and_clamps() {
        let mut h = HandHistory::default();
        for k in 1..=1000u64 {
            h.advance(k * 1_000_000, [1.0, 0.0, -2.0], 1e-3);
        }
        // Position at t = k ms is k mm along x.
        let p = h.at(900_500_000);
        assert!(
            (p[0] - 0.9005).abs() < 1e-12 && (p[2] + 1.801).abs() < 1e-12,
            "{p:?}"
        );
        assert_eq!(h.at(2_000_000_000), h.now());
        // Older than the ring: the oldest entry (489 ms).
        assert!((h.at(0)[0] - 0.489).abs() < 1e-12);
    }
}

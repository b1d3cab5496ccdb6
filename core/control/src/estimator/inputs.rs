//! The planned feature accelerations the controller commanded, as a piecewise-constant signal
//! u(t), kept for a bounded span so that the filter can replay them from a frame's capture time
//! to the frame's arrival and on to the next command (camera latency compensation).
//!
//! A fixed ring allocated in [`Inputs::new`]; [`Inputs::push`] and [`Inputs::effect`] do not
//! allocate. Before the oldest entry kept, u is taken as 0 (such spans are far beyond any
//! freshness limit).

use handeye_contract::vec3::V3;

/// The ring of (start time, u) entries; u holds from its start to the next entry's.
#[derive(Debug, Clone)]
pub struct Inputs {
    t: Box<[u64]>,
    u: Box<[V3]>,
    /// Index of the newest entry.
    head: usize,
    len: usize,
}

impl Inputs {
    /// A ring of `capacity` entries (at least 2). At one entry per servo cycle, it spans
    /// `capacity` cycles.
    pub fn new(capacity: usize) -> Self {
        let n = capacity.max(2);
        Self {
            t: vec![0; n].into_boxed_slice(),
            u: vec![[0.0; 3]; n].into_boxed_slice(),
            head: 0,
            len: 0,
        }
    }

    /// Forgets every input.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// u holds from `t_ns` on. A time not after the newest entry's replaces that entry's u.
    pub fn push(&mut self, t_ns: u64, u: V3) {
        let n = self.t.len();
        if self.len > 0 {
            if self.u[self.head] == u {
                return;
            }
            if t_ns <= self.t[self.head] {
                self.u[self.head] = u;
                return;
            }
            self.head = (self.head + 1) % n;
        }
        self.t[self.head] = t_ns;
        self.u[self.head] = u;
        self.len = (self.len + 1).min(n);
    }

    /// The effect of u over [t0, t1] on a double integrator at t1: (Δs, Δv) with
    /// Δv = ∫ u dt and Δs = ∫ u(τ) (t1 − τ) dτ.
    pub fn effect(&self, t0: u64, t1: u64) -> (V3, V3) {
        let (ds, dv, _) = self.effect_and_energy(t0, t1);
        (ds, dv)
    }

    /// [`Self::effect`], and ∫ u² dt per axis.
    pub fn effect_and_energy(&self, t0: u64, t1: u64) -> (V3, V3, V3) {
        let (mut ds, mut dv, mut e) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        if t1 <= t0 || self.len == 0 {
            return (ds, dv, e);
        }
        let n = self.t.len();
        let mut end = u64::MAX; // the newest entry holds on
        for k in 0..self.len {
            let i = (self.head + n - k) % n;
            let start = self.t[i];
            let a = start.max(t0);
            let b = end.min(t1);
            if b > a {
                let (ra, rb) = ((t1 - a) as f64 * 1e-9, (t1 - b) as f64 * 1e-9);
                let (len, arm) = (ra - rb, 0.5 * (ra * ra - rb * rb));
                for j in 0..3 {
                    dv[j] += self.u[i][j] * len;
                    ds[j] += self.u[i][j] * arm;
                    e[j] += self.u[i][j] * self.u[i][j] * len;
                }
            }
            if start <= t0 {
                break;
            }
            end = start;
        }
        (ds, dv, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn integrates_piecewise_constant_inputs_exactly() {
        let mut r = Inputs::new(8);
        r.push(0, [1.0, 0.0, 0.0]);
        r.push(10 * MS, [0.0, 2.0, 0.0]);
        r.push(10 * MS, [0.0, 3.0, 0.0]); // same instant: replaces
        r.push(20 * MS, [0.0, 3.0, 0.0]); // unchanged: no new entry
        let (ds, dv) = r.effect(5 * MS, 30 * MS);
        // x: u = 1 on [5, 10] ms: dv = 5e-3, ds = 5e-3 * (30 - 7.5) ms.
        assert!((dv[0] - 5e-3).abs() < 1e-15);
        assert!((ds[0] - 5e-3 * 22.5e-3).abs() < 1e-15);
        // y: u = 3 on [10, 30] ms: dv = 0.06, ds = 3 * 0.02^2 / 2.
        assert!((dv[1] - 0.06).abs() < 1e-15);
        assert!((ds[1] - 3.0 * 0.02 * 0.02 / 2.0).abs() < 1e-15);
        assert_eq!(r.effect(30 * MS, 30 * MS), ([0.0; 3], [0.0; 3]));
    }

    #[test]
    fn before_the_oldest_entry_u_is_zero() {
        let mut r = Inputs::new(2);
        for k in 0..10u64 {
            r.push(k * MS, [k as f64, 0.0, 0.0]);
        }
        // Only [8, 9] ms entries are kept: u = 8 on [8, 9), u = 9 from 9 ms.
        let (_, dv) = r.effect(0, 10 * MS);
        assert!((dv[0] - (8.0 + 9.0) * 1e-3).abs() < 1e-12, "{dv:?}");
        r.clear();
        assert_eq!(r.effect(0, 10 * MS), ([0.0; 3], [0.0; 3]));
    }
}

//! The loop's bandwidth: the speed-up of the PI loop over the configured gains that the feature
//! estimator allows, and the disturbance time constant the feed-forward's low-pass keeps apart
//! from (`docs/method.md` §3, "The loop's bandwidth", and §3a). Pure arithmetic, per cycle.

use super::Controller;
use crate::mapping::InverseMapping;
use handeye_contract::vec3::V3;

impl<M: InverseMapping> Controller<M> {
    /// The loop's speed-up α and the filter's process noise for it. The loop may run α times
    /// faster than the configured gains (`generator.max_speedup`) only while the filter follows
    /// what the loop does not model (the mapping's error, the object's motion) `speedup_separation`
    /// times faster than the loop, the camera's latency included: 1/(1/ω_f + latency) ≥
    /// separation · α · ω₀. The filter's bandwidth is raised for it by its process noise, up to
    /// `estimator.max_process_noise`; a camera whose noise or latency does not allow α > 1
    /// within that keeps the configured gains and process noise.
    /// It runs slower (α < 1, down to `generator.min_speedup`) while the filter's bandwidth at
    /// the process noise in force, ω_q, is below `slowdown_separation` · ω₀: α = ω_q /
    /// (slowdown_separation · ω₀). That is a noisy camera on a still object, whose process noise
    /// the adaptation has brought down; a moving object raises it, and α with it.
    /// Neither for a mapping that learns online (`feedforward` false); no speed-up while a
    /// dropout is bridged (`blind`).
    /// For every mapping, α is at most what the arm's stated lag allows
    /// ([`crate::generator::VelocityGenerator::lag_cap`], `generator.arm_lag_ms`) and what the
    /// ring guard has left it (`generator.ring_guard`, `ring.rs`).
    /// Returns α and the least process noise for it (0 at α ≤ 1).
    pub(super) fn speedup(&self, feedforward: bool, blind: bool) -> (f64, f64) {
        let cap = self.gen.lag_cap().min(self.ring.cap());
        let rest = (1.0f64.min(cap), 0.0);
        let t = self.timing.interval_ns() as f64 * 1e-9;
        let g = self.gen.params();
        let w0 = self.gen.natural_frequency();
        if !feedforward || t <= 0.0 || w0 <= 0.0 {
            return rest;
        }
        let slow = self.gen.slowdown_for(self.filter_bandwidth(t));
        if slow < 1.0 {
            return (slow.min(cap), 0.0);
        }
        if blind || g.max_speedup <= 1.0 {
            return rest;
        }
        let latency = self.timing.latency_ns() as f64 * 1e-9;
        let w_max = self.filter.bandwidth(self.p.estimator.max_process_noise, t);
        let reach = 1.0 / (1.0 / w_max + latency);
        let alpha = (reach / (g.speedup_separation * w0))
            .min(g.max_speedup)
            .min(cap);
        if alpha.is_nan() || alpha <= 1.0 {
            return rest;
        }
        let need = 1.0 / (1.0 / (g.speedup_separation * alpha * w0) - latency);
        let q = self.filter.process_noise_for(need, t);
        if !(q.is_finite() && need > 0.0) {
            return rest;
        }
        (alpha, q.min(self.p.estimator.max_process_noise))
    }

    /// The filter's bandwidth at the process noise in force, rad/s: that of its fastest axis
    /// (1 / the smallest disturbance time constant), infinite when an axis's filter is ideal.
    fn filter_bandwidth(&self, interval_s: f64) -> f64 {
        let tc = self.filter.disturbance_time_constant(interval_s);
        let fastest = tc[0].min(tc[1]).min(tc[2]);
        if fastest > 0.0 {
            1.0 / fastest
        } else {
            f64::INFINITY
        }
    }

    /// The time constant of the filter's disturbance estimate per axis at the measured frame
    /// interval (0 for an ideal filter), or None until the interval is measured.
    /// The feed-forward's low-pass is the larger of `estimator.feedforward_time_s` (divided by
    /// the loop's speed-up) and `feedforward_separation` times this: the feed-forward closes a
    /// loop through the mapping's error (G − I)u, with the filter's estimate of d and the
    /// low-pass as two lags in series; it must stay well slower than the estimate it feeds on
    /// (docs/method.md §3a, "Disturbance feed-forward").
    /// Until the camera's frame interval is measured (the first frames), nothing is fed
    /// forward: the filter's d is still settling from its prior then, and a mapping driven out of
    /// its training space by it does not come back (measured with `noisy-50hz.json`).
    pub(super) fn disturbance_time_constant(&self) -> Option<V3> {
        let t = self.timing.interval_ns() as f64 * 1e-9;
        (t > 0.0).then(|| self.filter.disturbance_time_constant(t))
    }
}

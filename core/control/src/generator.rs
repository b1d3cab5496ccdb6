//! The feature-space velocity generator of paper §4.1: three regimes by the feature distance
//! d(k) = |s(k) − s*|, and the PI law of eq. (6) near the target. Its output is the planned
//! feature acceleration ΔV'(k+1) / T_pi that the inverse mapping turns into a hand acceleration.
//!
//! Interpretations the paper leaves open are stated in `docs/method.md`; in short:
//! - the error is e = s − s*, and eq. (6) is applied with a minus sign (the paper's `+` would be
//!   positive feedback with this error definition);
//! - k counts PI steps of length T_pi (`pi_step_s`), not servo cycles; e(k−1), the error one PI
//!   step earlier, is projected back from the measured feature velocity: e(k−1) = e(k) − T_pi·V(k);
//! - ΔV'(k+1) = V'(k+1) − V(k) is to be achieved over one PI step, so the planned feature
//!   acceleration is A' = ΔV'/T_pi.
//!
//! Pure arithmetic: no allocation, no I/O.

use handeye_contract::vec3::{dot, norm, scale, sub, V3};

/// Generator parameters (validated by the config layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneratorParams {
    /// PI gain c1, 1/s.
    pub c1: f64,
    /// PI gain c2, dimensionless.
    pub c2: f64,
    /// Regime 1 above this distance.
    pub d1: f64,
    /// Regime 3 (PI) below this distance.
    pub d2: f64,
    /// The PI step T_pi, s.
    pub pi_step_s: f64,
    /// Planned speed cap in regimes 1–2 as a multiple of d, 1/s.
    pub approach_gain: f64,
    /// Ramp rate of the planned speed in regimes 1–2, 1/s².
    pub speed_ramp: f64,
    /// Absolute planned-speed cap, 1/s.
    pub max_feature_speed: f64,
    /// The low hand speed regime 2 slows to, m/s.
    pub low_hand_speed: f64,
    /// The maximum allowed hand speed regime 1 accelerates to, m/s.
    pub max_hand_speed: f64,
    /// The largest speed-up of the loop over the paper's gains ([`VelocityGenerator::set_speedup`]):
    /// 1 keeps eq. (6) as configured.
    pub max_speedup: f64,
    /// The loop is sped up only while the feature estimator's bandwidth is at least this many
    /// times the loop's own natural frequency.
    pub speedup_separation: f64,
    /// The smallest speed-up, at most 1: the loop may run this much slower than the configured
    /// gains ([`VelocityGenerator::set_speedup`]) while the feature estimator is slow (a noisy
    /// camera on a still object); 1 never slows it.
    pub min_speedup: f64,
    /// The loop is slowed while the feature estimator's bandwidth at the process noise in force
    /// is below this many times the loop's natural frequency: α = bandwidth / (this · ω₀).
    pub slowdown_separation: f64,
    /// The arm's velocity lag, s (the time constant of its velocity servo behind the commands;
    /// 0: not stated, an arm that realises the commands at once).
    pub arm_lag_s: f64,
    /// The loop's bandwidth times the arm's lag is kept at most this: α ≤ this / (ω₀ · lag)
    /// ([`VelocityGenerator::lag_cap`]).
    pub lag_separation: f64,
    /// Cut the loop's bandwidth when it rings: a large commanded acceleration with no mean for
    /// a second (`controller/ring.rs`).
    pub ring_guard: bool,
    /// Measure the arm's lag from its hand state and cap the bandwidth for it like a stated
    /// one (the larger of the two counts; `hand/lag.rs`).
    pub measure_arm_lag: bool,
}

impl Default for GeneratorParams {
    fn default() -> Self {
        Self {
            c1: 40.0,
            c2: 0.5,
            d1: 0.003,
            d2: 0.001,
            pi_step_s: 0.2,
            approach_gain: 2.0,
            speed_ramp: 1.0,
            max_feature_speed: 0.5,
            low_hand_speed: 0.01,
            max_hand_speed: 0.2,
            max_speedup: 2.0,
            speedup_separation: 15.0,
            min_speedup: 0.3,
            slowdown_separation: 0.3,
            arm_lag_s: 0.0,
            lag_separation: 0.3,
            ring_guard: true,
            measure_arm_lag: true,
        }
    }
}

/// The regime in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Regime {
    /// d ≥ d1: speed up toward the maximum hand speed.
    Approach = 1,
    /// d2 ≤ d < d1: slow down toward a low hand speed.
    SlowDown = 2,
    /// d < d2: PI law of eq. (6).
    Pi = 3,
}

/// One plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Regime used.
    pub regime: Regime,
    /// Planned feature velocity V'(k+1), 1/s.
    pub velocity: V3,
    /// Planned feature acceleration ΔV'(k+1)/T_pi, 1/s².
    pub accel: V3,
    /// Feature distance d(k).
    pub distance: f64,
}

/// The generator and its state (the planned speed of the last step).
#[derive(Debug, Clone)]
pub struct VelocityGenerator {
    p: GeneratorParams,
    planned_speed: f64,
    in_pi: bool,
    /// The regime of the last plan, and whether there was one since the last reset.
    regime: Regime,
    started: bool,
    /// The speed-up in force, α in [`min_speedup`, `max_speedup`]: c1 → α·c1 and T_pi → T_pi/α.
    speedup: f64,
    /// The arm's lag as measured from its hand state, s (0: none measured).
    measured_lag_s: f64,
}

impl VelocityGenerator {
    /// A generator at rest.
    pub fn new(p: GeneratorParams) -> Self {
        let mut g = Self {
            p,
            planned_speed: 0.0,
            in_pi: false,
            regime: Regime::Approach,
            started: false,
            speedup: 1.0,
            measured_lag_s: 0.0,
        };
        g.speedup = g.lag_cap().min(1.0);
        g
    }

    /// The largest speed-up an arm that lags behind the commands allows: the PI loop's
    /// bandwidth α·ω₀ times the arm's lag τ at most `lag_separation`, α ≤ lag_separation /
    /// (ω₀ · τ). On the critically damped loop (crossover at 2.06 α ω₀, 76° of phase margin on
    /// an exact plant) a first-order lag costs atan(2.06 α ω₀ τ): at 0.3 the margin is 45°, and
    /// a lag stated half its real value still leaves 25° (measured: it tracks).
    /// The lag is the larger of the stated one and the measured one ([`Self::set_measured_lag`]).
    /// Infinite when neither is known. Never below 0.01.
    pub fn lag_cap(&self) -> f64 {
        let w0 = self.natural_frequency();
        let lag = self.arm_lag_s();
        let cap = self.p.lag_separation / (w0 * lag);
        if lag > 0.0 && cap.is_finite() {
            cap.max(0.01)
        } else {
            f64::INFINITY
        }
    }

    /// The arm's lag the bandwidth is capped for, s: the larger of `arm_lag_s` and the
    /// measured lag (0: none).
    pub fn arm_lag_s(&self) -> f64 {
        self.p.arm_lag_s.max(self.measured_lag_s)
    }

    /// The arm's lag measured from its hand state, s (`hand/lag.rs`; ignored when
    /// `measure_arm_lag` is off, or not finite and positive).
    pub fn set_measured_lag(&mut self, lag_s: f64) {
        if self.p.measure_arm_lag && lag_s.is_finite() && lag_s > 0.0 {
            self.measured_lag_s = lag_s;
        }
    }

    /// The natural frequency of the PI law on an exact mapping, rad/s: with c1, c2 and T_pi it
    /// plans A' = −(c1 (1 − c2)/T_pi)·e − c1 c2·V, so ω₀ = √(c1 (1 − c2)/T_pi) (10 rad/s at
    /// the paper's gains, critically damped). 0 when c2 ≥ 1.
    pub fn natural_frequency(&self) -> f64 {
        let k = self.p.c1 * (1.0 - self.p.c2) / self.p.pi_step_s;
        if k > 0.0 {
            k.sqrt()
        } else {
            0.0
        }
    }

    /// The speed-up that an estimator of bandwidth `estimator_rad_s` allows:
    /// estimator_rad_s / (`speedup_separation` · ω₀), clamped to [1, `max_speedup`]. 1 when
    /// either is unknown (not positive or not finite).
    pub fn speedup_for(&self, estimator_rad_s: f64) -> f64 {
        let w0 = self.natural_frequency();
        let a = estimator_rad_s / (self.p.speedup_separation * w0);
        if a.is_finite() && a > 1.0 {
            a.min(self.p.max_speedup.max(1.0))
        } else {
            1.0
        }
    }

    /// The slow-down that an estimator of bandwidth `estimator_rad_s` asks for:
    /// estimator_rad_s / (`slowdown_separation` · ω₀), clamped to [`min_speedup`, 1]. 1 when
    /// either is unknown (not positive or not finite: an ideal estimator).
    pub fn slowdown_for(&self, estimator_rad_s: f64) -> f64 {
        let w0 = self.natural_frequency();
        let a = estimator_rad_s / (self.p.slowdown_separation * w0);
        if a.is_finite() && a > 0.0 && a < 1.0 {
            a.max(self.p.min_speedup.min(1.0))
        } else {
            1.0
        }
    }

    /// Runs the loop α times faster than the configured gains (α clamped to
    /// [`min_speedup`, `max_speedup`], then to at most [`Self::lag_cap`]; below 1, slower):
    /// c1 → α·c1 and T_pi → T_pi/α, which keeps the damping of eq. (6) and multiplies its
    /// bandwidth, and the approach regimes' velocity loop, by α.
    pub fn set_speedup(&mut self, alpha: f64) {
        let a = if alpha.is_finite() {
            alpha.clamp(self.p.min_speedup.min(1.0), self.p.max_speedup.max(1.0))
        } else {
            1.0
        };
        self.speedup = a.min(self.lag_cap());
    }

    /// Sets the speed-up in force as it is (the controller's, already within
    /// [`Self::set_speedup`]'s bounds and its own caps, which may be below `min_speedup`).
    pub fn set_speedup_capped(&mut self, alpha: f64, cap: f64) {
        self.set_speedup(alpha);
        if cap.is_finite() && cap < self.speedup {
            self.speedup = cap.max(0.01);
        }
    }

    /// The speed-up in force.
    pub fn speedup(&self) -> f64 {
        self.speedup
    }

    /// Parameters.
    pub fn params(&self) -> &GeneratorParams {
        &self.p
    }

    /// Forgets the planned speed (after a loss of features or a new target).
    pub fn reset(&mut self) {
        self.planned_speed = 0.0;
        self.in_pi = false;
        self.regime = Regime::Approach;
        self.started = false;
    }

    /// Plans one step. `error` = s(k) − s*, `velocity` = V(k) (measured), `hand_speed` = the
    /// dead-reckoned hand speed (m/s), `dt` = time since the previous plan (s).
    pub fn plan(&mut self, error: V3, velocity: V3, hand_speed: f64, dt: f64) -> Plan {
        let p = &self.p;
        let d = norm(error);
        let (c1, t_pi) = (p.c1 * self.speedup, p.pi_step_s / self.speedup);
        // Eq. (6): V'(k+1) = V(k) − c1 (e(k) − c2 e(k−1)), e(k−1) = e(k) − T_pi V(k).
        let e_prev = sub(error, scale(velocity, t_pi));
        let inner = sub(error, scale(e_prev, p.c2));
        let pi_plan = sub(velocity, scale(inner, c1));
        // The PI law is linear and within its range while the velocity it plans stays under the
        // planned-speed cap that regimes 1-2 respect (docs/method.md §3, "Switching").
        let pi_within = norm(pi_plan) <= p.max_feature_speed;
        // Regimes 1-2 plan a speed toward the target; they have stalled when the distance does
        // not fall although the plan is established (regime 2, or regime 1 at its proportional
        // profile): a moving object's acceleration that the feed-forward did not cancel holds
        // the relative velocity off the plan, and no position feedback there corrects it.
        let closing = dot(error, velocity) < 0.0;
        let cap = (p.approach_gain * d).min(p.max_feature_speed);
        let established = self.regime == Regime::SlowDown
            || (self.regime == Regime::Approach && self.planned_speed >= cap);
        self.in_pi = if self.in_pi {
            // Hysteresis: the PI law is left only when d reaches d1 *and* its plan is beyond the
            // speed cap, so that a disturbance (a late frame, the onset of the object's motion)
            // does not swap it for the approach law, whose gain is far lower.
            d < p.d1 || pi_within
        } else {
            d < p.d2 || (self.started && established && !closing && pi_within)
        };
        self.started = true;
        let (regime, planned) = if self.in_pi {
            self.planned_speed = norm(pi_plan);
            (Regime::Pi, pi_plan)
        } else {
            let regime = if d >= p.d1 {
                Regime::Approach
            } else {
                Regime::SlowDown
            };
            let ramp = p.speed_ramp * dt;
            let mut speed = self.planned_speed;
            match regime {
                Regime::Approach => {
                    if hand_speed < p.max_hand_speed {
                        speed += ramp;
                    }
                }
                _ => {
                    if hand_speed > p.low_hand_speed {
                        speed -= ramp;
                    }
                }
            }
            // Never below the closing speed of the regime-3 boundary (so regimes 1-2 keep
            // closing the loop whatever the hand speed or the mapping's error), never above the
            // proportional approach profile.
            let floor = (p.approach_gain * p.d2).min(cap);
            speed = speed.clamp(floor, cap);
            self.planned_speed = speed;
            // Pointed at the target: direction −e/d.
            (regime, scale(error, -speed / d))
        };
        self.regime = regime;
        let dv = sub(planned, velocity);
        Plan {
            regime,
            velocity: planned,
            accel: scale(dv, 1.0 / t_pi),
            distance: d,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gen() -> VelocityGenerator {
        VelocityGenerator::new(GeneratorParams::default())
    }

    #[test]
    fn regime_1_points_at_target_and_ramps_up() {
        let mut g = gen();
        let e = [0.1, 0.0, 0.0];
        let p1 = g.plan(e, [0.0; 3], 0.0, 0.01);
        assert_eq!(p1.regime, Regime::Approach);
        assert!(p1.velocity[0] < 0.0 && p1.velocity[1] == 0.0);
        let p2 = g.plan(e, [0.0; 3], 0.0, 0.01);
        assert!(norm(p2.velocity) > norm(p1.velocity), "speed ramps up");
        assert!((norm(p2.velocity) - 0.02).abs() < 1e-12);
    }

    #[test]
    fn regime_1_holds_speed_at_max_hand_speed() {
        let mut g = gen();
        let e = [0.0, 0.1, 0.0];
        g.plan(e, [0.0; 3], 0.0, 0.01);
        let a = g.plan(e, [0.0; 3], 0.5, 0.01);
        let b = g.plan(e, [0.0; 3], 0.5, 0.01);
        assert_eq!(norm(a.velocity), norm(b.velocity));
    }

    #[test]
    fn regime_1_speed_capped_by_distance() {
        let mut g = gen();
        let e = [0.01, 0.0, 0.0];
        // Closing (a relative velocity toward the target), so that this is not a stall.
        let v = [-1e-3, 0.0, 0.0];
        for _ in 0..1000 {
            g.plan(e, v, 0.0, 0.01);
        }
        let p = g.plan(e, v, 0.0, 0.01);
        assert_eq!(p.regime, Regime::Approach);
        assert!((norm(p.velocity) - 2.0 * 0.01).abs() < 1e-12);
    }

    #[test]
    fn regime_2_slows_down_until_low_hand_speed() {
        let mut g = gen();
        for _ in 0..100 {
            g.plan([0.1, 0.0, 0.0], [0.0; 3], 0.0, 0.01);
        }
        let e = [0.002, 0.0, 0.0];
        let v = [-1e-3, 0.0, 0.0]; // closing
        let a = g.plan(e, v, 0.1, 0.001);
        assert_eq!(a.regime, Regime::SlowDown);
        let b = g.plan(e, v, 0.1, 0.001);
        assert!(norm(b.velocity) < norm(a.velocity));
        let c = g.plan(e, v, 0.001, 0.001);
        assert_eq!(norm(c.velocity), norm(b.velocity), "holds once slow");
    }

    #[test]
    fn regime_2_never_parks_even_from_rest_or_behind_a_fast_hand() {
        // After a reset (planned speed 0), and with the hand faster than the low speed (a moving
        // object), the planned speed stays at the closing floor approach_gain * d2.
        let mut g = gen();
        // (Slowly closing; at a standstill it would be a stall, `a_stalled_regime_2_...`.)
        let e = [0.0, 0.002, 0.0];
        for _ in 0..10_000 {
            let p = g.plan(e, [0.0, -1e-5, 0.0], 0.05, 0.01);
            assert_eq!(p.regime, Regime::SlowDown);
            assert!(norm(p.velocity) >= 2.0 * 0.001 - 1e-15);
            assert!(p.velocity[1] < 0.0, "points at the target");
        }
    }

    #[test]
    fn pi_law_matches_eq6_with_projected_previous_error() {
        let mut g = gen();
        let e = [5e-4, -2e-4, 1e-4];
        let v = [1e-3, 0.0, -2e-3];
        let p = g.plan(e, v, 0.0, 0.01);
        assert_eq!(p.regime, Regime::Pi);
        for i in 0..3 {
            let e_prev = e[i] - 0.2 * v[i];
            let vp = v[i] - 40.0 * (e[i] - 0.5 * e_prev);
            assert!((p.velocity[i] - vp).abs() < 1e-15);
            assert!((p.accel[i] - (vp - v[i]) / 0.2).abs() < 1e-12);
            // Equivalent PD form: A' = −c1(1−c2)/T_pi · e − c1 c2 · V.
            let pd = -100.0 * e[i] - 20.0 * v[i];
            assert!((p.accel[i] - pd).abs() < 1e-12);
        }
    }

    #[test]
    fn a_speedup_multiplies_the_bandwidth_and_keeps_the_damping() {
        let mut g = gen();
        assert!((g.natural_frequency() - 10.0).abs() < 1e-12);
        g.set_speedup(2.0);
        assert_eq!(g.speedup(), 2.0);
        let e = [5e-4, -2e-4, 1e-4];
        let v = [1e-3, 0.0, -2e-3];
        let p = g.plan(e, v, 0.0, 0.01);
        assert_eq!(p.regime, Regime::Pi);
        for i in 0..3 {
            // ω = 20 rad/s, still critically damped: A' = −ω² e − 2ω V.
            let pd = -400.0 * e[i] - 40.0 * v[i];
            assert!(
                (p.accel[i] - pd).abs() < 1e-12,
                "{} against {pd}",
                p.accel[i]
            );
        }
        // Clamped to [min_speedup, max_speedup]; a non-finite request keeps the configured
        // gains.
        g.set_speedup(5.0);
        assert_eq!(g.speedup(), 2.0);
        g.set_speedup(0.01);
        assert_eq!(g.speedup(), g.params().min_speedup);
        g.set_speedup(f64::NAN);
        assert_eq!(g.speedup(), 1.0);
        let mut never = VelocityGenerator::new(GeneratorParams {
            min_speedup: 1.0,
            ..GeneratorParams::default()
        });
        never.set_speedup(0.3);
        assert_eq!(never.speedup(), 1.0);
    }

    #[test]
    fn a_slowdown_divides_the_bandwidth_and_keeps_the_damping() {
        let mut g = gen();
        g.set_speedup(0.5);
        assert_eq!(g.speedup(), 0.5);
        let e = [5e-4, -2e-4, 1e-4];
        let v = [1e-3, 0.0, -2e-3];
        let p = g.plan(e, v, 0.0, 0.01);
        assert_eq!(p.regime, Regime::Pi);
        for i in 0..3 {
            // ω = 5 rad/s, still critically damped: A' = −ω² e − 2ω V.
            let pd = -25.0 * e[i] - 10.0 * v[i];
            assert!(
                (p.accel[i] - pd).abs() < 1e-12,
                "{} against {pd}",
                p.accel[i]
            );
        }
    }

    #[test]
    fn the_slowdown_follows_a_slow_estimator() {
        let g = gen();
        let p = *g.params();
        // slowdown_separation × ω₀ 10 rad/s: below it the loop slows in proportion, down to
        // min_speedup; at or above it, or unknown (an ideal filter), not at all.
        let full = p.slowdown_separation * 10.0;
        assert_eq!(g.slowdown_for(full), 1.0);
        assert_eq!(g.slowdown_for(10.0 * full), 1.0);
        let half = 0.5_f64.max(p.min_speedup);
        assert!((g.slowdown_for(half * full) - half).abs() < 1e-12);
        assert_eq!(g.slowdown_for(1e-3 * full), p.min_speedup);
        for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(g.slowdown_for(w), 1.0, "{w}");
        }
        let never = VelocityGenerator::new(GeneratorParams {
            min_speedup: 1.0,
            ..p
        });
        assert_eq!(never.slowdown_for(1e-3 * full), 1.0);
    }

    #[test]
    fn an_arm_that_lags_caps_the_loops_bandwidth() {
        let p = *gen().params();
        assert_eq!(gen().lag_cap(), f64::INFINITY, "no lag stated: no cap");
        // 50 ms at ω₀ = 10 rad/s: α ≤ 0.3 / (10 · 0.05) = 0.6.
        let mut g = VelocityGenerator::new(GeneratorParams {
            arm_lag_s: 0.05,
            ..p
        });
        assert!((g.lag_cap() - 0.6).abs() < 1e-12);
        assert!((g.speedup() - 0.6).abs() < 1e-12, "from the start");
        g.set_speedup(2.0);
        assert!((g.speedup() - 0.6).abs() < 1e-12);
        g.set_speedup(0.5);
        assert_eq!(g.speedup(), 0.5);
        let slow = VelocityGenerator::new(GeneratorParams {
            arm_lag_s: 1.0,
            ..p
        });
        assert!(
            (slow.lag_cap() - 0.03).abs() < 1e-12,
            "below the slow-down's floor too"
        );
        let mut fast = VelocityGenerator::new(GeneratorParams {
            arm_lag_s: 0.01,
            ..p
        });
        assert!((fast.lag_cap() - 3.0).abs() < 1e-12);
        fast.set_speedup(2.0);
        assert_eq!(fast.speedup(), 2.0, "a 10 ms lag leaves the speed-up alone");
    }

    #[test]
    fn the_speedup_follows_the_estimators_bandwidth() {
        let g = gen();
        // separation 15 × ω₀ 10 rad/s: 150 rad/s for no speed-up, 300 for twice.
        assert_eq!(g.speedup_for(100.0), 1.0);
        assert!((g.speedup_for(225.0) - 1.5).abs() < 1e-12);
        assert_eq!(g.speedup_for(3000.0), 2.0);
        for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(g.speedup_for(w), 1.0, "{w}");
        }
        let none = VelocityGenerator::new(GeneratorParams {
            max_speedup: 1.0,
            ..GeneratorParams::default()
        });
        assert_eq!(none.speedup_for(3000.0), 1.0);
    }

    #[test]
    fn literal_per_cycle_reading_is_barely_damped() {
        // Eq. (6) with k = one 1 ms servo cycle: z^2 - (2 - a) z + (1 - a c2), a = T c1.
        let (t, c1, c2) = (1e-3, 40.0, 0.5);
        let a = t * c1;
        let (b, c) = (-(2.0 - a), 1.0 - a * c2);
        let disc: f64 = b * b - 4.0 * c;
        assert!(disc < 0.0, "complex poles");
        let r = c.sqrt();
        let theta = (-b / (2.0 * r)).acos();
        let zeta = -r.ln() / (r.ln().powi(2) + theta * theta).sqrt();
        assert!((r - 0.990).abs() < 1e-3, "|z| = {r}");
        assert!(zeta < 0.08, "damping {zeta}");
        // The chosen form, A' = -(c1 (1-c2)/T_pi) e - c1 c2 V with T_pi = 0.2 s, is critically
        // damped: s^2 + 20 s + 100 has the double root -10.
        let (kp, kd) = (c1 * (1.0 - c2) / 0.2, c1 * c2);
        assert!((kd * kd - 4.0 * kp).abs() < 1e-9);
    }

    #[test]
    fn pi_regime_is_left_only_beyond_d1_with_its_plan_over_the_speed_cap() {
        let mut g = gen();
        assert_eq!(
            g.plan([5e-4, 0.0, 0.0], [0.0; 3], 0.0, 0.01).regime,
            Regime::Pi
        );
        // A disturbance between d2 and d1 keeps the PI law...
        assert_eq!(
            g.plan([2e-3, 0.0, 0.0], [0.0; 3], 0.0, 0.01).regime,
            Regime::Pi
        );
        // ...and so does one beyond d1 while the PI law plans less than max_feature_speed
        // (here 20 * 4e-3 = 0.08 /s): the onset of an object's motion, a late frame.
        let p = g.plan([4e-3, 0.0, 0.0], [0.0; 3], 0.0, 0.01);
        assert_eq!(p.regime, Regime::Pi);
        assert!(norm(p.velocity) < 0.5);
        // One whose PI plan exceeds the cap (20 * 0.03 = 0.6 /s) hands back to the approach
        // regime, which respects it.
        let p = g.plan([0.03, 0.0, 0.0], [0.0; 3], 0.0, 0.01);
        assert_eq!(p.regime, Regime::Approach);
        assert!(norm(p.velocity) <= 0.5);
        assert_eq!(
            g.plan([2e-3, 0.0, 0.0], [-1e-2, 0.0, 0.0], 0.0, 0.01)
                .regime,
            Regime::SlowDown,
            "closing: regime 2 brakes"
        );
    }

    #[test]
    fn a_stalled_regime_2_hands_over_to_pi() {
        let mut g = gen();
        let e = [0.0, 2e-3, 0.0];
        // Closing: regime 2 keeps braking.
        assert_eq!(
            g.plan(e, [0.0, -4e-3, 0.0], 0.05, 0.01).regime,
            Regime::SlowDown
        );
        assert_eq!(
            g.plan(e, [0.0, -4e-3, 0.0], 0.05, 0.01).regime,
            Regime::SlowDown
        );
        // The distance no longer falls (a disturbance holds the relative velocity off the
        // plan): the PI law, which has position feedback, takes over.
        assert_eq!(g.plan(e, [0.0, 1e-4, 0.0], 0.05, 0.01).regime, Regime::Pi);
    }

    #[test]
    fn regime_1_from_rest_is_not_a_stall() {
        // From rest the relative velocity is 0 (not closing) and the PI plan (20 * 0.01) is
        // within the cap, yet the approach has only started: its planned speed is below the
        // proportional profile, so the approach regime keeps ramping.
        let mut g = gen();
        for _ in 0..5 {
            assert_eq!(
                g.plan([0.01, 0.0, 0.0], [0.0; 3], 0.0, 0.001).regime,
                Regime::Approach
            );
        }
    }

    #[test]
    fn an_uncancelled_disturbance_does_not_park_the_loop_at_d1() {
        // A unit double integrator with a constant acceleration r that nothing feeds forward
        // (an accelerating object): regimes 1-2, velocity loops without position feedback,
        // would hold the relative velocity r * T_pi = 0.01 /s off their plan, more than the
        // closing floor of 2e-3 /s, and sit at the d1 boundary. The loop ends in PI, at r/100.
        let (r, dt) = (0.05, 0.001);
        let mut g = gen();
        let (mut s, mut v) = ([0.02, -0.01, 0.0], [0.0; 3]);
        let mut last = None;
        for _ in 0..30_000 {
            let plan = g.plan(s, v, norm(v), dt);
            for i in 0..3 {
                v[i] += (plan.accel[i] + if i == 0 { r } else { 0.0 }) * dt;
                s[i] += v[i] * dt;
            }
            last = Some(plan.regime);
        }
        assert_eq!(last, Some(Regime::Pi));
        assert!(
            (norm(s) - r / 100.0).abs() < 1e-6,
            "final error {}",
            norm(s)
        );
    }

    #[test]
    fn pi_law_is_zero_at_target_at_rest() {
        let mut g = gen();
        let p = g.plan([0.0; 3], [0.0; 3], 0.0, 0.01);
        assert_eq!(p.accel, [0.0; 3]);
    }

    #[test]
    fn closed_loop_on_ideal_double_integrator_converges() {
        // Feature = position of a unit double integrator; ideal mapping.
        let mut g = gen();
        let (mut s, mut v) = ([0.05, -0.03, 0.02], [0.0; 3]);
        let dt = 0.01;
        for _ in 0..1000 {
            let plan = g.plan(s, v, norm(v), dt);
            for i in 0..3 {
                v[i] += plan.accel[i] * dt;
                s[i] += v[i] * dt;
            }
        }
        assert!(norm(s) < 1e-8, "final error {}", norm(s));
    }
}

//! The simulated arm: a 3-DOF Cartesian (purely translating) manipulator driven by end-effector
//! acceleration commands, as in the paper, where the camera's acceleration equals the hand's.
//!
//! It exists so that the plant enforces its own limits whatever the controller sends: the
//! applied acceleration and the speed are norm-limited, the hand never leaves its workspace box,
//! and without a usable command it brakes to rest instead of coasting on.
//!
//! Two models:
//! - [`Arm`], the ideal arm (and the reference model of the hardware adapter template): it
//!   realises every applied acceleration exactly, and brakes at `max_accel`;
//! - [`SimArm`], the simulation's arm, which is [`Arm`] exactly with its defaults and can be made
//!   realistic (`[arm]` keys, `config/README.md`; `docs/method.md` §8): a velocity servo with a
//!   first-order lag, a gain error on the realised acceleration and a braking rate of its own
//!   ([`ArmDynamics`]); fed by [`ArmInput`], the arm's own controller, which steps at its own
//!   (lower) rate, takes the newest command or the average since its last step, and sees each
//!   command after a random delay (jitter). The plant-process stalls are in [`crate::stall`].
//!
//! The arm's true state (position, velocity) is [`SimArm::position`] and [`SimArm::velocity`]:
//! what the ground truth reports and what a measured hand state would report.

use handeye_config::plant::{ArmConfig, CommandRule};
use handeye_contract::vec3::{self, V3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Speeds below this (m/s) count as zero when braking, so that rounding cannot leave a
/// residual velocity that takes one more step to remove.
const REST_EPSILON: f64 = 1e-12;

/// The random streams of the arm (ChaCha8 stream ids of the one `arm.seed`).
pub mod stream {
    /// Command jitter: one draw per physics step.
    pub const JITTER: u64 = 0;
    /// Random stalls: one draw per physics step outside a stall.
    pub const STALL: u64 = 1;
}

/// A ChaCha8 generator of `seed` on stream `stream`.
pub fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// The arm's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits {
    /// Norm limit on acceleration (and braking rate of the ideal arm), m/s².
    pub max_accel: f64,
    /// Norm limit on speed, m/s.
    pub max_speed: f64,
    /// Workspace lower corner, m.
    pub workspace_min: V3,
    /// Workspace upper corner, m.
    pub workspace_max: V3,
}

impl ArmLimits {
    /// The limits of a validated `[arm]`.
    pub fn from_config(cfg: &ArmConfig) -> Self {
        Self {
            max_accel: cfg.max_accel,
            max_speed: cfg.max_speed,
            workspace_min: cfg.workspace_min,
            workspace_max: cfg.workspace_max,
        }
    }
}

/// How a non-ideal arm realises what it is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmDynamics {
    /// Time constant of the velocity servo, s (0: the hand velocity is the servo's reference).
    pub velocity_lag_s: f64,
    /// Factor on the realised acceleration (1 + `arm.accel_gain_error`).
    pub accel_gain: f64,
    /// Braking rate when resting, m/s² (None: `max_accel`).
    pub braking_accel: Option<f64>,
}

impl ArmDynamics {
    /// The ideal arm: no lag, no gain error, braking at `max_accel`.
    pub const IDEAL: Self = Self {
        velocity_lag_s: 0.0,
        accel_gain: 1.0,
        braking_accel: None,
    };

    /// The dynamics of a validated `[arm]`.
    pub fn from_config(cfg: &ArmConfig) -> Self {
        Self {
            velocity_lag_s: cfg.velocity_lag_ms / 1000.0,
            accel_gain: 1.0 + cfg.accel_gain_error,
            braking_accel: (cfg.braking_accel > 0.0).then_some(cfg.braking_accel),
        }
    }
}

/// One step of a velocity reference `v` under `command` (see [`Arm::step`]): |a| is clamped to
/// `max_accel`, scaled by the gain, v += a·dt and |v| clamped to `max_speed`; without a usable
/// command the speed falls by the braking rate · dt toward exactly zero.
fn servo_step(v: V3, l: &ArmLimits, d: &ArmDynamics, dt: f64, command: Option<V3>) -> V3 {
    match command.filter(|a| vec3::is_finite(*a)) {
        Some(a) => {
            let mut a = vec3::clamp_norm(a, l.max_accel);
            if d.accel_gain != 1.0 {
                a = vec3::scale(a, d.accel_gain);
            }
            vec3::clamp_norm(vec3::add(v, vec3::scale(a, dt)), l.max_speed)
        }
        None => {
            let speed = vec3::norm(v);
            let dv = d.braking_accel.unwrap_or(l.max_accel) * dt;
            if speed <= dv + REST_EPSILON {
                [0.0; 3]
            } else {
                vec3::scale(v, (speed - dv) / speed)
            }
        }
    }
}

/// Clamps `p` into the workspace and zeroes the components of `v` (and of `also`) that push
/// outward at a face.
fn clamp_to_workspace(p: &mut V3, v: &mut V3, mut also: Option<&mut V3>, l: &ArmLimits) {
    for i in 0..3 {
        let out = if p[i] <= l.workspace_min[i] {
            p[i] = l.workspace_min[i];
            -1.0
        } else if p[i] >= l.workspace_max[i] {
            p[i] = l.workspace_max[i];
            1.0
        } else {
            continue;
        };
        if v[i] * out > 0.0 {
            v[i] = 0.0;
        }
        if let Some(w) = also.as_deref_mut() {
            if w[i] * out > 0.0 {
                w[i] = 0.0;
            }
        }
    }
}

/// The ideal arm: hand position and velocity, integrated with semi-implicit Euler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    /// Hand position, m, base frame.
    pub p: V3,
    /// Hand velocity, m/s, base frame.
    pub v: V3,
    /// Limits.
    pub limits: ArmLimits,
}

impl Arm {
    /// An arm at rest at the configured start (its limits from the configuration; the
    /// non-ideal keys are [`SimArm`]'s).
    pub fn new(cfg: &ArmConfig) -> Self {
        Self {
            p: cfg.start,
            v: [0.0; 3],
            limits: ArmLimits::from_config(cfg),
        }
    }

    /// True when the hand is not moving.
    pub fn at_rest(&self) -> bool {
        self.v == [0.0; 3]
    }

    /// Advances by `dt` seconds.
    ///
    /// With `Some(a)`: |a| is clamped to `max_accel`, v += a·dt, |v| is clamped to `max_speed`,
    /// p += v·dt. With `None` (no usable command), the speed falls by `max_accel·dt` per step
    /// toward zero along the current direction of motion and stops exactly at zero. A non-finite
    /// `a` is treated as `None`. Finally the position is clamped into the workspace and any
    /// velocity component pushing outward at a face is zeroed.
    pub fn step(&mut self, dt: f64, command: Option<V3>) {
        let l = self.limits;
        self.v = servo_step(self.v, &l, &ArmDynamics::IDEAL, dt, command);
        self.p = vec3::add(self.p, vec3::scale(self.v, dt));
        clamp_to_workspace(&mut self.p, &mut self.v, None, &l);
    }
}

/// The simulation's arm: a velocity servo whose reference integrates the realised acceleration
/// commands, and a hand that follows the reference with a first-order lag. With
/// [`ArmDynamics::IDEAL`] it is [`Arm`] exactly (the same floating-point operations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArm {
    /// Hand position (true), m, base frame.
    pub p: V3,
    /// Hand velocity (true), m/s, base frame.
    pub v: V3,
    /// The servo's velocity reference, m/s, base frame (= `v` without lag).
    pub v_ref: V3,
    /// Limits.
    pub limits: ArmLimits,
    /// Lag, gain error, braking rate.
    pub dynamics: ArmDynamics,
}

impl SimArm {
    /// An arm at rest at the configured start, with the configured dynamics.
    pub fn new(cfg: &ArmConfig) -> Self {
        Self {
            p: cfg.start,
            v: [0.0; 3],
            v_ref: [0.0; 3],
            limits: ArmLimits::from_config(cfg),
            dynamics: ArmDynamics::from_config(cfg),
        }
    }

    /// The hand's true position, m, base frame.
    pub fn position(&self) -> V3 {
        self.p
    }

    /// The hand's true velocity, m/s, base frame.
    pub fn velocity(&self) -> V3 {
        self.v
    }

    /// True when the hand is not moving (and its servo asks for no motion).
    pub fn at_rest(&self) -> bool {
        self.v == [0.0; 3] && self.v_ref == [0.0; 3]
    }

    /// Advances by `dt` seconds with `command` (None, or a non-finite one: brake).
    ///
    /// The reference steps as [`Arm::step`] does, except that the applied acceleration is
    /// scaled by `accel_gain` after the `max_accel` clamp and that braking is at
    /// `braking_accel`. The hand velocity then follows it: v += (v_ref − v)·(1 − exp(−dt/τ))
    /// (exactly v = v_ref without lag; within 1e-12 m/s it snaps to it), and p += v·dt. Both
    /// speeds stay within `max_speed` (v is a convex combination of the two). Finally the
    /// position is clamped into the workspace and velocity components (of both) pushing
    /// outward at a face are zeroed.
    pub fn step(&mut self, dt: f64, command: Option<V3>) {
        let (l, d) = (self.limits, self.dynamics);
        self.v_ref = servo_step(self.v_ref, &l, &d, dt, command);
        if d.velocity_lag_s > 0.0 {
            let gap = vec3::sub(self.v_ref, self.v);
            if vec3::norm(gap) <= REST_EPSILON {
                self.v = self.v_ref;
            } else {
                let alpha = 1.0 - (-dt / d.velocity_lag_s).exp();
                self.v = vec3::add(self.v, vec3::scale(gap, alpha));
            }
        } else {
            self.v = self.v_ref;
        }
        self.p = vec3::add(self.p, vec3::scale(self.v, dt));
        clamp_to_workspace(&mut self.p, &mut self.v, Some(&mut self.v_ref), &l);
    }
}

/// The arm's own controller, between the watchdog and the servo: it delays each physics
/// step's decision by the command jitter, and steps at its own rate, holding in between the
/// newest decision or the average since its last step (`arm.command_rule`). With the defaults
/// (every physics step, no jitter) it passes each decision through unchanged. No allocation
/// after [`ArmInput::new`].
#[derive(Debug, Clone)]
pub struct ArmInput {
    /// Physics steps per controller step (1: every step).
    every: u64,
    rule: CommandRule,
    max_accel: f64,
    /// Largest jitter, whole physics steps.
    jitter_steps: u64,
    /// Decisions in flight: (physics step at which it arrives, decision), in order received.
    in_flight: VecDeque<(u64, Option<V3>)>,
    /// The newest decision that has arrived.
    arrived: Option<V3>,
    /// Sum and count of the accelerations arrived at each physics step since the last
    /// controller step (rule "average").
    sum: V3,
    count: u32,
    /// What the servo is given until the next controller step.
    held: Option<V3>,
    rng: ChaCha8Rng,
}

impl PartialEq for ArmInput {
    fn eq(&self, o: &Self) -> bool {
        self.every == o.every
            && self.rule == o.rule
            && self.in_flight == o.in_flight
            && self.arrived == o.arrived
            && self.held == o.held
            && self.sum == o.sum
            && self.count == o.count
    }
}

impl ArmInput {
    /// The controller of a validated `[arm]` on a `physics_rate_hz` plant.
    pub fn new(cfg: &ArmConfig, physics_rate_hz: f64) -> Self {
        let jitter_steps = (cfg.command_jitter_ms * 1e-3 * physics_rate_hz + 1e-9).floor() as u64;
        Self {
            every: cfg.control_every(physics_rate_hz),
            rule: cfg.command_rule,
            max_accel: cfg.max_accel,
            jitter_steps,
            in_flight: VecDeque::with_capacity(jitter_steps as usize + 2),
            arrived: None,
            sum: [0.0; 3],
            count: 0,
            held: None,
            rng: rng(cfg.seed, stream::JITTER),
        }
    }

    /// Physics steps per step of the arm's controller.
    pub fn every(&self) -> u64 {
        self.every
    }

    /// What the servo applies at physics step `k`, given the watchdog's `decision` of that step
    /// (None: brake). Call once per physics step, in order.
    ///
    /// 1. Jitter: the decision arrives at step k + d, d drawn uniformly from the whole numbers
    ///    0 ..= J (J: the jitter in physics steps, rounded down); of those that have arrived by step k, the one received last is taken and
    ///    every one received before it is dropped (never applied).
    /// 2. At a controller step (k a multiple of `every`) the held command becomes the newest
    ///    arrived decision ("newest"), or the mean of the accelerations arrived at each physics
    ///    step since the previous controller step, each clamped to `max_accel` ("average"; None
    ///    when the newest arrived decision is to rest, or when none was an acceleration);
    ///    between controller steps the held command is applied unchanged.
    pub fn next(&mut self, k: u64, decision: Option<V3>) -> Option<V3> {
        if self.every == 1 && self.jitter_steps == 0 {
            return decision;
        }
        if self.jitter_steps > 0 {
            let delay = self.rng.random_range(0..=self.jitter_steps);
            if self.in_flight.len() == self.in_flight.capacity() {
                // Cannot happen (each entry arrives within the jitter); keep the newest.
                self.in_flight.pop_front();
            }
            self.in_flight.push_back((k + delay, decision));
            if let Some(i) = self.in_flight.iter().rposition(|e| e.0 <= k) {
                self.arrived = self.in_flight[i].1;
                self.in_flight.drain(..=i);
            }
        } else {
            self.arrived = decision;
        }
        if let Some(a) = self.arrived.filter(|a| vec3::is_finite(*a)) {
            self.sum = vec3::add(self.sum, vec3::clamp_norm(a, self.max_accel));
            self.count += 1;
        }
        if k.is_multiple_of(self.every) {
            self.held = match self.rule {
                CommandRule::Newest => self.arrived,
                CommandRule::Average => match self.arrived {
                    Some(_) if self.count > 0 => {
                        Some(vec3::scale(self.sum, 1.0 / f64::from(self.count)))
                    }
                    _ => None,
                },
            };
            self.sum = [0.0; 3];
            self.count = 0;
        }
        self.held
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> Arm {
        Arm {
            p: [0.0; 3],
            v: [0.0; 3],
            limits: ArmLimits {
                max_accel: 3.0,
                max_speed: 0.5,
                workspace_min: [-1.0; 3],
                workspace_max: [1.0; 3],
            },
        }
    }

    const DT: f64 = 1e-3;

    #[test]
    fn rest_reaches_exactly_zero_without_reversing() {
        for v0 in [
            [0.3, -0.2, 0.1],
            [0.3, 0.0, 0.0],
            [0.5, 0.0, 0.0],
            [0.0031, 0.0, 0.0],
            [0.003, 0.0, 0.0],
        ] {
            let mut a = arm();
            a.v = v0;
            let speed = vec3::norm(v0);
            let expected = (speed / (a.limits.max_accel * DT) - 1e-9).ceil() as usize;
            let mut steps = 0;
            while !a.at_rest() {
                let before = a.v;
                a.step(DT, None);
                steps += 1;
                for (now, was) in a.v.iter().zip(before) {
                    // Never reverses: each component keeps its sign (or becomes zero) and shrinks.
                    assert!(now * was >= 0.0, "{v0:?} reversed at step {steps}");
                    assert!(now.abs() <= was.abs());
                }
                assert!(
                    steps <= expected,
                    "{v0:?}: still moving after {steps} steps"
                );
            }
            assert_eq!(steps, expected, "{v0:?}");
            // Stays at rest.
            a.step(DT, None);
            assert!(a.at_rest());
        }
    }

    #[test]
    fn non_finite_command_brakes() {
        let mut a = arm();
        a.v = [0.1, 0.0, 0.0];
        a.step(DT, Some([f64::NAN, 0.0, 0.0]));
        assert!((a.v[0] - (0.1 - 3.0 * DT)).abs() < 1e-12);
        a.step(DT, Some([f64::INFINITY, 0.0, 0.0]));
        assert!((a.v[0] - (0.1 - 6.0 * DT)).abs() < 1e-12);
    }

    #[test]
    fn acceleration_and_speed_are_norm_limited() {
        let mut a = arm();
        a.step(DT, Some([30.0, 40.0, 0.0]));
        // |a| clamped to 3: a = (1.8, 2.4, 0).
        assert!((a.v[0] - 1.8 * DT).abs() < 1e-12 && (a.v[1] - 2.4 * DT).abs() < 1e-12);
        assert!(
            (a.p[0] - 1.8 * DT * DT).abs() < 1e-15,
            "semi-implicit Euler"
        );
        for _ in 0..2000 {
            a.step(DT, Some([3.0, 3.0, 3.0]));
            assert!(vec3::norm(a.v) <= 0.5 + 1e-12);
        }
        assert!((vec3::norm(a.v) - 0.5).abs() < 1e-9 || a.p.iter().any(|x| x.abs() >= 1.0));
    }

    #[test]
    fn workspace_clamps_position_and_outward_velocity() {
        let mut a = arm();
        a.p = [0.9995, 0.0, -0.9995];
        a.v = [0.5, 0.1, -0.6];
        a.limits.max_speed = 1.0;
        a.step(DT, Some([0.0; 3]));
        assert_eq!(a.p[0], 1.0);
        assert_eq!(a.v[0], 0.0);
        assert_eq!(a.p[2], -1.0);
        assert_eq!(a.v[2], 0.0);
        assert!((a.v[1] - 0.1).abs() < 1e-12, "tangential velocity kept");
        // Pushing further out keeps it on the face; pulling back in works.
        a.step(DT, Some([3.0, 0.0, 0.0]));
        assert_eq!(a.p[0], 1.0);
        assert_eq!(a.v[0], 0.0);
        a.step(DT, Some([-3.0, 0.0, 0.0]));
        assert!(a.p[0] < 1.0 && a.v[0] < 0.0);
        for _ in 0..100_000 {
            a.step(DT, Some([3.0, -3.0, 3.0]));
            assert!((0..3).all(|i| a.p[i] >= -1.0 && a.p[i] <= 1.0));
        }
    }

    // ---- The non-ideal arm (SimArm, ArmInput). Deterministic time: dt = 1 ms steps. ----

    use handeye_config::plant::{PlantConfig, RawArm};

    /// A validated `[arm]` from TOML lines (physics at 1 kHz).
    fn arm_cfg(toml: &str) -> ArmConfig {
        PlantConfig::from_toml_str(&format!("[arm]\n{toml}"), "t", &Default::default())
            .unwrap()
            .arm
    }

    fn sim_arm(toml: &str) -> SimArm {
        let mut a = SimArm::new(&arm_cfg(toml));
        a.limits = arm().limits;
        a
    }

    #[test]
    fn with_the_defaults_the_sim_arm_is_the_ideal_arm_bit_for_bit() {
        let cfg = arm_cfg("");
        assert!(cfg.is_ideal());
        assert_eq!(RawArm::default().braking_accel, 0.0);
        let (mut ideal, mut sim) = (Arm::new(&cfg), SimArm::new(&cfg));
        let mut input = ArmInput::new(&cfg, 1000.0);
        let mut x = 0.3f64;
        for k in 0..20_000u64 {
            // A deterministic mix of accelerations, gaps and non-finite values.
            x = (x * 3.7 + 0.1).fract();
            let c = match k % 700 {
                0..=399 => Some([6.0 * x - 3.0, 2.0 - 4.0 * x, (k as f64 * 0.01).sin()]),
                400..=409 => Some([f64::NAN, 0.0, 0.0]),
                _ => None,
            };
            let applied = input.next(k, c);
            // (Compared as text: NaN is not equal to itself.)
            assert_eq!(
                format!("{applied:?}"),
                format!("{c:?}"),
                "the defaults pass every decision through"
            );
            ideal.step(DT, c);
            sim.step(DT, applied);
            assert_eq!((sim.p, sim.v), (ideal.p, ideal.v), "step {k}");
            assert_eq!(sim.v_ref, sim.v);
        }
    }

    #[test]
    fn the_velocity_lag_is_a_first_order_step_response_with_its_time_constant() {
        let mut a = sim_arm("velocity_lag_ms = 10.0");
        assert_eq!(a.dynamics.velocity_lag_s, 0.01);
        // A velocity step of the reference (then zero acceleration: the reference holds).
        a.v_ref = [0.1, 0.0, -0.05];
        let mut crossed = None;
        for n in 1..=100u32 {
            a.step(DT, Some([0.0; 3]));
            let expected = 1.0 - (-(f64::from(n)) * DT / 0.01).exp();
            assert!(
                (a.v[0] - 0.1 * expected).abs() < 1e-12,
                "step {n}: {:?}",
                a.v
            );
            assert!((a.v[2] + 0.05 * expected).abs() < 1e-12);
            if crossed.is_none() && a.v[0] >= 0.1 * (1.0 - (-1.0f64).exp()) - 1e-12 {
                crossed = Some(n);
            }
        }
        // 63.2 % of the step after exactly one time constant (10 steps of 1 ms).
        assert_eq!(crossed, Some(10));
        assert!(a.v[0] < 0.1 && 0.1 - a.v[0] < 1e-5, "settled after 10 τ");
        // Position is the integral of the lagged velocity.
        assert!(a.p[0] < 0.1 * 100.0 * DT);
    }

    #[test]
    fn the_gain_error_scales_the_realised_acceleration_after_the_clamp() {
        let mut a = sim_arm("accel_gain_error = 0.1");
        for _ in 0..100 {
            a.step(DT, Some([1.0, 0.0, 0.0]));
        }
        // 100 ms at 1.1 × 1 m/s².
        assert!((a.v[0] - 0.11).abs() < 1e-12, "{:?}", a.v);
        let mut b = sim_arm("accel_gain_error = -0.2");
        b.step(DT, Some([30.0, 40.0, 0.0]));
        // Clamped to 3 m/s², then 0.8 × 3 = 2.4 m/s² along (0.6, 0.8).
        assert!((vec3::norm(b.v) - 2.4 * DT).abs() < 1e-15, "{:?}", b.v);
        // Braking is not scaled: 0.11 m/s at 3 m/s² stops in ceil(0.11 / 0.003) = 37 steps.
        let mut steps = 0;
        while !a.at_rest() {
            a.step(DT, None);
            steps += 1;
        }
        assert_eq!(steps, 37);
    }

    #[test]
    fn the_arm_brakes_at_its_own_rate() {
        for (toml, rate) in [
            ("", 3.0),
            ("braking_accel = 6.0", 6.0),
            ("braking_accel = 1.5", 1.5),
        ] {
            let mut a = sim_arm(toml);
            a.v = [0.0, 0.3, 0.0];
            a.v_ref = a.v;
            let mut steps = 0;
            while !a.at_rest() {
                let before = a.v[1];
                a.step(DT, None);
                steps += 1;
                if !a.at_rest() {
                    assert!((before - a.v[1] - rate * DT).abs() < 1e-12, "{toml}");
                }
                assert!(steps < 1000);
            }
            assert_eq!(steps, (0.3 / (rate * DT) - 1e-9).ceil() as u32, "{toml}");
        }
        // With a lag, the hand follows the braking reference and still comes exactly to rest.
        let mut a = sim_arm("braking_accel = 6.0\nvelocity_lag_ms = 10.0");
        a.v = [0.3, 0.0, 0.0];
        a.v_ref = a.v;
        for _ in 0..1000 {
            a.step(DT, None);
        }
        assert!(a.at_rest(), "{:?} {:?}", a.v, a.v_ref);
    }

    #[test]
    fn the_arms_controller_holds_its_command_between_its_steps() {
        // 250 Hz on a 1 kHz plant: a new command every 4 physics steps.
        let cmd = |k: u64| Some([k as f64 * 0.01, -(k as f64) * 0.02, 0.5]);
        let mut newest = ArmInput::new(&arm_cfg("control_rate_hz = 250.0"), 1000.0);
        let mut average = ArmInput::new(
            &arm_cfg("control_rate_hz = 250.0\ncommand_rule = \"average\""),
            1000.0,
        );
        assert_eq!(newest.every(), 4);
        for k in 0..40u64 {
            let held = k - k % 4;
            assert_eq!(newest.next(k, cmd(k)), cmd(held), "newest, step {k}");
            // Average: the mean of the commands of steps held-3 ..= held (fewer at the start).
            let from = held.saturating_sub(3);
            let n = (held - from + 1) as f64;
            let mean = [
                (from..=held).map(|j| j as f64 * 0.01).sum::<f64>() / n,
                (from..=held).map(|j| -(j as f64) * 0.02).sum::<f64>() / n,
                0.5,
            ];
            let got = average.next(k, cmd(k)).unwrap();
            assert!(
                (0..3).all(|i| (got[i] - mean[i]).abs() < 1e-12),
                "average, step {k}: {got:?} vs {mean:?}"
            );
        }
        // A rest at a controller step rests the arm for the whole period, whatever came before.
        assert_eq!(average.next(40, None), None);
        assert_eq!(average.next(41, cmd(41)), None);
        // The average clamps each command to max_accel before averaging.
        let mut a = ArmInput::new(
            &arm_cfg("control_rate_hz = 500.0\ncommand_rule = \"average\""),
            1000.0,
        );
        a.next(0, Some([0.0; 3]));
        a.next(1, Some([300.0, 0.0, 0.0]));
        assert_eq!(a.next(2, Some([3.0, 0.0, 0.0])), Some([3.0, 0.0, 0.0]));
    }

    #[test]
    fn jitter_delays_each_command_within_its_bound_in_order_and_deterministically() {
        let cfg = arm_cfg("command_jitter_ms = 5.0\nseed = 7");
        let run = || {
            let mut input = ArmInput::new(&cfg, 1000.0);
            (0..5000u64)
                .map(|k| input.next(k, Some([k as f64, 0.0, 0.0])))
                .collect::<Vec<_>>()
        };
        let out = run();
        assert_eq!(out, run(), "same seed, same delays");
        let mut last = None;
        let mut delays = [0u32; 6];
        for (k, o) in out.iter().enumerate() {
            let Some(a) = o else {
                assert!(k < 5, "nothing has arrived only at the very start ({k})");
                continue;
            };
            let sent = a[0] as usize;
            assert!(
                sent <= k && k - sent <= 5,
                "step {k}: command of step {sent}"
            );
            assert!(
                last.is_none_or(|l| sent >= l),
                "never an older command after a newer one"
            );
            last = Some(sent);
            delays[k - sent] += 1;
        }
        // Every delay from 0 to 5 ms occurs.
        assert!(delays.iter().all(|&n| n > 0), "{delays:?}");
        let other = ArmInput::new(&arm_cfg("command_jitter_ms = 5.0\nseed = 8"), 1000.0);
        let mut other = other;
        let out2: Vec<_> = (0..5000u64)
            .map(|k| other.next(k, Some([k as f64, 0.0, 0.0])))
            .collect();
        assert_ne!(out, out2, "another seed, other delays");
    }
}

//! The simulated arm: a 3-DOF Cartesian (purely translating) manipulator driven by end-effector
//! acceleration commands, as in the paper, where the camera's acceleration equals the hand's.
//!
//! It exists so that the plant enforces its own limits whatever the controller sends: the
//! applied acceleration and the speed are norm-limited, the hand never leaves its workspace box,
//! and without a usable command it brakes to rest at its maximum deceleration instead of
//! coasting on.

use handeye_config::plant::ArmConfig;
use handeye_contract::vec3::{self, V3};

/// Speeds below this (m/s) count as zero when braking, so that rounding cannot leave a
/// residual velocity that takes one more step to remove.
const REST_EPSILON: f64 = 1e-12;

/// The arm's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits {
    /// Norm limit on acceleration (and braking rate), m/s².
    pub max_accel: f64,
    /// Norm limit on speed, m/s.
    pub max_speed: f64,
    /// Workspace lower corner, m.
    pub workspace_min: V3,
    /// Workspace upper corner, m.
    pub workspace_max: V3,
}

/// Hand position and velocity, integrated with semi-implicit Euler.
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
    /// An arm at rest at the configured start.
    pub fn new(cfg: &ArmConfig) -> Self {
        Self {
            p: cfg.start,
            v: [0.0; 3],
            limits: ArmLimits {
                max_accel: cfg.max_accel,
                max_speed: cfg.max_speed,
                workspace_min: cfg.workspace_min,
                workspace_max: cfg.workspace_max,
            },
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
        match command.filter(|a| vec3::is_finite(*a)) {
            Some(a) => {
                let a = vec3::clamp_norm(a, l.max_accel);
                self.v = vec3::clamp_norm(vec3::add(self.v, vec3::scale(a, dt)), l.max_speed);
            }
            None => {
                let speed = vec3::norm(self.v);
                let dv = l.max_accel * dt;
                if speed <= dv + REST_EPSILON {
                    self.v = [0.0; 3];
                } else {
                    self.v = vec3::scale(self.v, (speed - dv) / speed);
                }
            }
        }
        self.p = vec3::add(self.p, vec3::scale(self.v, dt));
        for i in 0..3 {
            if self.p[i] <= l.workspace_min[i] {
                self.p[i] = l.workspace_min[i];
                if self.v[i] < 0.0 {
                    self.v[i] = 0.0;
                }
            } else if self.p[i] >= l.workspace_max[i] {
                self.p[i] = l.workspace_max[i];
                if self.v[i] > 0.0 {
                    self.v[i] = 0.0;
                }
            }
        }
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
}

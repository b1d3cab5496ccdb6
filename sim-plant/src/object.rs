//! The tracked object's trajectory: where the stick's feature point is at simulation time t.
//!
//! The paper's object translates only (§2); its scenarios are a static object, constant
//! velocity, variable velocity and an object that leaves the training space (Fig. 5). The
//! trajectory is a pure function of simulation time, so runs are reproducible.

use handeye_config::plant::{Motion, ObjectConfig};
use handeye_contract::vec3::{self, V3};

/// The object's trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Position at t = 0 (home + initial_offset), m.
    pub start: V3,
    /// Motion kind.
    pub motion: Motion,
    /// Motion start delay, s.
    pub start_delay_s: f64,
    /// Velocity of the constant-velocity motions, m/s.
    pub velocity: V3,
    /// Sinusoid amplitude per axis, m.
    pub amplitude: V3,
    /// Sinusoid frequency, Hz.
    pub frequency_hz: f64,
    /// Waypoints [t, dx, dy, dz] of the waypoints motion (t strictly increasing, > 0).
    pub waypoints: Vec<[f64; 4]>,
}

impl Trajectory {
    /// The trajectory of a validated configuration.
    pub fn new(cfg: &ObjectConfig) -> Self {
        Self {
            start: cfg.start_position(),
            motion: cfg.motion,
            start_delay_s: cfg.start_delay_s,
            velocity: cfg.velocity,
            amplitude: cfg.amplitude,
            frequency_hz: cfg.frequency_hz,
            waypoints: cfg.waypoints.clone(),
        }
    }

    /// The waypoint leg at motion time `tm` > 0: (t0, offset0, t1, offset1), or the held last
    /// offset (t1 = None). Linear search: trajectories are short and this is no hot path of the
    /// daemon (the plant evaluates it once per frame).
    fn leg(&self, tm: f64) -> (f64, V3, Option<(f64, V3)>) {
        let mut t0 = 0.0;
        let mut p0 = [0.0; 3];
        for w in &self.waypoints {
            let p1 = [w[1], w[2], w[3]];
            if tm < w[0] {
                return (t0, p0, Some((w[0], p1)));
            }
            t0 = w[0];
            p0 = p1;
        }
        (t0, p0, None)
    }

    /// Feature-point position at simulation time `t` (s), m, base frame.
    pub fn position(&self, t: f64) -> V3 {
        let tm = t - self.start_delay_s;
        if tm <= 0.0 {
            return self.start;
        }
        let offset = match self.motion {
            Motion::Static => [0.0; 3],
            Motion::ConstantVelocity | Motion::LeaveTrainingSpace => vec3::scale(self.velocity, tm),
            Motion::Sinusoidal => {
                let s = (2.0 * std::f64::consts::PI * self.frequency_hz * tm).sin();
                vec3::scale(self.amplitude, s)
            }
            Motion::Waypoints => match self.leg(tm) {
                (t0, p0, Some((t1, p1))) => {
                    let a = (tm - t0) / (t1 - t0);
                    vec3::add(p0, vec3::scale(vec3::sub(p1, p0), a))
                }
                (_, p, None) => p,
            },
        };
        vec3::add(self.start, offset)
    }

    /// Feature-point velocity at simulation time `t`, m/s (analytic; for tests and checks).
    pub fn velocity_at(&self, t: f64) -> V3 {
        let tm = t - self.start_delay_s;
        if tm <= 0.0 {
            return [0.0; 3];
        }
        match self.motion {
            Motion::Static => [0.0; 3],
            Motion::ConstantVelocity | Motion::LeaveTrainingSpace => self.velocity,
            Motion::Sinusoidal => {
                let w = 2.0 * std::f64::consts::PI * self.frequency_hz;
                vec3::scale(self.amplitude, w * (w * tm).cos())
            }
            Motion::Waypoints => match self.leg(tm) {
                (t0, p0, Some((t1, p1))) => vec3::scale(vec3::sub(p1, p0), 1.0 / (t1 - t0)),
                (_, _, None) => [0.0; 3],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj(motion: Motion, delay: f64) -> Trajectory {
        Trajectory {
            start: [0.3, -0.5, 0.8],
            motion,
            start_delay_s: delay,
            velocity: [0.02, 0.015, -0.01],
            amplitude: [0.05, 0.05, 0.02],
            frequency_hz: 0.1,
            waypoints: vec![[2.0, 0.02, 0.0, 0.0], [4.0, 0.02, 0.04, -0.02]],
        }
    }

    fn close(a: V3, b: V3) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
    }

    #[test]
    fn static_never_moves() {
        let t = traj(Motion::Static, 0.0);
        for s in [0.0, 1.0, 1e4] {
            assert_eq!(t.position(s), t.start);
            assert_eq!(t.velocity_at(s), [0.0; 3]);
        }
    }

    #[test]
    fn constant_velocity_after_delay() {
        for m in [Motion::ConstantVelocity, Motion::LeaveTrainingSpace] {
            let t = traj(m, 2.0);
            assert_eq!(t.position(0.0), t.start);
            assert_eq!(t.position(2.0), t.start);
            assert!(
                close(t.position(12.0), [0.5, -0.35, 0.7]),
                "{:?}",
                t.position(12.0)
            );
            assert_eq!(t.velocity_at(1.0), [0.0; 3]);
            assert_eq!(t.velocity_at(3.0), t.velocity);
        }
    }

    #[test]
    fn waypoints_are_linear_between_rows_and_hold_the_last() {
        let t = traj(Motion::Waypoints, 1.0);
        assert_eq!(t.position(0.5), t.start);
        // Leg 1: 0 -> [0.02, 0, 0] over 2 s.
        assert!(close(t.position(2.0), vec3::add(t.start, [0.01, 0.0, 0.0])));
        assert!(close(t.velocity_at(2.0), [0.01, 0.0, 0.0]));
        // At the first waypoint exactly, then leg 2: -> [0.02, 0.04, -0.02] over 2 s.
        assert!(close(t.position(3.0), vec3::add(t.start, [0.02, 0.0, 0.0])));
        assert!(close(
            t.position(4.0),
            vec3::add(t.start, [0.02, 0.02, -0.01])
        ));
        assert!(close(t.velocity_at(4.0), [0.0, 0.02, -0.01]));
        // Held.
        for s in [5.0, 100.0] {
            assert!(close(
                t.position(s),
                vec3::add(t.start, [0.02, 0.04, -0.02])
            ));
            assert_eq!(t.velocity_at(s), [0.0; 3]);
        }
        // Velocity is the derivative of position on each leg.
        for s in [1.7, 2.9, 3.3, 4.6] {
            let h = 1e-6;
            let d = vec3::scale(vec3::sub(t.position(s + h), t.position(s - h)), 0.5 / h);
            assert!(close_to(d, t.velocity_at(s), 1e-6), "{s}: {d:?}");
        }
    }

    fn close_to(a: V3, b: V3, tol: f64) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < tol)
    }

    #[test]
    fn sinusoid_after_delay() {
        let t = traj(Motion::Sinusoidal, 1.0);
        assert_eq!(t.position(0.5), t.start);
        assert!(close(t.position(1.0), t.start));
        // Quarter period (2.5 s) after the delay: offset = amplitude.
        assert!(
            close(t.position(3.5), [0.35, -0.45, 0.82]),
            "{:?}",
            t.position(3.5)
        );
        // Half period: back at start; three quarters: -amplitude.
        assert!(close(t.position(6.0), t.start));
        assert!(close(t.position(8.5), [0.25, -0.55, 0.78]));
        // Velocity matches a finite difference.
        let h = 1e-6;
        let fd = vec3::scale(vec3::sub(t.position(4.2 + h), t.position(4.2 - h)), 0.5 / h);
        let v = t.velocity_at(4.2);
        assert!((0..3).all(|i| (fd[i] - v[i]).abs() < 1e-8), "{fd:?} {v:?}");
    }

    #[test]
    fn initial_offset_applies_from_time_zero() {
        let cfg = handeye_config::plant::PlantConfig::from_toml_str(
            "[object]\ninitial_offset = [0.01, 0.0, 0.0]\nmotion = \"constant-velocity\"\n",
            "t",
            &Default::default(),
        )
        .unwrap();
        let t = Trajectory::new(&cfg.object);
        assert!(close(
            t.position(0.0),
            vec3::add(cfg.object.home, [0.01, 0.0, 0.0])
        ));
    }
}

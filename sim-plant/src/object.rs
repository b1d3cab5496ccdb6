//! The tracked object's trajectory: where the stick's feature point is at simulation time t.
//!
//! The paper's object translates only (§2); its scenarios are a static object, constant
//! velocity, variable velocity and an object that leaves the training space (Fig. 5). The
//! trajectory is a pure function of simulation time, so runs are reproducible.

use handeye_config::plant::{Motion, ObjectConfig};
use handeye_contract::vec3::{self, V3};
use std::f64::consts::PI;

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
    /// Sinusoid frequency per axis, Hz.
    pub frequency_hz: V3,
    /// Sinusoid phase per axis, radians.
    pub phase: V3,
    /// Drift velocity added to the sinusoid, m/s.
    pub drift: V3,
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
            frequency_hz: cfg.frequency_hz.per_axis(),
            phase: cfg.phase_deg.map(f64::to_radians),
            drift: cfg.drift,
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
                // With phase 0 and no drift this is amplitude·sin(2π·f·τ) exactly, bit for bit.
                let mut o = [0.0; 3];
                for (i, o) in o.iter_mut().enumerate() {
                    let arg = 2.0 * PI * self.frequency_hz[i] * tm + self.phase[i];
                    *o = self.amplitude[i] * (arg.sin() - self.phase[i].sin()) + self.drift[i] * tm;
                }
                o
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
                let mut v = [0.0; 3];
                for (i, v) in v.iter_mut().enumerate() {
                    let w = 2.0 * PI * self.frequency_hz[i];
                    *v = self.amplitude[i] * (w * (w * tm + self.phase[i]).cos()) + self.drift[i];
                }
                v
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
            frequency_hz: [0.1; 3],
            phase: [0.0; 3],
            drift: [0.0; 3],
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

    #[test]
    fn zero_phase_and_drift_give_the_original_sinusoid_bit_for_bit() {
        let t = traj(Motion::Sinusoidal, 1.0);
        for k in 0..5000 {
            let s = k as f64 * 0.0137;
            let tm = s - 1.0;
            let old = if tm <= 0.0 {
                t.start
            } else {
                let x = (2.0 * PI * 0.1 * tm).sin();
                vec3::add(t.start, vec3::scale(t.amplitude, x))
            };
            assert_eq!(t.position(s), old, "t = {s}");
        }
    }

    #[test]
    fn phases_make_a_circle_that_starts_at_the_start_position() {
        // Radius 0.1 m at 0.2 Hz in the base x-y plane: x leads y by 90°.
        let mut t = traj(Motion::Sinusoidal, 0.0);
        t.amplitude = [0.1, 0.1, 0.0];
        t.frequency_hz = [0.2; 3];
        t.phase = [90f64.to_radians(), 0.0, 0.0];
        assert!(close(t.position(0.0), t.start));
        let centre = vec3::add(t.start, [-0.1, 0.0, 0.0]);
        for k in 0..100 {
            let s = k as f64 * 0.05;
            let r = vec3::sub(t.position(s), centre);
            assert!((vec3::norm(r) - 0.1).abs() < 1e-12, "radius at {s}: {r:?}");
            assert!(r[2].abs() < 1e-15);
            // The velocity is tangent, 2π·0.2·0.1 m/s.
            let v = t.velocity_at(s + 1e-9);
            assert!((vec3::norm(v) - 2.0 * PI * 0.02).abs() < 1e-9);
            assert!((v[0] * r[0] + v[1] * r[1] + v[2] * r[2]).abs() < 1e-9);
        }
    }

    #[test]
    fn per_axis_frequencies_and_drift_make_lissajous_figures_and_helices() {
        let mut t = traj(Motion::Sinusoidal, 0.5);
        t.amplitude = [0.05, 0.04, 0.03];
        t.frequency_hz = [0.2, 0.3, 0.1];
        t.phase = [0.3, -1.0, 2.0];
        t.drift = [0.0, 0.0, 0.01];
        for s in [0.7, 1.9, 4.4, 13.0] {
            let tm = s - 0.5;
            let want = [
                0.05 * ((2.0 * PI * 0.2 * tm + 0.3).sin() - 0.3f64.sin()),
                0.04 * ((2.0 * PI * 0.3 * tm - 1.0).sin() - (-1.0f64).sin()),
                0.03 * ((2.0 * PI * 0.1 * tm + 2.0).sin() - 2.0f64.sin()) + 0.01 * tm,
            ];
            assert!(close(t.position(s), vec3::add(t.start, want)), "{s}");
            let h = 1e-6;
            let d = vec3::scale(vec3::sub(t.position(s + h), t.position(s - h)), 0.5 / h);
            assert!(close_to(d, t.velocity_at(s), 1e-8), "{s}: {d:?}");
        }
        // The x-y figure repeats after the common period (10 s); z keeps drifting.
        let a = t.position(3.0);
        let b = t.position(13.0);
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        assert!((b[2] - a[2] - 0.1).abs() < 1e-12);
    }
}

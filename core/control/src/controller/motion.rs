//! What the controller assumes of the hand between frames: the command kept within the limits
//! (acceleration norm, and the speed the next cycle would reach), and the hand velocity
//! dead-reckoned from the command in force (braking at rest).

use super::Controller;
use crate::mapping::InverseMapping;
use handeye_contract::ipc::{CommandMode, Mode};
use handeye_contract::vec3::{clamp_norm, is_finite, norm, V3};

impl<M: InverseMapping> Controller<M> {
    /// The command kept within the limits: zero at rest; the acceleration's norm, and the speed
    /// the hand would reach by the next cycle (collect's limits while collecting).
    pub(super) fn limit(&self, a: V3) -> V3 {
        if !is_finite(a) || self.mode == Mode::Rest {
            // Rest means zero on the wire; the plant brakes by itself (docs/ipc.md §4.2).
            return [0.0; 3];
        }
        let (max_a, max_v) = if self.mode == Mode::Collect {
            (self.p.collect.max_accel, self.p.collect.max_speed)
        } else {
            (self.p.max_accel, self.p.max_speed)
        };
        let mut a = clamp_norm(a, max_a);
        let dt = self.p.period_s;
        let next = [
            self.hand_vel[0] + a[0] * dt,
            self.hand_vel[1] + a[1] * dt,
            self.hand_vel[2] + a[2] * dt,
        ];
        if norm(next) > max_v {
            let lim = clamp_norm(next, max_v);
            a = [
                (lim[0] - self.hand_vel[0]) / dt,
                (lim[1] - self.hand_vel[1]) / dt,
                (lim[2] - self.hand_vel[2]) / dt,
            ];
            a = clamp_norm(a, max_a);
        }
        a
    }

    /// The hand velocity dead-reckoned over the last cycle from the command in force: integrated,
    /// or braking at the controller's own limit at rest.
    pub(super) fn dead_reckon(&mut self, a: V3, mode: CommandMode) {
        let dt = self.cycle_dt;
        match mode {
            CommandMode::Rest => {
                // Model of the plant braking at (at least) our own limit.
                let n = norm(self.hand_vel);
                let dv = self.p.max_accel * dt;
                if n <= dv {
                    self.hand_vel = [0.0; 3];
                } else {
                    let k = (n - dv) / n;
                    self.hand_vel = [
                        self.hand_vel[0] * k,
                        self.hand_vel[1] * k,
                        self.hand_vel[2] * k,
                    ];
                }
            }
            _ => {
                for i in 0..3 {
                    self.hand_vel[i] += a[i] * dt;
                }
            }
        }
    }
}

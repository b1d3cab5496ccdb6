//! The collect phase's cycle: the exploration advanced by the command in force, the exploration's
//! command, the drift stop without hand state, and the training sample assembled from three
//! frames (`docs/method.md` §5).

use super::{Controller, Frame};
use crate::mapping::InverseMapping;
use handeye_contract::ipc::{rest_reason, CommandMode, Mode, TrainingSample};
use handeye_contract::vec3::{norm, sub, V3};

impl<M: InverseMapping> Controller<M> {
    /// While collecting, the exploration's own dead-reckoned state advanced over the last cycle
    /// by the command in force (`prev_a` in mode `prev_m`), then corrected by the hand state.
    pub(super) fn advance_exploration(&mut self, prev_a: V3, prev_m: CommandMode) {
        if let Some(c) = self.collect.as_mut() {
            let dt = self.cycle_dt;
            let a = if prev_m == CommandMode::Collect {
                prev_a
            } else {
                // Rest during a collect run (a feature gap): the plant brakes, at least at our
                // own limit; model that, or the dead-reckoned box drifts across the gap.
                let v = c.explore.velocity();
                let n = norm(v);
                if n > 0.0 {
                    let k = -(self.p.max_accel * dt).min(n) / (dt * n);
                    [v[0] * k, v[1] * k, v[2] * k]
                } else {
                    [0.0; 3]
                }
            };
            c.explore.advance(a, dt);
            self.hand
                .correct_exploration(&mut c.explore, self.history.now(), self.hand_vel);
        }
    }

    pub(super) fn collect_step(
        &mut self,
        now_ns: u64,
        frame: Option<(V3, f64)>,
        sample: &mut Option<TrainingSample>,
    ) -> V3 {
        let dt = self.p.period_s;
        let interval_ns = (self.p.collect.sample_interval_s * 1e9) as u64;
        let capture = self.feature_capture_ns;
        if let Some((s, _)) = frame {
            // Without hand state, the features reveal whether dead reckoning drifts
            // (docs/method.md, "Drift without hand state").
            let q = self.history.at(capture);
            let noise = self.filter.noise();
            let noise = noise[0].max(noise[1]).max(noise[2]);
            if self.collect.is_some() && self.hand.collect_frame(capture, s, q, noise) {
                self.collect = None;
                return self.rest(rest_reason::DRIFT);
            }
        }
        let Some(c) = self.collect.as_mut() else {
            return [0.0; 3];
        };
        let a = c.explore.next(dt);
        if let Some((s, _)) = frame {
            c.ring = [
                c.ring[1],
                c.ring[2],
                Frame {
                    t: capture,
                    s,
                    accel: a,
                },
            ];
            c.filled = (c.filled + 1).min(3);
            if c.filled == 3 && c.ring[1].t >= c.next_sample_ns {
                let [f0, f1, f2] = c.ring;
                let dt1 = (f1.t - f0.t) as f64 * 1e-9;
                let dt2 = (f2.t - f1.t) as f64 * 1e-9;
                if dt1 > 0.0 && dt2 > 0.0 && (dt1 - dt2).abs() < 0.25 * dt1 {
                    let v1 = handeye_contract::vec3::scale(sub(f1.s, f0.s), 1.0 / dt1);
                    let v2 = handeye_contract::vec3::scale(sub(f2.s, f1.s), 1.0 / dt2);
                    let dv = handeye_contract::vec3::scale(sub(v2, v1), 2.0 / (dt1 + dt2));
                    c.produced += 1;
                    *sample = Some(TrainingSample {
                        index: c.produced,
                        time_ns: f1.t,
                        s: f1.s,
                        v: v1,
                        dv,
                        accel: f1.accel,
                    });
                    c.next_sample_ns = f1.t + interval_ns;
                }
            }
        }
        let _ = now_ns;
        self.collect_produced = c.produced;
        if c.produced >= c.target {
            self.collect = None;
            self.collect_done = true;
            return self.rest(rest_reason::COLLECT_DONE);
        }
        self.mode = Mode::Collect;
        self.reason = rest_reason::NONE;
        self.regime = 0;
        a
    }
}

//! The track step of a cycle (`docs/method.md` §3): the loop's speed-up for the mapping in use,
//! the observation a learning mapping sees on a new frame, the prediction to the command's
//! instant, the generator's plan, the low-passed disturbance feed-forward, the plan scaled into
//! the mapping's reach, and the mapping itself (with bias cancellation).

use super::Controller;
use crate::mapping::{InverseMapping, Observation};
use handeye_contract::ipc::{rest_reason, Mode};
use handeye_contract::vec3::{is_finite, norm, scale, sub, V3};

impl<M: InverseMapping> Controller<M> {
    /// The track step of one cycle (a target set, a mapping loaded, the filter warmed up): the
    /// loop's speed-up and the filter's process noise for it, the observation the mapping
    /// learns from on a new frame (or the command it gives itself), the prediction to now,
    /// the generator's plan, the disturbance feed-forward, the plan scaled into the mapping's
    /// reach, and the mapping (with the bias cancelled).
    pub(super) fn track(&mut self, target: V3, now_ns: u64, new_frame: bool) -> V3 {
        let hand_speed = norm(self.hand_vel);
        let cancel = self.p.cancel_bias;
        // The loop's speed-up, and the process noise the filter needs for it (docs/method.md
        // §3, "The loop's bandwidth"); only for a mapping that is fixed while it tracks (the
        // network, the calibrated one), not for those that learn online.
        // No speed-up while a dropout is bridged on the prediction: what the loop does not
        // model goes unobserved then. The slow-down (a slow filter) holds through it.
        let blind = self
            .timing
            .overdue(now_ns.saturating_sub(self.feature_capture_ns));
        let fixed = self
            .mapping
            .as_ref()
            .is_some_and(|m| m.feedforward() && !m.learns_online());
        let (alpha, q) = self.speedup(fixed, blind);
        self.filter.set_least_process_noise(q);
        self.gen.set_speedup_capped(alpha, self.ring.cap());
        // The feed-forward's low-pass keeps its ratio to the loop, and stays slower than the
        // filter's own estimate of d.
        let ff_time = self
            .disturbance_time_constant()
            .map_or([f64::INFINITY; 3], |t| {
                t.map(|t| {
                    (self.p.feedforward_time_s / alpha).max(self.p.feedforward_separation * t)
                })
            });
        let Some(m) = self.mapping.as_mut() else {
            return self.rest(rest_reason::FAULT);
        };
        if new_frame {
            let post = self.filter.posterior();
            // Frames were missing before this one (a dropout): more than 1.5 measured intervals.
            let interval = self.timing.interval_ns();
            let gap = interval > 0 && self.frame_gap_ns > interval + interval / 2;
            // Online identification (Broyden) pairs the measured feature change with the hand's
            // motion: it sees the frame itself, since the filter's state lags whatever the
            // mapping gets wrong (and, while it commands by itself, all of its motion). The
            // velocity is the filter's.
            let s = self.feature;
            let obs = Observation {
                time_ns: self.feature_capture_ns,
                s,
                v: post.v,
                first: self.filter.frames() <= 3,
                hand_pos: self.history.at(self.feature_capture_ns),
                hand_vel: self.hand_vel,
                error: sub(s, target),
                sigma: post.sigma,
                noise: self.filter.noise(),
                gap,
            };
            // A mapping may command this frame itself (exploration, p-ibvs): regime 0, held
            // until the next frame.
            match m.observe(&obs) {
                Some(a) => {
                    self.observed = true;
                    return self.tracking(a, 0);
                }
                None => self.observed = false,
            }
        } else if self.observed {
            return self.held_accel;
        }
        // Plan on the state predicted to this instant: latency compensated, and between frames
        // on the prediction.
        let pred = self.filter.predict(now_ns);
        self.sigma = pred.sigma;
        self.bridging = self
            .timing
            .overdue(now_ns.saturating_sub(self.feature_capture_ns));
        let [x, y, z] = pred.s;
        let outside = x.abs() > self.p.max_abs_xy
            || y.abs() > self.p.max_abs_xy
            || z <= 0.0
            || z > self.p.max_z;
        // A prediction beyond the gate's bounds is as unusable as a frame there would be.
        if pred.sigma > self.p.max_uncertainty || outside || !is_finite(pred.v) {
            self.gen.reset();
            return self.rest(rest_reason::UNCERTAIN);
        }
        let e = sub(pred.s, target);
        let plan = self.gen.plan(e, pred.v, hand_speed, self.cycle_dt);
        // Feed-forward of the disturbance (the object's own feature acceleration and what the
        // mapping did not realise), low-passed so that this disturbance-observer loop stays
        // slower than the servo loop whatever the mapping's error: docs/method.md §3.
        for i in 0..3 {
            let w = self.cycle_dt / (ff_time[i] + self.cycle_dt);
            self.ff[i] += w * (pred.d[i] - self.ff[i]);
        }
        // A trained or calibrated mapping's error is absorbed by the disturbance state and fed
        // forward; an online estimate (Broyden) gets no feed-forward, and the filter is told
        // its input is uncertain instead (docs/method.md §3).
        // The fast part of a fixed mapping's error counts while the filter smooths over many
        // frames (the loop at its configured gains); a sped-up loop's filter follows it.
        let (gain, kappa, kappa_d) = if m.feedforward() {
            let k_d = if alpha > 1.0 {
                0.0
            } else {
                self.p.estimator.feedforward_input_uncertainty
            };
            (self.p.feedforward, 0.0, k_d)
        } else {
            (0.0, self.p.estimator.input_uncertainty, 0.0)
        };
        self.filter.set_input_uncertainty(kappa, kappa_d);
        let wanted = sub(plan.accel, scale(self.ff, gain));
        let wanted = scale(wanted, m.plan_scale(pred.s, wanted));
        let mut a = m.map(pred.s, pred.v, wanted);
        self.extrapolating = m.outside();
        if cancel && m.has_bias() {
            let b = m.map(pred.s, [0.0; 3], [0.0; 3]);
            a = sub(a, b);
        }
        self.planned = wanted;
        self.feature = pred.s;
        self.tracking(a, plan.regime as u32)
    }

    /// The mapping's command `a` in force (Track mode, `regime`), or a fault rest if it is not
    /// finite.
    fn tracking(&mut self, a: V3, regime: u32) -> V3 {
        if !is_finite(a) {
            self.faults += 1;
            self.planned = [0.0; 3];
            return self.rest(rest_reason::FAULT);
        }
        self.mode = Mode::Track;
        self.reason = rest_reason::NONE;
        self.regime = regime;
        self.held_accel = a;
        a
    }
}

//! How tracked frames become measurements of the correction: a baseline from an anchor frame
//! to a later one, closed once the hand has moved enough (or restarted when too old); the
//! first-difference model (one baseline: Δs = N⁻¹ H Δq + b Δt) with its excitation gates (the
//! image moved relative to the hand, [`MIN_SNR`] above the camera noise), and the
//! second-difference model (two consecutive baselines, [`Segment`]s: the change of velocity, in
//! which the object's mean motion cancels) with its own. Frames are not used across a gap, after
//! a filter reset, or while the estimator is uncertain (the `FROZEN_*` states).

use super::update::Gate;
use super::{mat3, state, AdaptiveNetwork, Observation, MIN_SNR};
use handeye_contract::vec3::{is_finite, norm, sub, V3};

/// A baseline's start: the frame's time, feature, feature velocity and hand position.
#[derive(Debug, Clone, Copy)]
pub(super) struct Anchor {
    t: u64,
    s: V3,
    v: V3,
    q: V3,
}

/// A closed baseline of the second-difference identification: its duration, feature change
/// and hand displacement, and the time it ended.
#[derive(Debug, Clone, Copy)]
pub(super) struct Segment {
    end: u64,
    dt: f64,
    ds: V3,
    dq: V3,
}

impl AdaptiveNetwork {
    /// Sees a tracked frame: starts, extends or closes a baseline; closing one updates G.
    pub fn observe(&mut self, o: &Observation) {
        let here = Anchor {
            t: o.time_ns,
            s: o.s,
            v: o.v,
            q: o.hand_pos,
        };
        if o.first || o.gap || !is_finite(o.s) || !is_finite(o.v) || !is_finite(o.hand_pos) {
            self.frame_noise.reset();
            if !o.first && is_finite(o.s) {
                self.frame_noise.push(o.time_ns, o.s);
            }
            self.state = state::FROZEN_GAP;
            self.prev = None;
            self.anchor = (!o.first && is_finite(o.s) && is_finite(o.hand_pos)).then_some(here);
            return;
        }
        self.frame_noise.push(o.time_ns, o.s);
        if o.sigma.is_nan() || o.sigma > self.p.max_sigma {
            self.state = state::FROZEN_UNCERTAIN;
            self.anchor = None;
            self.prev = None;
            return;
        }
        let Some(a) = self.anchor else {
            self.anchor = Some(here);
            self.state = state::WAITING;
            return;
        };
        if self.p.object_accel > 0.0 {
            // The noise is at least what the frames show: the estimator's starts at its prior
            // (an ideal camera's) and is measured only while the inputs are quiet.
            let Some(seen) = self.frame_noise.sigma() else {
                self.state = state::WAITING;
                return;
            };
            let noise = [0, 1, 2].map(|i| o.noise[i].max(seen[i]));
            self.observe_second(&a, &here, noise);
            return;
        }
        let dq = sub(o.hand_pos, a.q);
        let dt = o.time_ns.saturating_sub(a.t) as f64 * 1e-9;
        let ds = sub(o.s, a.s);
        if norm(dq) < self.p.min_motion_m {
            if dt > self.p.max_baseline_s {
                self.anchor = Some(here);
            }
            self.state = state::WAITING;
            return;
        }
        let mid = |x: V3, y: V3| {
            [
                0.5 * (x[0] + y[0]),
                0.5 * (x[1] + y[1]),
                0.5 * (x[2] + y[2]),
            ]
        };
        let nj = self.net.dv_jacobian(mid(a.s, o.s), mid(a.v, o.v));
        let Some(m) = mat3::inverse(&nj) else {
            self.anchor = Some(here);
            self.refused += 1;
            self.state = state::REFUSED;
            return;
        };
        // Excitation, judged on the measured feature change: the image must move relative to
        // the hand, by the equivalent of min_relative_m (a hand that follows the object sees
        // Δs ≈ 0 whatever G is; judged on the model's prediction instead, a b that has not yet
        // caught up with the object lets such baselines through, unit test
        // `a_hand_tracking_an_accelerating_object_does_not_move_the_correction`), and by
        // MIN_SNR above the camera noise.
        let snr: f64 = (0..3)
            .map(|i| ds[i] * ds[i] / (2.0 * o.noise[i] * o.noise[i] + 1e-30))
            .sum();
        let relative = norm(mat3::mul_vec(&self.g, mat3::mul_vec(&nj, ds)));
        if relative < self.p.min_relative_m || snr < MIN_SNR {
            if dt > self.p.max_baseline_s {
                self.anchor = Some(here);
            }
            self.state = state::WAITING;
            return;
        }
        self.anchor = Some(here);
        if dt <= 0.0 || dt > self.p.max_baseline_s {
            self.state = state::WAITING;
            return;
        }
        self.relax(o.time_ns);
        if self.update(&m, dq, dt, ds, o.noise) {
            self.updates += 1;
            self.state = state::LEARNED;
        } else {
            self.refused += 1;
            self.state = state::REFUSED;
        }
    }

    /// The second-difference identification (`object_accel` > 0). A baseline closes once the
    /// hand has moved `min_motion_m`, or after `max_baseline_s`, and never before the camera
    /// noise on its velocity, √2σ/Δt, is below the object's possible change of velocity over
    /// it (Δt ≥ (√2σ/a_obj)^½). Two consecutive baselines give the change of feature velocity
    /// ΔV_s = N⁻¹ H ΔV_q + (b̄₂ − b̄₁): the object's mean velocity b̄ cancels but for its
    /// change, bounded by a_obj·T (T the pair's mean duration) and taken as noise.
    fn observe_second(&mut self, a: &Anchor, here: &Anchor, noise: V3) {
        let dt = here.t.saturating_sub(a.t) as f64 * 1e-9;
        let dq = sub(here.q, a.q);
        let sig = noise[0].max(noise[1]).max(noise[2]);
        let min_dt = (std::f64::consts::SQRT_2 * sig / self.p.object_accel).sqrt();
        self.state = state::WAITING;
        if dt <= 0.0 || dt < min_dt {
            return;
        }
        let seg = Segment {
            end: here.t,
            dt,
            ds: sub(here.s, a.s),
            dq,
        };
        self.anchor = Some(*here);
        let prev = self.prev.replace(seg);
        let Some(p) = prev else {
            return;
        };
        if p.end != a.t {
            return;
        }
        let dvs = [0, 1, 2].map(|i| seg.ds[i] / seg.dt - p.ds[i] / p.dt);
        let dvq = [0, 1, 2].map(|i| seg.dq[i] / seg.dt - p.dq[i] / p.dt);
        // The network's Jacobian at the pair's junction, at zero velocity: ∂f/∂A does not depend
        // on V for a translating camera (the velocity enters only the second-order term, §11),
        // so what the network's slope does with V is its own error, least where its samples
        // are densest; and the filter's V, which the loop uses, can be far off while the
        // camera's noise is still being measured (0.55/s against a true 0.05/s on
        // static-noisy-50hz at 1.76 s, outside the network's box).
        let nj = self.net.dv_jacobian(a.s, [0.0; 3]);
        let Some(m) = mat3::inverse(&nj) else {
            self.refused += 1;
            self.state = state::REFUSED;
            return;
        };
        let t = 0.5 * (seg.dt + p.dt);
        let obj = self.p.object_accel * t;
        let w = 1.0 / (seg.dt * seg.dt) + 1.0 / (p.dt * p.dt) + (1.0 / seg.dt + 1.0 / p.dt).powi(2);
        let var = [0, 1, 2].map(|i| noise[i] * noise[i] * w + obj * obj);
        // Excitation: the feature motion the hand's change of velocity induces (the current
        // model's N⁻¹ H ΔV_q) must stand out of the object's and the camera's.
        let h = self.h();
        let pred = mat3::mul_vec(&m, mat3::mul_vec(&h, dvq));
        let snr: f64 = (0..3).map(|i| pred[i] * pred[i] / var[i]).sum();
        if snr < self.p.min_snr {
            return;
        }
        self.relax(here.t);
        let gate = Gate {
            nis: self.p.max_nis,
            inflate: &[1.0, 4.0, 16.0, 64.0],
        };
        let ok = self.update_with(&m, dvq, 0.0, dvs, var, gate);
        if ok {
            self.updates += 1;
            self.state = state::LEARNED;
        } else {
            self.refused += 1;
            self.state = state::REFUSED;
        }
    }
}

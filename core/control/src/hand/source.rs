//! The source of the hand velocity and position the controller uses (`docs/ipc.md` §4.6,
//! `docs/method.md` "The hand's measured state"): a fresh, gated [`HandState`] brought forward to
//! now by the daemon's own commands since its time stamp, or dead reckoning from those commands
//! alone; a cross-fade when the measurement (re)appears, continuation from the last estimate when
//! it goes; and the drift of a free dead-reckoning estimate against the measurement.
//!
//! [`HandSource::new`] allocates the command ring; nothing else does.

use super::drift::{FeatureDrift, FeatureDriftParams};
use super::gate::{HandGate, HandGateParams};
use crate::estimator::inputs::Inputs;
use crate::exploration::Exploration;
use handeye_contract::ipc::{drift_flags, hand_source, hand_valid, HandState, Status};
use handeye_contract::vec3::{add, norm, scale, sub, V3};

/// The hand-state parameters (`[hand_state]` of the daemon's config).
#[derive(Debug, Clone, PartialEq)]
pub struct HandParams {
    /// Read the plant's hand state at all.
    pub enabled: bool,
    /// The gate's bounds (freshness, plausible speed, future tolerance).
    pub gate: HandGateParams,
    /// Cross-fade from dead reckoning to the measurement, ns (0: switch at once).
    pub crossfade_ns: u64,
    /// The free dead-reckoning estimate is re-anchored to the measurement this often, ns.
    pub drift_window_ns: u64,
    /// Drift above this is flagged (and, from the features, stops a collect run), m/s.
    pub drift_limit: f64,
    /// The feature-revealed drift must stay above the limit this long to stop a collect run,
    /// ns.
    pub drift_hold_ns: u64,
    /// Stop a collect run when the features reveal drift (without hand state).
    pub stop_collect_on_drift: bool,
    /// The braking model of a resting arm (`limits.max_accel`), m/s².
    pub max_accel: f64,
    /// Entries of the command ring (cycles), enough for the freshness limit.
    pub input_capacity: usize,
}

impl HandParams {
    /// Hand state off (a daemon of contract 5): dead reckoning only.
    pub fn disabled(max_accel: f64) -> Self {
        Self {
            enabled: false,
            gate: HandGateParams {
                max_age_ns: 20_000_000,
                max_speed: f64::INFINITY,
                future_tolerance_ns: 1_000_000,
            },
            crossfade_ns: 50_000_000,
            drift_window_ns: 1_000_000_000,
            drift_limit: 0.005,
            drift_hold_ns: 500_000_000,
            stop_collect_on_drift: false,
            max_accel,
            input_capacity: 64,
        }
    }
}

/// What the source gives the controller for this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEstimate {
    /// The hand velocity to use, m/s.
    pub vel: V3,
    /// The hand position to record, m, when measured (None: integrate `vel`). Its origin is
    /// the dead-reckoned one: only the measured displacements enter it.
    pub pos: Option<V3>,
}

/// One cycle's dead reckoning, as [`HandSource::update`] gets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandCycle {
    /// This cycle's time, ns.
    pub now_ns: u64,
    /// The previous cycle's time, ns (0: none).
    pub prev_ns: u64,
    /// The velocity in use after the previous cycle, m/s.
    pub before: V3,
    /// That velocity dead-reckoned to now (the previous command, or the braking model), m/s.
    pub dr_vel: V3,
    /// The position recorded at the previous cycle, m.
    pub pos_now: V3,
    /// The previous command was Rest (the arm brakes).
    pub resting: bool,
    /// The time since the previous cycle, s.
    pub dt: f64,
}

/// Reduces the speed of `v` by `dv` along its direction, down to zero (the braking model).
pub fn brake(v: V3, dv: f64) -> V3 {
    let n = norm(v);
    if n <= dv || n == 0.0 {
        [0.0; 3]
    } else {
        scale(v, (n - dv) / n)
    }
}

/// The source selector.
pub struct HandSource {
    p: HandParams,
    gate: HandGate,
    /// The accelerations the estimate in use underwent, by time (what dead reckoning applied).
    ring: Inputs,
    pending: Option<HandState>,
    newest_vel: Option<HandState>,
    newest_pos: Option<HandState>,
    accepted: u64,
    rejections: [u64; 5],
    source: u32,
    fade_start_ns: u64,
    pos_offset: Option<V3>,
    rest_since: Option<u64>,
    /// Free dead reckoning since its anchor: (velocity, anchor time).
    free: Option<(V3, u64)>,
    window_max: f64,
    drift: f64,
    explore_origin: Option<V3>,
    now_ns: u64,
    /// Without hand state, while collecting: the drift the features reveal.
    feature_drift: FeatureDrift,
    drift_above_since: Option<u64>,
    collect_stopped: bool,
}

impl HandSource {
    /// A source that has seen no hand state: dead reckoning.
    pub fn new(p: HandParams) -> Self {
        Self {
            gate: HandGate::new(p.gate),
            ring: Inputs::new(p.input_capacity),
            p,
            pending: None,
            newest_vel: None,
            newest_pos: None,
            accepted: 0,
            rejections: [0; 5],
            source: hand_source::DEAD_RECKONING,
            fade_start_ns: 0,
            pos_offset: None,
            rest_since: None,
            free: None,
            window_max: 0.0,
            drift: 0.0,
            explore_origin: None,
            now_ns: 0,
            feature_drift: FeatureDrift::new(FeatureDriftParams::default()),
            drift_above_since: None,
            collect_stopped: false,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &HandParams {
        &self.p
    }

    /// Sets the feature-drift estimator's parameters (the collect box's scales); the fit
    /// starts over.
    pub fn set_feature_drift(&mut self, p: FeatureDriftParams) {
        self.feature_drift = FeatureDrift::new(p);
    }

    /// The feature-drift estimator.
    pub fn feature_drift(&self) -> &FeatureDrift {
        &self.feature_drift
    }

    /// Offers the newest hand state received; it is gated in the next [`Self::update`]. Ignored
    /// when the hand state is disabled.
    pub fn offer(&mut self, h: &HandState) {
        if self.p.enabled {
            self.pending = Some(*h);
        }
    }

    /// The newest accepted measured velocity and its time stamp (fresh or not).
    pub fn newest_velocity(&self) -> Option<(u64, V3)> {
        self.newest_vel.map(|h| (h.vel_time_ns, h.vel))
    }

    /// The source in use (a [`hand_source`] value).
    pub fn source(&self) -> u32 {
        self.source
    }

    /// The drift of dead reckoning against the measurement, m/s (see [`Self::update`]).
    pub fn drift(&self) -> f64 {
        self.drift
    }

    /// True while a fresh measured velocity is in use (measured or blending).
    pub fn measured(&self) -> bool {
        self.source != hand_source::DEAD_RECKONING
    }

    fn fresh(&self, h: &Option<HandState>, now_ns: u64) -> Option<HandState> {
        h.filter(|h| now_ns.saturating_sub(super::gate::state_time(h)) <= self.p.gate.max_age_ns)
    }

    /// The velocity measured at `t_ns`, brought forward to `now_ns`: plus the accelerations the
    /// estimate underwent since, or, when the arm has been resting since before `t_ns`, braked
    /// by the resting model.
    fn forward_vel(&self, v: V3, t_ns: u64, now_ns: u64) -> V3 {
        if self.rest_since.is_some_and(|r| r <= t_ns) {
            let age = now_ns.saturating_sub(t_ns) as f64 * 1e-9;
            return brake(v, self.p.max_accel * age);
        }
        let (_, dv) = self.ring.effect(t_ns, now_ns);
        add(v, dv)
    }

    /// The position measured at `t_ns`, brought forward to `now_ns` with the measured velocity
    /// `v_now` brought forward to now.
    fn forward_pos(&self, q: V3, t_ns: u64, v_now: V3, now_ns: u64) -> V3 {
        let age = now_ns.saturating_sub(t_ns) as f64 * 1e-9;
        let (ds, dv) = self.ring.effect(t_ns, now_ns);
        add(add(q, scale(sub(v_now, dv), age)), ds)
    }

    /// One cycle ([`HandCycle`]). Returns the velocity and position to use: `dr_vel` unchanged
    /// and no position without a fresh hand state.
    pub fn update(&mut self, c: &HandCycle) -> HandEstimate {
        let HandCycle {
            now_ns,
            prev_ns,
            before,
            dr_vel,
            pos_now,
            resting,
            dt,
        } = *c;
        self.now_ns = now_ns;
        if !self.p.enabled {
            return HandEstimate {
                vel: dr_vel,
                pos: None,
            };
        }
        // What dead reckoning applied over [prev, now].
        if prev_ns != 0 && dt > 0.0 {
            let applied = scale(sub(dr_vel, before), 1.0 / dt);
            self.ring.push(prev_ns, applied);
            if resting {
                self.rest_since.get_or_insert(prev_ns);
            } else {
                self.rest_since = None;
            }
            if let Some((v, _)) = self.free.as_mut() {
                *v = if resting {
                    brake(*v, self.p.max_accel * dt)
                } else {
                    add(*v, scale(applied, dt))
                };
            }
        }
        if let Some(h) = self.pending.take() {
            match self.gate.admit(&h, now_ns) {
                Ok(()) => {
                    self.accepted += 1;
                    if h.valid & hand_valid::VELOCITY != 0 {
                        self.newest_vel = Some(h);
                    }
                    if h.valid & hand_valid::POSITION != 0 {
                        self.newest_pos = Some(h);
                    }
                }
                Err(r) => self.rejections[r.index()] += 1,
            }
        }
        let Some(h) = self.fresh(&self.newest_vel, now_ns) else {
            // Dead reckoning continues from the last estimate in use (`dr_vel` is it).
            self.source = hand_source::DEAD_RECKONING;
            self.free = None;
            self.window_max = 0.0;
            self.drift = 0.0;
            self.pos_offset = None;
            return HandEstimate {
                vel: dr_vel,
                pos: None,
            };
        };
        let v_meas = self.forward_vel(h.vel, h.vel_time_ns, now_ns);
        if self.source == hand_source::DEAD_RECKONING {
            self.source = hand_source::BLENDING;
            self.fade_start_ns = now_ns;
            self.free = Some((v_meas, now_ns));
            self.window_max = 0.0;
        }
        let vel = if self.source == hand_source::BLENDING {
            let elapsed = now_ns.saturating_sub(self.fade_start_ns);
            if elapsed >= self.p.crossfade_ns {
                self.source = hand_source::MEASURED;
                v_meas
            } else {
                let w = elapsed as f64 / self.p.crossfade_ns as f64;
                add(dr_vel, scale(sub(v_meas, dr_vel), w))
            }
        } else {
            v_meas
        };
        if let Some((v_free, anchor)) = self.free {
            self.window_max = self.window_max.max(norm(sub(v_free, v_meas)));
            if now_ns.saturating_sub(anchor) >= self.p.drift_window_ns {
                self.drift = self.window_max;
                self.window_max = 0.0;
                self.free = Some((v_meas, now_ns));
            }
        }
        let pos = match self.fresh(&self.newest_pos, now_ns) {
            Some(hp) => {
                let q = self.forward_pos(hp.pos, hp.pos_time_ns, v_meas, now_ns);
                let offset = *self
                    .pos_offset
                    .get_or_insert_with(|| sub(add(pos_now, scale(vel, dt)), q));
                Some(add(q, offset))
            }
            None => {
                self.pos_offset = None;
                None
            }
        };
        HandEstimate { vel, pos }
    }

    /// A collect run starts: its box is anchored at the next correction.
    pub fn collect_started(&mut self) {
        self.explore_origin = None;
        self.feature_drift.reset();
        self.drift_above_since = None;
        self.collect_stopped = false;
    }

    /// While collecting: a valid frame `s` captured at `t_ns`, the dead-reckoned hand position
    /// `q` at that instant, the feature noise `noise` known to the caller (standard deviation).
    /// Fed to the feature-drift fit while the hand is dead-reckoned (with a fresh measurement
    /// there is no drift to find). Returns true when the collect run must stop for drift:
    /// `hand_state.stop_collect_on_drift`, and the drift above `hand_state.drift_limit` and
    /// significant ([`FeatureDrift::drifting`]) for `hand_state.drift_hold_ms`.
    pub fn collect_frame(&mut self, t_ns: u64, s: V3, q: V3, noise: f64) -> bool {
        if self.measured() {
            self.feature_drift.reset();
            self.drift_above_since = None;
            return false;
        }
        self.feature_drift.frame(t_ns, s, q, noise);
        if self.feature_drift.drifting(self.p.drift_limit) {
            let since = *self.drift_above_since.get_or_insert(t_ns);
            if self.p.stop_collect_on_drift && t_ns.saturating_sub(since) >= self.p.drift_hold_ns {
                self.collect_stopped = true;
                return true;
            }
        } else {
            self.drift_above_since = None;
        }
        false
    }

    /// A gap in the frames while collecting: the next feature pair must not span it.
    pub fn collect_gap(&mut self) {
        self.feature_drift.break_frames();
    }

    /// True once a collect run was stopped for drift, until the next request.
    pub fn collect_stopped(&self) -> bool {
        self.collect_stopped
    }

    /// A new request (target, stop): the "collect stopped for drift" flag is cleared.
    pub fn clear_collect_stopped(&mut self) {
        self.collect_stopped = false;
    }

    /// While the hand is measured, the exploration's box is kept on the measured state: its
    /// position (relative to where it was when the measurement took over) and velocity are
    /// replaced by `pos` and `vel`, the estimate in use. Without a measurement the exploration
    /// dead-reckons on its own, from where the last correction left it.
    pub fn correct_exploration(&mut self, e: &mut Exploration, pos: V3, vel: V3) {
        if !self.measured() {
            self.explore_origin = None;
            return;
        }
        let origin = *self
            .explore_origin
            .get_or_insert_with(|| sub(pos, e.position()));
        e.set_state(sub(pos, origin), vel);
    }

    /// Fills the contract-6 hand fields of a status snapshot.
    pub fn status_into(&self, st: &mut Status) {
        st.hand_source = self.source;
        st.hand_state_age_us = match self.newest_vel {
            Some(h) => self.now_ns.saturating_sub(h.vel_time_ns) / 1000,
            None => u64::MAX,
        };
        st.hand_states = self.accepted;
        st.hand_rejected_by_reason = self.rejections;
        st.dr_drift = self.drift;
        st.feature_drift = self.feature_drift.speed();
        if self.drift > self.p.drift_limit || self.feature_drift.drifting(self.p.drift_limit) {
            st.drift_flags |= drift_flags::DRIFTING;
        }
        if self.collect_stopped {
            st.drift_flags |= drift_flags::COLLECT_STOPPED;
        }
    }

    /// Rejections so far, by [`super::HandRejection::index`].
    pub fn rejections(&self) -> [u64; 5] {
        self.rejections
    }
}

#[cfg(test)]
mod tests;

//! The controller's part of the status snapshot (`Status`, `docs/ipc.md` §3.6).

use super::*;

impl<M: InverseMapping> Controller<M> {
    /// The controller's part of the status snapshot (the loop fills cycles and misses).
    pub fn status(&self) -> Status {
        let target = self.target.unwrap_or([0.0; 3]);
        let error = match (self.target, self.feature_ok) {
            (Some(t), true) => norm(sub(self.feature, t)),
            _ => 0.0,
        };
        let age_us = match self.last_frame_ns {
            Some(t) => self.last_now.saturating_sub(t) / 1000,
            None => u64::MAX,
        };
        let mut st = Status {
            contract_version: handeye_contract::ipc::CONTRACT_VERSION,
            mode: self.mode as u32,
            rest_reason: if self.mode == Mode::Rest {
                self.reason
            } else {
                rest_reason::NONE
            },
            target_set: self.target.is_some() as u32,
            target,
            feature: self.feature,
            error,
            regime: self.regime,
            plant_connected: !self.is_stale(self.last_now) as u32,
            feature_age_us: age_us,
            cycles: 0,
            deadline_misses: 0,
            rejected_features: self.rejected,
            faults: self.faults,
            last_accel: self.last_accel,
            hand_vel_estimate: self.hand_vel,
            collected: self.collect_produced,
            collect_target: self.collect_target,
            time_ns: self.last_now,
            // Filled by the servo loop (real-time measures and trigger are not the controller's).
            rt_flags: 0,
            rt_priority: 0,
            rt_cpu: -1,
            trigger: 0,
            dropped: 0,
            frame_interval_us: self.timing.interval_ns() / 1000,
            camera_latency_us: self.timing.latency_ns() / 1000,
            freshness_limit_us: self.timing.limit_ns() / 1000,
            prediction_sigma: if self.mode == Mode::Track {
                self.sigma
            } else {
                0.0
            },
            feature_noise: self.filter.noise(),
            rejected_by_reason: self.rejections,
            bridging: (self.mode == Mode::Track && self.bridging) as u32,
            hand_source: 0,
            unit_scale: self.p.unit_scale,
            hand_state_age_us: u64::MAX,
            hand_states: 0,
            hand_rejected_by_reason: [0; 5],
            dr_drift: 0.0,
            feature_drift: 0.0,
            drift_flags: 0,
            extrapolating: if self.mode == Mode::Track {
                self.extrapolating
            } else {
                0
            },
            adapt_correction: 0.0,
            adapt_gain: [0.0; 9],
            adapt_updates: 0,
            adapt_refused: 0,
            weights_fingerprint: 0,
            adapt_state: 0,
            loop_speedup_milli: if self.mode == Mode::Track {
                (self.gen.speedup() * 1000.0).round() as u32
            } else {
                0
            },
            // Filled in by the daemon's control thread (its iceoryx2 housekeeping).
            iox_files: 0,
            iox_bytes: 0,
            iox_segments: 0,
            iox_segment_bytes: 0,
            iox_leftovers_removed: 0,
            iox_dead_nodes_removed: 0,
            arm_lag_us: 0,
            arm_lag_model: 0,
            ring_cap_milli: if self.ring.cap().is_finite() {
                (self.ring.cap() * 1000.0).round().max(1.0) as u32
            } else {
                0
            },
            reserved8: 0,
        };
        if let Some(e) = self.lag.lag() {
            st.arm_lag_us = (e.lag_s * 1e6).round().clamp(1.0, u32::MAX as f64) as u32;
            st.arm_lag_model = if e.first_order {
                handeye_contract::ipc::arm_lag_model::FIRST_ORDER
            } else {
                handeye_contract::ipc::arm_lag_model::DELAY
            };
        }
        if let Some(a) = self.adaptation() {
            st.adapt_correction = a.correction;
            st.adapt_gain = a.gain;
            st.adapt_updates = a.updates;
            st.adapt_refused = a.refused;
            st.weights_fingerprint = a.fingerprint;
            st.adapt_state = a.state;
        }
        self.hand.status_into(&mut st);
        st
    }
}

//! `handeyectl status`: one status snapshot, as text or JSON.

use handeye_contract::ipc::{
    adapt_state, drift_flags, explain, extrapolating, hand_reject, hand_source, rest_reason,
    rt_flags, trigger, Mode, Status,
};
use serde_json::json;

/// The JSON object for a status snapshot.
pub fn to_json(s: &Status) -> serde_json::Value {
    let target = if s.target_set == 1 {
        json!(s.target)
    } else {
        serde_json::Value::Null
    };
    json!({
        "mode": Mode::name(s.mode),
        "rest_reason": rest_reason::name(s.rest_reason),
        "target": target,
        "feature": s.feature,
        "error": s.error,
        "regime": s.regime,
        "cycles": s.cycles,
        "deadline_misses": s.deadline_misses,
        "plant_connected": s.plant_connected == 1,
        "feature_age_us": if s.feature_age_us == u64::MAX { serde_json::Value::Null } else { json!(s.feature_age_us) },
        "rejected_features": s.rejected_features,
        "rejected_by_reason": explain::REJECTION_NAMES.iter().zip(s.rejected_by_reason)
            .map(|(k, n)| (k.to_string(), json!(n))).collect::<serde_json::Map<_, _>>(),
        "why": explain::rest(s),
        "estimator": {
            "frame_interval_us": s.frame_interval_us,
            "camera_latency_us": s.camera_latency_us,
            "freshness_limit_us": s.freshness_limit_us,
            "prediction_sigma": s.prediction_sigma,
            "feature_noise": s.feature_noise,
            "bridging": s.bridging == 1,
            "unit_scale": s.unit_scale,
        },
        "loop_speedup": if s.loop_speedup_milli == 0 { serde_json::Value::Null } else { json!(f64::from(s.loop_speedup_milli) / 1000.0) },
        "arm_lag_ms": if s.arm_lag_us == 0 { serde_json::Value::Null } else { json!(f64::from(s.arm_lag_us) / 1000.0) },
        "arm_lag_model": handeye_contract::ipc::arm_lag_model::name(s.arm_lag_model),
        "ring_cap": if s.ring_cap_milli == 0 { serde_json::Value::Null } else { json!(f64::from(s.ring_cap_milli) / 1000.0) },
        "dropped_samples": s.dropped,
        "faults": s.faults,
        "last_accel": s.last_accel,
        "hand_vel_estimate": s.hand_vel_estimate,
        "hand": hand_json(s),
        "extrapolating": extrapolating_json(s),
        "collected": s.collected,
        "collect_target": s.collect_target,
        "contract_version": s.contract_version,
        "trigger": trigger::name(s.trigger),
        "rt": rt_json(s),
        "adaptation": adapt_json(s),
        "iceoryx2": iox_json(s),
    })
}

/// The online correction of `network-adaptive` (contract 7); null for another controller.
pub fn adapt_json(s: &Status) -> serde_json::Value {
    if s.adapt_state == adapt_state::OFF {
        return serde_json::Value::Null;
    }
    json!({
        "state": adapt_state::name(s.adapt_state),
        "correction": s.adapt_correction,
        "gain": [&s.adapt_gain[0..3], &s.adapt_gain[3..6], &s.adapt_gain[6..9]],
        "updates": s.adapt_updates,
        "refused": s.adapt_refused,
        "weights_fingerprint": format!("{:016x}", s.weights_fingerprint),
    })
}

/// One line of the correction for the text status (empty for another controller).
pub fn adapt_text(s: &Status) -> String {
    if s.adapt_state == adapt_state::OFF {
        return String::new();
    }
    let g = &s.adapt_gain;
    format!(
        "adaptation       |G - I|_F = {:.4} ({}; {} updates, {} refused), G = [[{:.4}, {:.4}, {:.4}], \
         [{:.4}, {:.4}, {:.4}], [{:.4}, {:.4}, {:.4}]]\n",
        s.adapt_correction,
        adapt_state::name(s.adapt_state),
        s.adapt_updates,
        s.adapt_refused,
        g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8]
    )
}

/// The instance's iceoryx2 files as the daemon's housekeeping counts them (contract 7).
pub fn iox_json(s: &Status) -> serde_json::Value {
    json!({
        "files": s.iox_files,
        "bytes": s.iox_bytes,
        "segments": s.iox_segments,
        "segment_bytes": s.iox_segment_bytes,
        "leftovers_removed": s.iox_leftovers_removed,
        "dead_nodes_removed": s.iox_dead_nodes_removed,
    })
}

/// One line: the instance's iceoryx2 files and what the daemon's housekeeping removed.
pub fn iox_text(s: &Status) -> String {
    format!(
        "{} files, {} bytes; {} shared-memory segments, {} bytes; removed since start: {} dead \
         nodes, {} leftover files",
        s.iox_files,
        s.iox_bytes,
        s.iox_segments,
        s.iox_segment_bytes,
        s.iox_dead_nodes_removed,
        s.iox_leftovers_removed
    )
}

/// Where the hand velocity comes from (contract 6).
pub fn hand_json(s: &Status) -> serde_json::Value {
    json!({
        "source": hand_source::name(s.hand_source),
        "state_age_us": if s.hand_state_age_us == u64::MAX { serde_json::Value::Null } else { json!(s.hand_state_age_us) },
        "states": s.hand_states,
        "rejected_by_reason": hand_reject::NAMES.iter().zip(s.hand_rejected_by_reason)
            .map(|(k, n)| (k.to_string(), json!(n))).collect::<serde_json::Map<_, _>>(),
        "dr_drift_m_s": s.dr_drift,
        "feature_drift_m_s": s.feature_drift,
        "drifting": s.drift_flags & drift_flags::DRIFTING != 0,
        "collect_stopped_for_drift": s.drift_flags & drift_flags::COLLECT_STOPPED != 0,
    })
}

/// The network's inputs outside its training range (contract 7): `null` when the weights record
/// none, else the names of the inputs outside it (empty: within it, or not tracking).
pub fn extrapolating_json(s: &Status) -> serde_json::Value {
    if s.extrapolating & extrapolating::RANGE_UNKNOWN != 0 {
        return serde_json::Value::Null;
    }
    json!((0..9)
        .filter(|i| s.extrapolating & (1 << i) != 0)
        .map(|i| extrapolating::INPUT_NAMES[i])
        .collect::<Vec<_>>())
}

/// What real-time measures are in force on the servo thread.
pub fn rt_json(s: &Status) -> serde_json::Value {
    let on = |bit| s.rt_flags & bit != 0;
    json!({
        "fifo": on(rt_flags::FIFO),
        "priority": s.rt_priority,
        "pinned": on(rt_flags::PINNED),
        "cpu": if on(rt_flags::PINNED) { json!(s.rt_cpu) } else { serde_json::Value::Null },
        "memory_locked": on(rt_flags::MEMORY_LOCKED),
        "dma_latency": on(rt_flags::DMA_LATENCY),
    })
}

fn rt_text(s: &Status) -> String {
    let on = |bit| s.rt_flags & bit != 0;
    let mut parts = vec![if on(rt_flags::FIFO) {
        format!("SCHED_FIFO {}", s.rt_priority)
    } else {
        "SCHED_OTHER".to_string()
    }];
    parts.push(if on(rt_flags::PINNED) {
        format!("CPU {}", s.rt_cpu)
    } else {
        "not pinned".into()
    });
    parts.push(
        if on(rt_flags::MEMORY_LOCKED) {
            "memory locked"
        } else {
            "memory not locked"
        }
        .into(),
    );
    parts.push(
        if on(rt_flags::DMA_LATENCY) {
            "dma latency held"
        } else {
            "dma latency not held"
        }
        .into(),
    );
    parts.join(", ")
}

/// Human-readable lines.
pub fn to_text(s: &Status) -> String {
    let mut out = String::new();
    let reason = match explain::rest(s) {
        Some(why) => format!(" ({why})"),
        None if s.bridging == 1 => " (bridging missing frames on the prediction)".into(),
        None => String::new(),
    };
    out += &format!("mode             {}{}\n", Mode::name(s.mode), reason);
    if s.target_set == 1 {
        out += &format!(
            "target           [{:.6}, {:.6}, {:.6}]\n",
            s.target[0], s.target[1], s.target[2]
        );
    } else {
        out += "target           none\n";
    }
    out += &format!(
        "feature          [{:.6}, {:.6}, {:.6}]\n",
        s.feature[0], s.feature[1], s.feature[2]
    );
    out += &format!("error            {:.3e}\n", s.error);
    out += &format!("regime           {}\n", s.regime);
    if s.loop_speedup_milli != 0 {
        out += &format!(
            "loop bandwidth   {:.2} x the configured PI gains'\n",
            f64::from(s.loop_speedup_milli) / 1000.0
        );
    }
    if let Some(arm) = explain::arm(s) {
        out += &format!("arm              {arm}\n");
    }
    if s.extrapolating != 0 {
        out += &format!(
            "extrapolating    {} (outside the network's training range)\n",
            extrapolating::describe(s.extrapolating)
        );
    }
    out += &format!("plant connected  {}\n", s.plant_connected == 1);
    if s.feature_age_us == u64::MAX {
        out += "feature age      none received\n";
    } else {
        out += &format!("feature age      {} us\n", s.feature_age_us);
    }
    out += &format!("cycles           {}\n", s.cycles);
    out += &format!("deadline misses  {}\n", s.deadline_misses);
    out += &format!("rejected feats   {}\n", explain::rejections(s));
    out += &format!("camera           {}\n", explain::camera(s));
    out += &format!(
        "estimator        noise [{:.2e}, {:.2e}, {:.2e}], freshness limit {:.1} ms, \
         prediction sigma {:.2e}, unit scale {}\n",
        s.feature_noise[0],
        s.feature_noise[1],
        s.feature_noise[2],
        s.freshness_limit_us as f64 / 1000.0,
        s.prediction_sigma,
        s.unit_scale
    );
    out += &format!("hand velocity    {}\n", explain::hand(s));
    out += &format!("dropped samples  {}\n", s.dropped);
    out += &format!("trigger          {}\n", trigger::name(s.trigger));
    out += &format!("real-time        {}\n", rt_text(s));
    out += &format!("iceoryx2         {}\n", iox_text(s));
    if s.collect_target > 0 {
        out += &format!("collected        {}/{}\n", s.collected, s.collect_target);
    }
    out += &adapt_text(s);
    out
}

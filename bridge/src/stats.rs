//! The bridge's counters, shared between its threads (atomics only, plus one small lock for the
//! latency samples), and the status JSON built from them (`docs/ipc.md`, "Bridge"). Nothing here
//! blocks the local loop for longer than a counter update.

use crate::clock::Estimate;
use crate::envelope::DropReason;
use serde_json::{json, Value};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;

/// Counters of one bridged stream or service.
#[derive(Debug, Default)]
pub struct Flow {
    /// Messages forwarded (exported: published on Zenoh; imported: published locally; services:
    /// answers delivered).
    pub forwarded: AtomicU64,
    /// Messages shed from a full bounded queue (the oldest).
    pub shed: AtomicU64,
    /// Imported: gaps in the sender's sequence numbers (lost on the link or shed by the sender).
    pub lost: AtomicU64,
    /// Imported: received before the peer's clock was measured, so their time stamps could not
    /// be mapped; dropped.
    pub unsynced: AtomicU64,
    /// Services: requests that got no answer in time, or a failed one.
    pub failed: AtomicU64,
    /// Imported: the last sequence number seen.
    last_seq: AtomicU64,
}

impl Flow {
    /// Counts the gap before `seq` (a sequence that goes back is a restarted peer: no gap).
    pub fn saw_seq(&self, seq: u64) {
        let last = self.last_seq.swap(seq, Relaxed);
        if last != 0 && seq > last + 1 {
            self.lost.fetch_add(seq - last - 1, Relaxed);
        }
    }
}

/// Link latency samples kept for the status percentiles.
const LATENCY_RING: usize = 4096;

/// Everything the status shows.
#[derive(Debug)]
pub struct Stats {
    /// Drops of received messages, by [`DropReason::index`].
    pub dropped: [AtomicU64; 6],
    /// The contract version of the last peer that spoke another one (0: none).
    pub peer_contract_version: AtomicU32,
    /// A version mismatch was logged already (it is logged once).
    pub version_logged: AtomicBool,
    /// Clock estimate valid.
    pub clock_valid: AtomicBool,
    /// Peer clock minus local clock, ns.
    pub clock_offset_ns: AtomicI64,
    /// Round trip of the best exchange, ns.
    pub clock_rtt_ns: AtomicU64,
    /// One-way latency estimate, ns.
    pub clock_one_way_ns: AtomicU64,
    /// Ping exchanges done.
    pub clock_exchanges: AtomicU64,
    /// Pings without an answer.
    pub clock_unanswered: AtomicU64,
    latency: Mutex<(Vec<u64>, usize, u64)>,
}

impl Default for Stats {
    fn default() -> Self {
        Self {
            dropped: Default::default(),
            peer_contract_version: AtomicU32::new(0),
            version_logged: AtomicBool::new(false),
            clock_valid: AtomicBool::new(false),
            clock_offset_ns: AtomicI64::new(0),
            clock_rtt_ns: AtomicU64::new(0),
            clock_one_way_ns: AtomicU64::new(0),
            clock_exchanges: AtomicU64::new(0),
            clock_unanswered: AtomicU64::new(0),
            latency: Mutex::new((Vec::with_capacity(LATENCY_RING), 0, 0)),
        }
    }
}

impl Stats {
    /// Counts a dropped message; a contract-version mismatch is logged once (returns true the
    /// first time, for the caller to log) and its version kept.
    pub fn drop_for(&self, reason: DropReason) -> bool {
        self.dropped[reason.index()].fetch_add(1, Relaxed);
        if let DropReason::ContractVersion { peer, .. } = reason {
            self.peer_contract_version.store(peer, Relaxed);
            return !self.version_logged.swap(true, Relaxed);
        }
        false
    }

    /// Sets the clock estimate.
    pub fn set_clock(&self, e: Estimate, exchanges: u64) {
        self.clock_offset_ns.store(e.offset_ns, Relaxed);
        self.clock_rtt_ns.store(e.rtt_ns, Relaxed);
        self.clock_one_way_ns.store(e.one_way_ns, Relaxed);
        self.clock_exchanges.store(exchanges, Relaxed);
        self.clock_valid.store(true, Relaxed);
    }

    /// The offset, if measured.
    pub fn offset(&self) -> Option<i64> {
        self.clock_valid
            .load(Relaxed)
            .then(|| self.clock_offset_ns.load(Relaxed))
    }

    /// Records one message's link latency (receipt minus its mapped send time), ns.
    pub fn record_latency(&self, ns: u64) {
        let mut g = self.latency.lock().unwrap_or_else(|p| p.into_inner());
        let (ring, next, count) = &mut *g;
        if ring.len() < LATENCY_RING {
            ring.push(ns);
        } else {
            ring[*next] = ns;
        }
        *next = (*next + 1) % LATENCY_RING;
        *count += 1;
    }

    /// Percentiles of the last link latencies, µs.
    fn latency_json(&self) -> Value {
        let (mut v, count) = {
            let g = self.latency.lock().unwrap_or_else(|p| p.into_inner());
            (g.0.clone(), g.2)
        };
        if v.is_empty() {
            return json!({ "count": 0 });
        }
        v.sort_unstable();
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
        json!({
            "count": count,
            "window": v.len(),
            "p50_us": q(0.5),
            "p99_us": q(0.99),
            "max_us": q(1.0),
        })
    }
}

fn flow_json(f: &Flow) -> Value {
    json!({
        "forwarded": f.forwarded.load(Relaxed),
        "shed": f.shed.load(Relaxed),
        "lost": f.lost.load(Relaxed),
        "unsynced": f.unsynced.load(Relaxed),
        "failed": f.failed.load(Relaxed),
    })
}

/// The status document: `flows` are (name, direction, counters).
pub fn status_json(
    name: &str,
    key_prefix: &str,
    stats: &Stats,
    flows: &[(&str, &str, &Flow)],
) -> Value {
    let mut dropped = serde_json::Map::new();
    for (i, r) in DropReason::ALL.iter().enumerate() {
        dropped.insert((*r).into(), stats.dropped[i].load(Relaxed).into());
    }
    let mut fl = serde_json::Map::new();
    for (n, dir, f) in flows {
        let mut v = flow_json(f);
        v["direction"] = (*dir).into();
        fl.insert((*n).into(), v);
    }
    let peer_v = stats.peer_contract_version.load(Relaxed);
    json!({
        "name": name,
        "key_prefix": key_prefix,
        "contract_version": handeye_contract::ipc::CONTRACT_VERSION,
        "peer_contract_mismatch": if peer_v == 0 { Value::Null } else { peer_v.into() },
        "clock": {
            "synced": stats.clock_valid.load(Relaxed),
            "offset_ns": stats.clock_offset_ns.load(Relaxed),
            "rtt_ns": stats.clock_rtt_ns.load(Relaxed),
            "one_way_ns": stats.clock_one_way_ns.load(Relaxed),
            "exchanges": stats.clock_exchanges.load(Relaxed),
            "unanswered": stats.clock_unanswered.load(Relaxed),
        },
        "link_latency": stats.latency_json(),
        "dropped": dropped,
        "flows": fl,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_as_lost_and_a_restart_does_not() {
        let f = Flow::default();
        for s in [1, 2, 5, 6, 1, 2] {
            f.saw_seq(s);
        }
        assert_eq!(f.lost.load(Relaxed), 2);
    }

    #[test]
    fn a_version_mismatch_is_logged_once_and_counted_each_time() {
        let s = Stats::default();
        let r = DropReason::ContractVersion { peer: 99, ours: 7 };
        assert!(s.drop_for(r));
        assert!(!s.drop_for(r));
        assert!(!s.drop_for(DropReason::NonFinite));
        let j = status_json("b", "k", &s, &[]);
        assert_eq!(j["dropped"]["contract_version"], 2);
        assert_eq!(j["dropped"]["non_finite"], 1);
        assert_eq!(j["peer_contract_mismatch"], 99);
    }

    #[test]
    fn latency_percentiles_come_from_the_samples() {
        let s = Stats::default();
        for us in 1..=100u64 {
            s.record_latency(us * 1_000);
        }
        let j = status_json("b", "k", &s, &[]);
        assert_eq!(j["link_latency"]["count"], 100);
        assert_eq!(j["link_latency"]["max_us"], 100.0);
        assert_eq!(j["link_latency"]["p50_us"], 51.0);
    }
}

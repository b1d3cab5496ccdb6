//! The Zenoh session and the bridge's own keys on it: the session's configuration
//! ([`zenoh_config`]), the clock ping (its answer and the **clock thread**, [`crate::clock`]),
//! and the status queryable.

use crate::clock::{Exchange, OffsetEstimator};
use crate::config::{BridgeConfig, Mode};
use crate::envelope::DropReason;
use crate::stats::Stats;
use anyhow::{Context, Result};
use handeye_contract::clock::{monotonic_ns, sleep_until_ns};
use handeye_contract::ipc::CONTRACT_VERSION;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::query::{Query, QueryTarget, Queryable};
use zenoh::Wait;

/// Magic of a clock answer: `HEZC`, contract version (u32), the answerer's CLOCK_MONOTONIC ns
/// (u64), its name.
const CLOCK_MAGIC: [u8; 4] = *b"HEZC";

/// Builds the Zenoh config: the file (if any), then the `[zenoh]` keys on top.
pub fn zenoh_config(cfg: &BridgeConfig) -> Result<zenoh::Config> {
    let z = &cfg.zenoh;
    let mut c = match &z.config_file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("{f}: cannot read the Zenoh config: {e}"))?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh config key {k} = {v}: {e}"))
    };
    let mode = match z.mode {
        Mode::Peer => "peer",
        Mode::Client => "client",
    };
    set(&mut c, "mode", format!("{mode:?}"))?;
    if !z.listen.is_empty() {
        set(
            &mut c,
            "listen/endpoints",
            serde_json::to_string(&z.listen)?,
        )?;
    }
    if !z.connect.is_empty() {
        set(
            &mut c,
            "connect/endpoints",
            serde_json::to_string(&z.connect)?,
        )?;
    }
    set(
        &mut c,
        "scouting/multicast/enabled",
        z.multicast_scouting.to_string(),
    )?;
    Ok(c)
}

/// Opens the Zenoh session of `cfg`.
pub(super) fn open(cfg: &BridgeConfig) -> Result<zenoh::Session> {
    zenoh::open(zenoh_config(cfg)?)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the Zenoh session: {e}"))
}

/// The clock's Zenoh side: kept until the bridge stops.
pub(super) struct Clock {
    _answer: Queryable<()>,
    /// The clock thread (it ends when `halt` is set).
    pub thread: JoinHandle<()>,
}

/// Answers the peer's pings on `<key_prefix>/bridge/clock/<name>`, and starts the clock thread
/// that pings the peer (`bridge.clock_peer`, or every bridge under the prefix).
pub(super) fn start_clock(
    session: &zenoh::Session,
    cfg: &BridgeConfig,
    stats: &Arc<Stats>,
    halt: &Arc<AtomicBool>,
) -> Result<Clock> {
    let clock_key = |n: &str| format!("{}/bridge/clock/{n}", cfg.zenoh.key_prefix);
    let own_name = cfg.name.clone();
    let answer = session
        .declare_queryable(clock_key(&cfg.name))
        .callback(move |query: Query| {
            let mut b = Vec::with_capacity(16 + own_name.len());
            b.extend_from_slice(&CLOCK_MAGIC);
            b.extend_from_slice(&CONTRACT_VERSION.to_le_bytes());
            b.extend_from_slice(&monotonic_ns().to_le_bytes());
            b.extend_from_slice(own_name.as_bytes());
            let _ = query.reply(query.key_expr().clone(), b).wait();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the clock queryable: {e}"))?;
    let (sess_c, st_c, halt_c) = (session.clone(), stats.clone(), halt.clone());
    // The peer's clock key, or every bridge's under the prefix (`bridge.clock_peer` empty).
    let (all_clocks, me) = (
        clock_key(cfg.clock_peer.as_deref().unwrap_or("*")),
        cfg.name.clone(),
    );
    let (ping, window) = (
        Duration::from_millis(cfg.clock_ping_interval_ms),
        cfg.clock_window,
    );
    let thread = std::thread::Builder::new()
        .name("clock".into())
        .spawn(move || clock_loop(sess_c, all_clocks, me, ping, window, st_c, halt_c))
        .context("starting the clock thread")?;
    Ok(Clock {
        _answer: answer,
        thread,
    })
}

fn clock_loop(
    session: zenoh::Session,
    key: String,
    me: String,
    period: Duration,
    window: usize,
    stats: Arc<Stats>,
    halt: Arc<AtomicBool>,
) {
    let mut est = OffsetEstimator::new(window);
    let mut next = monotonic_ns();
    // The first peer that answered, to warn once when a second one does: their clocks would be
    // mixed into one offset.
    let mut peer_name: Option<Vec<u8>> = None;
    let mut warned = false;
    while !halt.load(Relaxed) {
        next += period.as_nanos() as u64;
        let t0 = monotonic_ns();
        let mut answered = false;
        if let Ok(replies) = session
            .get(key.as_str())
            .target(QueryTarget::All)
            .timeout(period)
            .wait()
        {
            while let Ok(reply) = replies.recv() {
                let t3 = monotonic_ns();
                let Ok(sample) = reply.result() else { continue };
                let b = sample.payload().to_bytes();
                if b.len() < 16 || b[0..4] != CLOCK_MAGIC || &b[16..] == me.as_bytes() {
                    continue;
                }
                let version = u32::from_le_bytes(b[4..8].try_into().expect("4"));
                if version != CONTRACT_VERSION {
                    let r = DropReason::ContractVersion {
                        peer: version,
                        ours: CONTRACT_VERSION,
                    };
                    if stats.drop_for(r) {
                        eprintln!(
                            "handeye-bridge: the peer bridge {:?} speaks contract {version}, \
                             this one {CONTRACT_VERSION}: its messages are refused",
                            String::from_utf8_lossy(&b[16..])
                        );
                    }
                    continue;
                }
                match &peer_name {
                    None => peer_name = Some(b[16..].to_vec()),
                    Some(n) if n.as_slice() != &b[16..] && !warned => {
                        warned = true;
                        eprintln!(
                            "handeye-bridge: warning: bridges {:?} and {:?} both answer the clock \
                             ping under this key prefix; their clocks are mixed into one offset: \
                             set bridge.clock_peer to the bridge whose streams this one imports",
                            String::from_utf8_lossy(n),
                            String::from_utf8_lossy(&b[16..])
                        );
                    }
                    Some(_) => {}
                }
                let peer = u64::from_le_bytes(b[8..16].try_into().expect("8"));
                if est.add(Exchange { t0, peer, t3 }) {
                    answered = true;
                }
            }
        }
        if answered {
            if let Some(e) = est.estimate() {
                stats.set_clock(e, est.exchanges());
            }
        } else {
            stats.clock_unanswered.fetch_add(1, Relaxed);
        }
        let _ = sleep_until_ns(next.max(monotonic_ns()));
    }
}

/// Answers `key` (`<key_prefix>/bridge/<name>/status`) with the status document `doc` makes.
pub(super) fn status_queryable<F>(
    session: &zenoh::Session,
    key: &str,
    doc: Arc<F>,
) -> Result<Queryable<()>>
where
    F: Fn() -> serde_json::Value + Send + Sync + 'static,
{
    session
        .declare_queryable(key.to_string())
        .callback(move |query: Query| {
            let _ = query
                .reply(query.key_expr().clone(), doc().to_string())
                .wait();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the status queryable: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_config::IpcOverrides;
    use std::path::Path;

    fn repo(rel: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
    }

    /// The TLS and access-control examples of docs/security.md (the daemon host's and the
    /// operator's) are valid Zenoh configs, and the files under deploy/ are the same text (the
    /// integration test `bridge::tls` runs them).
    #[test]
    fn the_security_example_is_a_zenoh_config() {
        for f in [
            "deploy/zenoh-daemon-host.json5",
            "deploy/zenoh-operator.json5",
        ] {
            let file = repo(f);
            zenoh::Config::from_file(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            let text = std::fs::read_to_string(&file).unwrap();
            let body: String = text
                .lines()
                .filter(|l| !l.starts_with("//"))
                .map(|l| format!("{l}\n"))
                .collect();
            let doc = std::fs::read_to_string(repo("docs/security.md")).unwrap();
            assert!(
                doc.contains(&body),
                "docs/security.md's example differs from {}",
                file.display()
            );
        }
    }

    #[test]
    fn the_example_bridge_configs_make_zenoh_configs() {
        for f in ["config/bridge-plant.toml", "config/bridge-daemon.toml"] {
            let cfg = BridgeConfig::from_file(&repo(f), &IpcOverrides::default()).unwrap();
            let z = zenoh_config(&cfg).unwrap();
            let s = format!("{z}");
            assert!(s.contains("7447"), "{f}: {s}");
        }
    }
}

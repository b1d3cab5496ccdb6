//! The running bridge: one Zenoh session, one thread that owns every iceoryx2 port (they are not
//! `Send`), and bounded queues between the two that shed their oldest message when full, so that
//! neither a slow network nor a flooding peer ever blocks the local side.
//!
//! Modules, by responsibility:
//! - [`session`]: the Zenoh session's configuration, the clock ping and the status queryable.
//! - [`streams`]: the forwarders per publish-subscribe stream (exported and imported), and the
//!   sender thread.
//! - [`query`]: the request-response services as Zenoh queries (imported: an iceoryx2 server
//!   and a query worker; exported: queryables and an iceoryx2 client).
//! - [`local`]: the local thread, which builds and polls every iceoryx2 port.
//! - here: [`run`], which wires them, writes the status and stops them; the shedding queue and
//!   the receiving check they share.
//!
//! Threads:
//! - **local** ([`local`]): every `poll_interval_us`, to an absolute deadline. Drains the
//!   subscribers of the exported streams into the outbound queues (envelopes); publishes what
//!   the inbound queues hold on the imported streams; takes the requests of the imported
//!   services' iceoryx2 servers and answers them from the query results; sends the queries of the
//!   exported services to the local daemon through iceoryx2 clients and replies to Zenoh.
//! - **sender** ([`streams`]): publishes the outbound envelopes on Zenoh (congestion control
//!   `Block`: when the link stalls, this thread waits and the outbound queue sheds the oldest).
//! - **query workers** ([`query`]), one per imported service: a Zenoh `get` per forwarded
//!   request.
//! - **clock** ([`session`]): pings the peer bridge ([`crate::clock`]) every
//!   `clock_ping_interval_ms`.
//! - Zenoh's own threads run the subscriber and queryable callbacks, which decode, check and
//!   map ([`crate::envelope`]), then push into the inbound queues.
//! - **main**: the status (file, log line, Zenoh status key) and shutdown.

mod local;
mod query;
mod session;
mod streams;

pub use query::{read_only_key, ReadOnly};
pub use session::zenoh_config;

use crate::clock::to_local;
use crate::config::BridgeConfig;
use crate::envelope::{self, Wire};
use crate::stats::{status_json, Flow, Stats};
use anyhow::{Context, Result};
use crossbeam_queue::ArrayQueue;
use handeye_contract::clock::{monotonic_ns, sleep_until_ns};
use handeye_contract::ipc::CONTRACT_VERSION;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use zenoh::Wait;

/// A bounded queue that sheds its oldest entry when full, counting it.
struct Shedding<T> {
    q: ArrayQueue<T>,
}

impl<T> Shedding<T> {
    fn new(depth: usize) -> Self {
        Self {
            q: ArrayQueue::new(depth),
        }
    }
    fn push(&self, v: T, flow: &Flow) {
        if self.q.force_push(v).is_some() {
            flow.shed.fetch_add(1, Relaxed);
        }
    }
    fn pop(&self) -> Option<T> {
        self.q.pop()
    }
}

/// Decodes, checks and maps an envelope arriving for `T`; counts a drop and logs a contract
/// mismatch once. Returns the message and the sender's send time mapped into this host's clock.
fn receive<T: Wire>(bytes: &[u8], stats: &Stats, flow: &Flow, what: &str) -> Option<(T, u64)> {
    let (mut v, meta) = match envelope::decode::<T>(bytes) {
        Ok(x) => x,
        Err(reason) => {
            if stats.drop_for(reason) {
                eprintln!(
                    "handeye-bridge: refusing the peer on {what}: {reason}; its messages are \
                     dropped and counted (status: dropped.contract_version) until both sides \
                     run the same contract"
                );
            }
            return None;
        }
    };
    let Some(offset) = stats.offset() else {
        flow.unsynced.fetch_add(1, Relaxed);
        return None;
    };
    flow.saw_seq(meta.seq);
    v.map_times(&|t| to_local(t, offset));
    Some((v, to_local(meta.send_time_ns, offset)))
}

/// What wiring the Zenoh side shares: the session, the counters, the local thread to wake, the
/// queue depth, the halt flag of the bridge's threads, and every flow made (for the status).
struct Wiring<'a> {
    session: &'a zenoh::Session,
    stats: &'a Arc<Stats>,
    local: std::thread::Thread,
    halt: &'a Arc<AtomicBool>,
    depth: usize,
    flows: Vec<(String, &'static str, Arc<Flow>)>,
}

impl Wiring<'_> {
    /// A new flow's counters, listed in the status under `name` and `dir`.
    fn flow(&mut self, name: &str, dir: &'static str) -> Arc<Flow> {
        let f = Arc::new(Flow::default());
        self.flows.push((name.into(), dir, f.clone()));
        f
    }
}

/// Runs the bridge until `stop` is set.
pub fn run(cfg: &BridgeConfig, stop: &'static AtomicBool) -> Result<()> {
    let session = session::open(cfg)?;
    let stats = Arc::new(Stats::default());
    let halt = Arc::new(AtomicBool::new(false));

    // The local thread is created first (its handle is needed to wake it), and receives the
    // plan of the ports it builds once the Zenoh side exists.
    let started = local::spawn(
        cfg.ipc.clone(),
        cfg.name.clone(),
        cfg.poll_interval_ns,
        halt.clone(),
    )?;
    let mut w = Wiring {
        session: &session,
        stats: &stats,
        local: started.thread.thread().clone(),
        halt: &halt,
        depth: cfg.queue_depth,
        flows: Vec::new(),
    };
    let mut plan = local::Plan::default();
    let mut streams = streams::wire(cfg, &mut w, &mut plan)?;
    let queries = query::wire(cfg, &mut w, &mut plan)?;
    let (local, flows) = (w.local, w.flows);
    started.plan.send(plan).ok();
    started
        .ready
        .recv()
        .context("the local thread ended during set-up")??;

    let sender = streams::spawn_sender(&mut streams, halt.clone())?;
    let clock = session::start_clock(&session, cfg, &stats, &halt)?;

    // Status: a queryable on <prefix>/bridge/<name>/status, a file and a log line.
    let status_key = format!("{}/bridge/{}/status", cfg.zenoh.key_prefix, cfg.name);
    let flows = Arc::new(flows);
    let doc = {
        let (flows, stats, name, kp) = (
            flows.clone(),
            stats.clone(),
            cfg.name.clone(),
            cfg.zenoh.key_prefix.clone(),
        );
        move || {
            let f: Vec<(&str, &str, &Flow)> = flows
                .iter()
                .map(|(n, d, f)| (n.as_str(), *d, f.as_ref()))
                .collect();
            status_json(&name, &kp, &stats, &f)
        }
    };
    let doc = Arc::new(doc);
    let _status_q = session::status_queryable(&session, &status_key, doc.clone())?;
    eprintln!(
        "handeye-bridge {}: contract {CONTRACT_VERSION}, prefix {:?}, keys {}/*, status key {status_key}",
        cfg.name, cfg.ipc.service_prefix, cfg.zenoh.key_prefix
    );

    let period = cfg.status_interval_ms * 1_000_000;
    let mut next = monotonic_ns() + period;
    while !stop.load(Relaxed) && !started.thread.is_finished() {
        let _ = sleep_until_ns(next.min(monotonic_ns() + 50_000_000));
        if monotonic_ns() < next {
            continue;
        }
        next += period;
        let d = doc();
        if let Some(f) = &cfg.status_file {
            let tmp = format!("{f}.tmp");
            if std::fs::write(&tmp, format!("{d}\n")).is_ok() {
                let _ = std::fs::rename(&tmp, f);
            }
        }
        eprintln!(
            "handeye-bridge {}: clock offset {} ns, one-way {} ns; link latency {}; dropped {}",
            cfg.name,
            d["clock"]["offset_ns"],
            d["clock"]["one_way_ns"],
            d["link_latency"],
            d["dropped"]
        );
    }
    halt.store(true, Relaxed);
    local.unpark();
    let _ = started.thread.join();
    sender.thread().unpark();
    let _ = sender.join();
    let _ = clock.thread.join();
    for w in queries.workers {
        w.thread().unpark();
        let _ = w.join();
    }
    let _ = session.close().wait();
    Ok(())
}

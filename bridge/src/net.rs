//! The running bridge: one Zenoh session, one thread that owns every iceoryx2 port (they are not
//! `Send`), and bounded queues between the two that shed their oldest message when full, so that
//! neither a slow network nor a flooding peer ever blocks the local side.
//!
//! Threads:
//! - **local** (`run_local`): every `poll_interval_us`, to an absolute deadline. Drains the
//!   subscribers of the exported streams into the outbound queues (envelopes); publishes what
//!   the inbound queues hold on the imported streams; takes the requests of the imported
//!   services' iceoryx2 servers and answers them from the query results; sends the queries of the
//!   exported services to the local daemon through iceoryx2 clients and replies to Zenoh.
//! - **sender**: publishes the outbound envelopes on Zenoh (congestion control `Block`: when the
//!   link stalls, this thread waits and the outbound queue sheds the oldest).
//! - **query workers**, one per imported service: a Zenoh `get` per forwarded request.
//! - **clock**: pings the peer bridge ([`crate::clock`]) every `clock_ping_interval_ms`.
//! - Zenoh's own threads run the subscriber and queryable callbacks, which decode, check and
//!   map ([`crate::envelope`]), then push into the inbound queues.
//! - **main**: the status (file, log line, Zenoh status key) and shutdown.

use crate::clock::{to_local, Exchange, OffsetEstimator};
use crate::config::{BridgeConfig, Mode, Rpc, Stream};
use crate::envelope::{self, DropReason, Wire};
use crate::stats::{status_json, Flow, Stats};
use anyhow::{Context, Result};
use crossbeam_queue::ArrayQueue;
use handeye_contract::clock::{monotonic_ns, sleep_until_ns};
use handeye_contract::ipc::{
    self, qos, Command, FeatureSample, GroundTruth, HandState, IoxService, ReportRequest,
    ReportResponse, Request, Response, Status, CONTRACT_VERSION,
};
use iceoryx2::port::client::Client;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::response::Response as IoxResponse;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{Query, QueryTarget};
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

fn priority(s: Stream) -> Priority {
    match s {
        Stream::Features | Stream::Commands | Stream::HandState => Priority::RealTime,
        Stream::GroundTruth | Stream::Status => Priority::Data,
    }
}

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

// ---------------------------------------------------------------- local side: ports

trait Export {
    /// Moves every received sample into the outbound queue; true if any.
    fn pump(&mut self) -> bool;
}

struct ExportStream<T: Wire> {
    sub: IoxSubscriber<IoxService, T, ()>,
    out: Arc<Shedding<Vec<u8>>>,
    flow: Arc<Flow>,
    seq: u64,
}

impl<T: Wire> Export for ExportStream<T> {
    fn pump(&mut self) -> bool {
        let mut any = false;
        while let Ok(Some(s)) = self.sub.receive() {
            self.seq += 1;
            let mut buf = Vec::with_capacity(envelope::envelope_len::<T>());
            envelope::encode(s.payload(), monotonic_ns(), self.seq, &mut buf);
            self.out.push(buf, &self.flow);
            any = true;
        }
        any
    }
}

trait Import {
    fn pump(&mut self);
}

/// An imported message and its sender's send time in this host's clock.
type Inbound<T> = (T, u64);
/// The queue between an imported stream's Zenoh subscriber and the local thread.
type InboundQueue<T> = Arc<Shedding<Inbound<T>>>;

struct ImportStream<T: Wire> {
    publ: IoxPublisher<IoxService, T, ()>,
    inq: Arc<Shedding<Inbound<T>>>,
    flow: Arc<Flow>,
    stats: Arc<Stats>,
    notifier: Option<Notifier<IoxService>>,
}

impl<T: Wire> Import for ImportStream<T> {
    fn pump(&mut self) {
        while let Some((mut v, sent)) = self.inq.pop() {
            // The link's added latency: from the sending bridge's take of the message to its
            // publication here (Zenoh, both queues, this thread's wake-up). Features carry it
            // to the daemon (`FeatureSample.link_latency_ns`, contract 9).
            let link = monotonic_ns().saturating_sub(sent);
            self.stats.record_latency(link);
            v.add_link_latency(link);
            if self.publ.send_copy(v).is_ok() {
                self.flow.forwarded.fetch_add(1, Relaxed);
            }
            if let Some(n) = &self.notifier {
                let _ = n.notify();
            }
        }
    }
}

/// A request taken from a local client, forwarded to Zenoh by a query worker.
struct Forward {
    id: u64,
    /// The Zenoh key to query (`control` splits read-only status requests off, see
    /// [`read_only_key`]).
    key: Arc<str>,
    bytes: Vec<u8>,
}

/// The key of the read-only part of a service (`<key>/read`): `control`'s status requests and
/// `report`'s summaries and logs, so that Zenoh's access control can let an operator read
/// status and reports without letting it set targets or reset reports (`docs/security.md`, "Zenoh TLS and access control").
pub fn read_only_key(key: &str) -> String {
    format!("{key}/read")
}

/// Whether a request only reads (a `control` status request; a report other than a reset).
pub trait ReadOnly {
    /// True if answering it changes nothing in the daemon.
    fn read_only(&self) -> bool;
}

impl ReadOnly for Request {
    fn read_only(&self) -> bool {
        self.kind == handeye_contract::ipc::RequestKind::Status as u32
    }
}

impl ReadOnly for ReportRequest {
    fn read_only(&self) -> bool {
        // A reset clears the daemon's histograms.
        self.kind != handeye_contract::ipc::report_kind::RESET
    }
}

trait Offer {
    fn pump(&mut self, now: u64);
}

/// A request received by an iceoryx2 server of ours.
type ActiveRequest<Req, Resp> =
    iceoryx2::active_request::ActiveRequest<IoxService, Req, (), Resp, ()>;
/// A request sent by an iceoryx2 client of ours, waiting for its response.
type PendingResponse<Req, Resp> =
    iceoryx2::pending_response::PendingResponse<IoxService, Req, (), Resp, ()>;
/// An exported stream: what it is, its queue toward Zenoh, its counters.
type ExportPlan = (Stream, Arc<Shedding<Vec<u8>>>, Arc<Flow>);

/// An imported service: an iceoryx2 server here, answered by the remote daemon over Zenoh.
struct OfferedService<Req: Wire, Resp: Wire> {
    server: Server<IoxService, Req, (), Resp, ()>,
    /// The key of every request, and for `control` the read-only key of status requests.
    key: Arc<str>,
    read_only_key: Option<Arc<str>>,
    /// (id, deadline ns, the request) of every request waiting for its answer.
    pending: Vec<(u64, u64, ActiveRequest<Req, Resp>)>,
    next_id: u64,
    to_worker: Arc<Shedding<Forward>>,
    from_worker: Arc<ArrayQueue<(u64, Resp)>>,
    worker: std::thread::Thread,
    flow: Arc<Flow>,
    timeout_ns: u64,
}

impl<Req: Wire + ReadOnly, Resp: Wire> Offer for OfferedService<Req, Resp> {
    fn pump(&mut self, now: u64) {
        while let Ok(Some(active)) = self.server.receive() {
            self.next_id += 1;
            let mut bytes = Vec::with_capacity(envelope::envelope_len::<Req>());
            envelope::encode(active.payload(), now, self.next_id, &mut bytes);
            let key = match &self.read_only_key {
                Some(k) if active.payload().read_only() => k.clone(),
                _ => self.key.clone(),
            };
            self.to_worker.push(
                Forward {
                    id: self.next_id,
                    key,
                    bytes,
                },
                &self.flow,
            );
            self.pending
                .push((self.next_id, now + self.timeout_ns, active));
            self.worker.unpark();
        }
        while let Some((id, resp)) = self.from_worker.pop() {
            if let Some(i) = self.pending.iter().position(|p| p.0 == id) {
                let (_, _, active) = self.pending.swap_remove(i);
                if active.send_copy(resp).is_ok() {
                    self.flow.forwarded.fetch_add(1, Relaxed);
                }
            }
        }
        // Requests whose answer never came: dropping the active request ends it; the client
        // times out as it would with a dead daemon.
        let before = self.pending.len();
        self.pending.retain(|p| p.1 > now);
        self.flow
            .failed
            .fetch_add((before - self.pending.len()) as u64, Relaxed);
    }
}

/// An exported service: Zenoh queries answered by the local daemon through an iceoryx2 client.
struct ServedService<Req: Wire, Resp: Wire> {
    client: Client<IoxService, Req, (), Resp, ()>,
    queries: Arc<Shedding<(Query, Req)>>,
    /// The one request in flight (the report service allows one per client).
    inflight: Option<(Query, PendingResponse<Req, Resp>, u64)>,
    flow: Arc<Flow>,
    timeout_ns: u64,
    seq: u64,
}

impl<Req: Wire, Resp: Wire> Offer for ServedService<Req, Resp> {
    fn pump(&mut self, now: u64) {
        loop {
            if let Some((query, pending, deadline)) = self.inflight.take() {
                match pending.receive() {
                    Ok(Some(resp)) => {
                        let r: IoxResponse<IoxService, Resp, ()> = resp;
                        self.seq += 1;
                        let mut bytes = Vec::with_capacity(envelope::envelope_len::<Resp>());
                        envelope::encode(r.payload(), monotonic_ns(), self.seq, &mut bytes);
                        if query.reply(query.key_expr().clone(), bytes).wait().is_ok() {
                            self.flow.forwarded.fetch_add(1, Relaxed);
                        }
                    }
                    Ok(None) if now < deadline => {
                        self.inflight = Some((query, pending, deadline));
                        return;
                    }
                    _ => {
                        self.flow.failed.fetch_add(1, Relaxed);
                        let _ = query.reply_err("no answer from the local daemon").wait();
                    }
                }
            }
            let Some((query, req)) = self.queries.pop() else {
                return;
            };
            match self.client.send_copy(req) {
                Ok(pending) => self.inflight = Some((query, pending, now + self.timeout_ns)),
                Err(_) => {
                    self.flow.failed.fetch_add(1, Relaxed);
                    let _ = query
                        .reply_err("the local daemon's service refused the request")
                        .wait();
                }
            }
        }
    }
}

/// What the local thread runs, built on that thread.
struct Local {
    _node: Node<IoxService>,
    exports: Vec<Box<dyn Export>>,
    imports: Vec<Box<dyn Import>>,
    offers: Vec<Box<dyn Offer>>,
}

/// The shared plumbing of one bridge.
struct Wiring {
    flows: Vec<(String, &'static str, Arc<Flow>)>,
}

impl Wiring {
    fn flow(&mut self, name: &str, dir: &'static str) -> Arc<Flow> {
        let f = Arc::new(Flow::default());
        self.flows.push((name.into(), dir, f.clone()));
        f
    }
}

/// Inbound queue and subscriber callback for one imported stream.
fn subscribe<T: Wire + Send>(
    session: &zenoh::Session,
    key: String,
    depth: usize,
    stats: Arc<Stats>,
    flow: Arc<Flow>,
    local: std::thread::Thread,
) -> Result<(InboundQueue<T>, zenoh::pubsub::Subscriber<()>)> {
    let q = Arc::new(Shedding::new(depth));
    let qc = q.clone();
    let what = key.clone();
    let sub = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            if let Some(v) = receive::<T>(&bytes, &stats, &flow, &what) {
                qc.push(v, &flow);
                local.unpark();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
    Ok((q, sub))
}

/// A query worker for an imported service: forwards each request as a Zenoh `get`.
#[allow(clippy::too_many_arguments)]
fn query_worker<Resp: Wire + Send>(
    session: zenoh::Session,
    timeout: Duration,
    from_local: Arc<Shedding<Forward>>,
    to_local: Arc<ArrayQueue<(u64, Resp)>>,
    stats: Arc<Stats>,
    flow: Arc<Flow>,
    local: std::thread::Thread,
    stop: Arc<AtomicBool>,
) {
    while !stop.load(Relaxed) {
        let Some(fwd) = from_local.pop() else {
            std::thread::park_timeout(Duration::from_millis(20));
            continue;
        };
        let key = fwd.key;
        let replies = match session
            .get(&*key)
            .payload(fwd.bytes)
            .target(QueryTarget::BestMatching)
            .timeout(timeout)
            .wait()
        {
            Ok(r) => r,
            Err(_) => {
                flow.failed.fetch_add(1, Relaxed);
                continue;
            }
        };
        let mut answered = false;
        while let Ok(reply) = replies.recv() {
            if answered {
                continue;
            }
            if let Ok(sample) = reply.result() {
                let bytes = sample.payload().to_bytes();
                if let Some((resp, sent)) = receive::<Resp>(&bytes, &stats, &flow, &key) {
                    stats.record_latency(monotonic_ns().saturating_sub(sent));
                    let _ = to_local.force_push((fwd.id, resp));
                    local.unpark();
                    answered = true;
                }
            }
        }
        if !answered {
            flow.failed.fetch_add(1, Relaxed);
        }
    }
}

/// Runs the bridge until `stop` is set.
pub fn run(cfg: &BridgeConfig, stop: &'static AtomicBool) -> Result<()> {
    let session = zenoh::open(zenoh_config(cfg)?)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the Zenoh session: {e}"))?;
    let stats = Arc::new(Stats::default());
    let mut w = Wiring { flows: Vec::new() };
    let halt = Arc::new(AtomicBool::new(false));
    let depth = cfg.queue_depth;
    let timeout = Duration::from_millis(cfg.query_timeout_ms);

    // The local thread is created first (its handle is needed to wake it), and receives the
    // queues it serves once they exist.
    let (setup_tx, setup_rx) = std::sync::mpsc::channel::<LocalPlan>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<()>>();
    let ipc_settings = cfg.ipc.clone();
    let poll_ns = cfg.poll_interval_ns;
    let halt_l = halt.clone();
    let name = cfg.name.clone();
    let local_thread = std::thread::Builder::new()
        .name("local".into())
        .spawn(move || {
            let plan = match setup_rx.recv() {
                Ok(p) => p,
                Err(_) => return,
            };
            let local = match build_local(&ipc_settings, &name, plan) {
                Ok(l) => {
                    let _ = ready_tx.send(Ok(()));
                    l
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            run_local(local, poll_ns, &halt_l);
        })
        .context("starting the local thread")?;
    let local = local_thread.thread().clone();

    let mut plan = LocalPlan {
        stats: stats.clone(),
        ..Default::default()
    };
    let mut _subs = Vec::new();
    let mut _queryables = Vec::new();
    let mut senders = Vec::new();
    let mut workers = Vec::new();

    for &s in &cfg.export_streams {
        let key = cfg.zenoh.key(s.suffix());
        let publ = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .priority(priority(s))
            .express(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the publisher on {key}: {e}"))?;
        let q = Arc::new(Shedding::new(depth));
        let flow = w.flow(s.suffix(), "export");
        senders.push((publ, q.clone(), flow.clone()));
        plan.exports.push((s, q, flow));
    }
    for &s in &cfg.import_streams {
        let key = cfg.zenoh.key(s.suffix());
        let flow = w.flow(s.suffix(), "import");
        let st = stats.clone();
        let l = local.clone();
        let f = flow.clone();
        macro_rules! sub {
            ($t:ty, $v:ident) => {{
                let (q, sub) = subscribe::<$t>(&session, key, depth, st, f, l)?;
                _subs.push(sub);
                plan.imports.push(ImportPlan::$v(q, flow));
            }};
        }
        match s {
            Stream::Features => sub!(FeatureSample, Features),
            Stream::Commands => sub!(Command, Commands),
            Stream::HandState => sub!(HandState, HandState),
            Stream::GroundTruth => sub!(GroundTruth, GroundTruth),
            Stream::Status => sub!(Status, Status),
        }
    }
    for &r in &cfg.import_services {
        let key = cfg.zenoh.key(r.suffix());
        let flow = w.flow(r.suffix(), "import");
        let to_worker = Arc::new(Shedding::new(depth));
        let (st, f, l, h, sess) = (
            stats.clone(),
            flow.clone(),
            local.clone(),
            halt.clone(),
            session.clone(),
        );
        macro_rules! worker {
            ($resp:ty, $v:ident) => {{
                let back = Arc::new(ArrayQueue::<(u64, $resp)>::new(depth));
                let (tw, b) = (to_worker.clone(), back.clone());
                let handle = std::thread::Builder::new()
                    .name(format!("query-{}", r.suffix()))
                    .spawn(move || query_worker::<$resp>(sess, timeout, tw, b, st, f, l, h))
                    .context("starting a query worker")?;
                let ro = Some(Arc::<str>::from(read_only_key(&key)));
                plan.offers.push(OfferPlan::$v(
                    OfferWiring {
                        key: key.into(),
                        read_only_key: ro,
                        to_worker,
                        worker: handle.thread().clone(),
                        flow,
                    },
                    back,
                ));
                workers.push(handle);
            }};
        }
        match r {
            Rpc::Control => worker!(Response, Control),
            Rpc::Report => worker!(ReportResponse, Report),
        }
    }
    for &r in &cfg.export_services {
        let key = cfg.zenoh.key(r.suffix());
        let flow = w.flow(r.suffix(), "export");
        macro_rules! queryable {
            ($req:ty, $v:ident) => {{
                let q = Arc::new(Shedding::<(Query, $req)>::new(depth));
                let keys = [(key.clone(), false), (read_only_key(&key), true)];
                for (key, read_only) in keys {
                let (qc, st, f, l, what) = (
                    q.clone(),
                    stats.clone(),
                    flow.clone(),
                    local.clone(),
                    key.clone(),
                );
                let qa = session
                    .declare_queryable(key.clone())
                    .callback(move |query: Query| {
                        let Some(bytes) = query.payload().map(|p| p.to_bytes().into_owned())
                        else {
                            st.drop_for(DropReason::Malformed);
                            return;
                        };
                        match envelope::decode::<$req>(&bytes) {
                            Ok((req, _)) if read_only && !req.read_only() => {
                                f.failed.fetch_add(1, Relaxed);
                                let _ = query
                                    .reply_err("this key takes read-only requests only")
                                    .wait();
                            }
                            Ok((req, _)) => {
                                qc.push((query, req), &f);
                                l.unpark();
                            }
                            Err(reason) => {
                                if st.drop_for(reason) {
                                    eprintln!("handeye-bridge: refusing the peer on {what}: {reason}");
                                }
                                let _ = query.reply_err(reason.to_string()).wait();
                            }
                        }
                    })
                    .wait()
                    .map_err(|e| anyhow::anyhow!("declaring the queryable on {key}: {e}"))?;
                _queryables.push(qa);
                }
                plan.served.push(ServedPlan::$v(q, flow));
            }};
        }
        match r {
            Rpc::Control => queryable!(Request, Control),
            Rpc::Report => queryable!(ReportRequest, Report),
        }
    }
    plan.notify_frame_event = cfg.notify_frame_event;
    plan.timeout_ns = cfg.query_timeout_ms * 1_000_000;
    setup_tx.send(plan).ok();
    ready_rx
        .recv()
        .context("the local thread ended during set-up")??;

    // Sender thread: outbound envelopes to Zenoh.
    let halt_s = halt.clone();
    let sender = std::thread::Builder::new()
        .name("sender".into())
        .spawn(move || {
            while !halt_s.load(Relaxed) {
                let mut any = false;
                for (publ, q, flow) in &senders {
                    while let Some(b) = q.pop() {
                        any = true;
                        if publ.put(b).wait().is_ok() {
                            flow.forwarded.fetch_add(1, Relaxed);
                        }
                    }
                }
                if !any {
                    std::thread::park_timeout(Duration::from_millis(5));
                }
            }
        })
        .context("starting the sender thread")?;
    // The local thread wakes the sender after each pump; give it the handle.
    SENDER.set(sender.thread().clone()).ok();

    // Clock: answer the peer's pings, and ping it.
    let clock_key = |n: &str| format!("{}/bridge/clock/{n}", cfg.zenoh.key_prefix);
    let own_name = cfg.name.clone();
    let _clock_q = session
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
    let clock = std::thread::Builder::new()
        .name("clock".into())
        .spawn(move || clock_loop(sess_c, all_clocks, me, ping, window, st_c, halt_c))
        .context("starting the clock thread")?;

    // Status: a queryable on <prefix>/bridge/<name>/status, a file and a log line.
    let status_key = format!("{}/bridge/{}/status", cfg.zenoh.key_prefix, cfg.name);
    let flows = Arc::new(w.flows);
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
    let d2 = doc.clone();
    let _status_q = session
        .declare_queryable(status_key.clone())
        .callback(move |query: Query| {
            let _ = query
                .reply(query.key_expr().clone(), d2().to_string())
                .wait();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the status queryable: {e}"))?;
    eprintln!(
        "handeye-bridge {}: contract {CONTRACT_VERSION}, prefix {:?}, keys {}/*, status key {status_key}",
        cfg.name, cfg.ipc.service_prefix, cfg.zenoh.key_prefix
    );

    let period = cfg.status_interval_ms * 1_000_000;
    let mut next = monotonic_ns() + period;
    while !stop.load(Relaxed) && !local_thread.is_finished() {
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
    let _ = local_thread.join();
    sender.thread().unpark();
    let _ = sender.join();
    let _ = clock.join();
    for w in workers {
        w.thread().unpark();
        let _ = w.join();
    }
    let _ = session.close().wait();
    Ok(())
}

static SENDER: std::sync::OnceLock<std::thread::Thread> = std::sync::OnceLock::new();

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
                            "handeye-bridge: warning: bridges {:?} and {:?} both answer the clock                              ping under this key prefix; their clocks are mixed into one offset:                              set bridge.clock_peer to the bridge whose streams this one imports",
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

// ---------------------------------------------------------------- the local thread

#[derive(Default)]
struct LocalPlan {
    exports: Vec<ExportPlan>,
    imports: Vec<ImportPlan>,
    offers: Vec<OfferPlan>,
    served: Vec<ServedPlan>,
    notify_frame_event: bool,
    timeout_ns: u64,
    /// Where the imported streams record their link latency.
    stats: Arc<Stats>,
}

enum ImportPlan {
    Features(Arc<Shedding<Inbound<FeatureSample>>>, Arc<Flow>),
    Commands(Arc<Shedding<Inbound<Command>>>, Arc<Flow>),
    HandState(Arc<Shedding<Inbound<HandState>>>, Arc<Flow>),
    GroundTruth(Arc<Shedding<Inbound<GroundTruth>>>, Arc<Flow>),
    Status(Arc<Shedding<Inbound<Status>>>, Arc<Flow>),
}

type ToWorker = Arc<Shedding<Forward>>;

struct OfferWiring {
    key: Arc<str>,
    read_only_key: Option<Arc<str>>,
    to_worker: ToWorker,
    worker: std::thread::Thread,
    flow: Arc<Flow>,
}

enum OfferPlan {
    Control(OfferWiring, Arc<ArrayQueue<(u64, Response)>>),
    Report(OfferWiring, Arc<ArrayQueue<(u64, ReportResponse)>>),
}

enum ServedPlan {
    Control(Arc<Shedding<(Query, Request)>>, Arc<Flow>),
    Report(Arc<Shedding<(Query, ReportRequest)>>, Arc<Flow>),
}

fn build_local(settings: &ipc::IpcSettings, name: &str, plan: LocalPlan) -> Result<Local> {
    let node = settings.node(&format!("handeye-bridge_{name}_{}", std::process::id()))?;
    let mut exports: Vec<Box<dyn Export>> = Vec::new();
    for (s, out, flow) in plan.exports {
        fn ex<T: Wire>(
            node: &Node<IoxService>,
            st: &ipc::IpcSettings,
            suffix: &str,
            out: Arc<Shedding<Vec<u8>>>,
            flow: Arc<Flow>,
        ) -> Result<Box<dyn Export>> {
            let svc = ipc::open_stream::<T>(node, st, suffix, qos::OBSERVER_BUFFER)?;
            let sub = svc
                .subscriber_builder()
                .buffer_size(qos::OBSERVER_BUFFER)
                .create()
                .with_context(|| format!("subscribing to {}", st.service_name(suffix)))?;
            Ok(Box::new(ExportStream {
                sub,
                out,
                flow,
                seq: 0,
            }))
        }
        let sfx = s.suffix();
        exports.push(match s {
            Stream::Features => ex::<FeatureSample>(&node, settings, sfx, out, flow)?,
            Stream::Commands => ex::<Command>(&node, settings, sfx, out, flow)?,
            Stream::HandState => ex::<HandState>(&node, settings, sfx, out, flow)?,
            Stream::GroundTruth => ex::<GroundTruth>(&node, settings, sfx, out, flow)?,
            Stream::Status => ex::<Status>(&node, settings, sfx, out, flow)?,
        });
    }
    let mut imports: Vec<Box<dyn Import>> = Vec::new();
    for p in plan.imports {
        fn im<T: Wire>(
            node: &Node<IoxService>,
            st: &ipc::IpcSettings,
            suffix: &str,
            inq: Arc<Shedding<Inbound<T>>>,
            flow: Arc<Flow>,
            stats: Arc<Stats>,
            notify: bool,
        ) -> Result<Box<dyn Import>> {
            let svc = ipc::open_stream::<T>(node, st, suffix, qos::LATEST_BUFFER)?;
            let publ = svc
                .publisher_builder()
                .create()
                .with_context(|| format!("publishing on {}", st.service_name(suffix)))?;
            let notifier = if notify {
                let ev = ipc::open_frame_event(node, st)?;
                Some(
                    ev.notifier_builder()
                        .create()
                        .context("frame_event notifier")?,
                )
            } else {
                None
            };
            Ok(Box::new(ImportStream {
                publ,
                inq,
                flow,
                stats,
                notifier,
            }))
        }
        let n = plan.notify_frame_event;
        let st = || plan.stats.clone();
        imports.push(match p {
            ImportPlan::Features(q, f) => im(&node, settings, "features", q, f, st(), n)?,
            ImportPlan::Commands(q, f) => im(&node, settings, "commands", q, f, st(), false)?,
            ImportPlan::HandState(q, f) => im(&node, settings, "hand_state", q, f, st(), false)?,
            ImportPlan::GroundTruth(q, f) => {
                im(&node, settings, "ground_truth", q, f, st(), false)?
            }
            ImportPlan::Status(q, f) => im(&node, settings, "status", q, f, st(), false)?,
        });
    }
    let mut offers: Vec<Box<dyn Offer>> = Vec::new();
    let timeout_ns = plan.timeout_ns;
    for p in plan.offers {
        match p {
            OfferPlan::Control(w, from_worker) => {
                let svc = ipc::open_control(&node, settings)?;
                let server = svc.server_builder().create().context("control server")?;
                let OfferWiring {
                    key,
                    read_only_key,
                    to_worker,
                    worker,
                    flow,
                } = w;
                offers.push(Box::new(OfferedService {
                    server,
                    key,
                    read_only_key,
                    pending: Vec::new(),
                    next_id: 0,
                    to_worker,
                    from_worker,
                    worker,
                    flow,
                    timeout_ns,
                }));
            }
            OfferPlan::Report(w, from_worker) => {
                let svc = ipc::open_report(&node, settings, true)?;
                let server = svc.server_builder().create().context("report server")?;
                let OfferWiring {
                    key,
                    read_only_key,
                    to_worker,
                    worker,
                    flow,
                } = w;
                offers.push(Box::new(OfferedService {
                    server,
                    key,
                    read_only_key,
                    pending: Vec::new(),
                    next_id: 0,
                    to_worker,
                    from_worker,
                    worker,
                    flow,
                    timeout_ns,
                }));
            }
        }
    }
    for p in plan.served {
        match p {
            ServedPlan::Control(queries, flow) => {
                let svc = ipc::open_control(&node, settings)?;
                let client = svc.client_builder().create().context("control client")?;
                offers.push(Box::new(ServedService {
                    client,
                    queries,
                    inflight: None,
                    flow,
                    timeout_ns,
                    seq: 0,
                }));
            }
            ServedPlan::Report(queries, flow) => {
                let svc = ipc::open_report(&node, settings, true)?;
                let client = svc.client_builder().create().context("report client")?;
                offers.push(Box::new(ServedService {
                    client,
                    queries,
                    inflight: None,
                    flow,
                    timeout_ns,
                    seq: 0,
                }));
            }
        }
    }
    Ok(Local {
        _node: node,
        exports,
        imports,
        offers,
    })
}

fn run_local(mut l: Local, poll_ns: u64, halt: &AtomicBool) {
    let mut next = monotonic_ns();
    while !halt.load(Relaxed) {
        let now = monotonic_ns();
        let mut sent = false;
        for e in &mut l.exports {
            sent |= e.pump();
        }
        if sent {
            if let Some(s) = SENDER.get() {
                s.unpark();
            }
        }
        for i in &mut l.imports {
            i.pump();
        }
        for o in &mut l.offers {
            o.pump(now);
        }
        next += poll_ns;
        let now = monotonic_ns();
        if next < now {
            // Overrun (or a long wake-up): skip the missed periods, do not burst.
            next = now;
        }
        // Parked until the next poll of the local subscribers, or earlier when a Zenoh callback
        // queued something to publish here (it unparks this thread).
        std::thread::park_timeout(Duration::from_nanos(next - now));
    }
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

    #[test]
    fn read_only_requests_are_status_and_report_reads() {
        let status = Request::default();
        let target = Request {
            kind: handeye_contract::ipc::RequestKind::SetTarget as u32,
            ..Default::default()
        };
        assert!(status.read_only());
        assert!(!target.read_only());
        let reset = ReportRequest {
            kind: handeye_contract::ipc::report_kind::RESET,
            ..Default::default()
        };
        assert!(!reset.read_only());
        assert!(ReportRequest::default().read_only());
        assert_eq!(
            read_only_key("handeye/arm1/control"),
            "handeye/arm1/control/read"
        );
    }
}

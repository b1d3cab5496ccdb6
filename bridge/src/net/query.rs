//! The query side: the request-response services (`control`, `report`) as Zenoh queries, one
//! generic over the service ([`RpcTypes`]) for each direction:
//! - **imported** ([`OfferedService`]): an iceoryx2 server here, so that `handeyectl` is
//!   unchanged; each request goes to a **query worker** thread (one per service) as a Zenoh
//!   `get`, and its answer back to the local thread.
//! - **exported** ([`ServedService`]): Zenoh queryables on the service's key and its read-only
//!   key, whose callbacks queue the query for the local thread; it forwards each through an
//!   iceoryx2 client to the local daemon, one at a time, and replies to Zenoh.

use super::local::{BuildOffer, Offer, Plan};
use super::{receive, Shedding, Wiring};
use crate::config::{BridgeConfig, Rpc};
use crate::envelope::{self, DropReason, Wire};
use crate::stats::{Flow, Stats};
use anyhow::{Context, Result};
use crossbeam_queue::ArrayQueue;
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, IoxService, IpcError, IpcSettings, ReportRequest, ReportResponse, Request, Response,
};
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::response::Response as IoxResponse;
use iceoryx2::service::port_factory::request_response::PortFactory;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::query::{Query, QueryTarget};
use zenoh::Wait;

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

/// A request-response service's port factory.
type RpcFactory<Req, Resp> = PortFactory<IoxService, Req, (), Resp, ()>;

/// A bridged request-response service: its request and response types and how it is opened
/// with the contract's QoS.
trait RpcTypes {
    type Req: Wire + ReadOnly + Send;
    type Resp: Wire + Send;
    /// Opens (or creates) the service.
    fn open(
        node: &Node<IoxService>,
        st: &IpcSettings,
    ) -> Result<RpcFactory<Self::Req, Self::Resp>, IpcError>;
}

/// `control`.
struct Control;
/// `report`.
struct Report;

impl RpcTypes for Control {
    type Req = Request;
    type Resp = Response;
    fn open(
        node: &Node<IoxService>,
        st: &IpcSettings,
    ) -> Result<RpcFactory<Request, Response>, IpcError> {
        ipc::open_control(node, st)
    }
}

impl RpcTypes for Report {
    type Req = ReportRequest;
    type Resp = ReportResponse;
    fn open(
        node: &Node<IoxService>,
        st: &IpcSettings,
    ) -> Result<RpcFactory<ReportRequest, ReportResponse>, IpcError> {
        ipc::open_report(node, st, true)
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

/// A request received by an iceoryx2 server of ours.
type ActiveRequest<Req, Resp> =
    iceoryx2::active_request::ActiveRequest<IoxService, Req, (), Resp, ()>;
/// A request sent by an iceoryx2 client of ours, waiting for its response.
type PendingResponse<Req, Resp> =
    iceoryx2::pending_response::PendingResponse<IoxService, Req, (), Resp, ()>;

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

/// An imported service: its query worker (started here) and its local side, an iceoryx2
/// server.
fn offer<R: RpcTypes + 'static>(
    w: &Wiring,
    suffix: &'static str,
    key: String,
    flow: Arc<Flow>,
    timeout: Duration,
) -> Result<(BuildOffer, JoinHandle<()>)> {
    let to_worker = Arc::new(Shedding::new(w.depth));
    let from_worker = Arc::new(ArrayQueue::<(u64, R::Resp)>::new(w.depth));
    let (tw, fw, st, f, l, h, sess) = (
        to_worker.clone(),
        from_worker.clone(),
        w.stats.clone(),
        flow.clone(),
        w.local.clone(),
        w.halt.clone(),
        w.session.clone(),
    );
    let handle = std::thread::Builder::new()
        .name(format!("query-{suffix}"))
        .spawn(move || query_worker::<R::Resp>(sess, timeout, tw, fw, st, f, l, h))
        .context("starting a query worker")?;
    let worker = handle.thread().clone();
    let read_only_key = Some(Arc::<str>::from(read_only_key(&key)));
    let timeout_ns = timeout.as_nanos() as u64;
    let build: BuildOffer = Box::new(move |node, st| {
        let server = R::open(node, st)?
            .server_builder()
            .create()
            .with_context(|| format!("{suffix} server"))?;
        Ok(Box::new(OfferedService::<R::Req, R::Resp> {
            server,
            key: key.into(),
            read_only_key,
            pending: Vec::new(),
            next_id: 0,
            to_worker,
            from_worker,
            worker,
            flow,
            timeout_ns,
        }) as Box<dyn Offer>)
    });
    Ok((build, handle))
}

/// An exported service: its queryables on the key and the read-only key (returned, to be
/// kept) and its local side, an iceoryx2 client.
fn serve<R: RpcTypes + 'static>(
    w: &Wiring,
    key: String,
    flow: Arc<Flow>,
    suffix: &'static str,
    timeout_ns: u64,
) -> Result<(BuildOffer, Vec<zenoh::query::Queryable<()>>)> {
    let q = Arc::new(Shedding::<(Query, R::Req)>::new(w.depth));
    let mut queryables = Vec::new();
    for (key, read_only) in [(key.clone(), false), (read_only_key(&key), true)] {
        let (qc, st, f, l, what) = (
            q.clone(),
            w.stats.clone(),
            flow.clone(),
            w.local.clone(),
            key.clone(),
        );
        let qa = w
            .session
            .declare_queryable(key.clone())
            .callback(move |query: Query| {
                let Some(bytes) = query.payload().map(|p| p.to_bytes().into_owned()) else {
                    st.drop_for(DropReason::Malformed);
                    return;
                };
                match envelope::decode::<R::Req>(&bytes) {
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
        queryables.push(qa);
    }
    let build: BuildOffer = Box::new(move |node, st| {
        let client = R::open(node, st)?
            .client_builder()
            .create()
            .with_context(|| format!("{suffix} client"))?;
        Ok(Box::new(ServedService::<R::Req, R::Resp> {
            client,
            queries: q,
            inflight: None,
            flow,
            timeout_ns,
            seq: 0,
        }) as Box<dyn Offer>)
    });
    Ok((build, queryables))
}

/// The Zenoh side of the services: kept until the bridge stops.
pub(super) struct Wired {
    /// The imported services' query workers.
    pub workers: Vec<JoinHandle<()>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
}

/// Starts the imported services' query workers and declares the exported services'
/// queryables, and adds their local sides to `plan` (the imported ones first).
pub(super) fn wire(cfg: &BridgeConfig, w: &mut Wiring, plan: &mut Plan) -> Result<Wired> {
    let mut wired = Wired {
        workers: Vec::new(),
        _queryables: Vec::new(),
    };
    let timeout = Duration::from_millis(cfg.query_timeout_ms);
    for &r in &cfg.import_services {
        let key = cfg.zenoh.key(r.suffix());
        let flow = w.flow(r.suffix(), "import");
        let (build, worker) = match r {
            Rpc::Control => offer::<Control>(w, r.suffix(), key, flow, timeout)?,
            Rpc::Report => offer::<Report>(w, r.suffix(), key, flow, timeout)?,
        };
        wired.workers.push(worker);
        plan.offers.push(build);
    }
    let timeout_ns = cfg.query_timeout_ms * 1_000_000;
    for &r in &cfg.export_services {
        let key = cfg.zenoh.key(r.suffix());
        let flow = w.flow(r.suffix(), "export");
        let (build, queryables) = match r {
            Rpc::Control => serve::<Control>(w, key, flow, r.suffix(), timeout_ns)?,
            Rpc::Report => serve::<Report>(w, key, flow, r.suffix(), timeout_ns)?,
        };
        wired._queryables.extend(queryables);
        plan.offers.push(build);
    }
    Ok(wired)
}

#[cfg(test)]
mod tests {
    use super::*;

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

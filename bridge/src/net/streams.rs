//! The forwarders per publish-subscribe stream, one generic over the contract type for each
//! direction:
//! - **exported** ([`ExportStream`]): the local thread's iceoryx2 subscriber drains into an
//!   outbound queue of envelopes; the **sender thread** publishes them on the stream's Zenoh key
//!   (congestion control `Block`: when the link stalls, that thread waits and the outbound
//!   queue sheds the oldest).
//! - **imported** ([`ImportStream`]): a Zenoh subscriber's callback decodes, checks and maps
//!   ([`super::receive`]) into an inbound queue; the local thread publishes it on iceoryx2 with
//!   the link's latency recorded, and notifies `frame_event` after a feature sample when asked.

use super::local::{BuildExport, BuildImport, Export, Import, Plan};
use super::{receive, Shedding, Wiring};
use crate::config::{BridgeConfig, Stream};
use crate::envelope::{self, Wire};
use crate::stats::{Flow, Stats};
use anyhow::{Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, qos, Command, FeatureSample, GroundTruth, HandState, IoxService, IpcError, IpcSettings,
    PlantLatency, Status,
};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// Runs `$body` with `$t` the contract type of the stream `$s`: the one place that maps a
/// [`Stream`] to its type.
macro_rules! with_type {
    ($s:expr, $t:ident => $body:expr) => {
        match $s {
            Stream::Features => {
                type $t = FeatureSample;
                $body
            }
            Stream::Commands => {
                type $t = Command;
                $body
            }
            Stream::HandState => {
                type $t = HandState;
                $body
            }
            Stream::GroundTruth => {
                type $t = GroundTruth;
                $body
            }
            Stream::Status => {
                type $t = Status;
                $body
            }
            Stream::PlantLatency => {
                type $t = PlantLatency;
                $body
            }
        }
    };
}

fn priority(s: Stream) -> Priority {
    match s {
        Stream::Features | Stream::Commands | Stream::HandState => Priority::RealTime,
        Stream::GroundTruth | Stream::Status | Stream::PlantLatency => Priority::Data,
    }
}

/// A stream's type as the bridge carries it: how its service is opened with the contract's QoS
/// (the latest-value streams by [`ipc::open_stream`]; `plant_latency`, whose samples are 16 KiB,
/// by [`ipc::open_latency_stream`]) and the buffer of the exporting bridge's subscriber.
trait Carried: Wire + Send {
    /// The exporting bridge's subscriber buffer (the service must offer it).
    const EXPORT_BUFFER: usize = qos::OBSERVER_BUFFER;
    /// Opens (or creates) the service; `buffer` is the largest subscriber buffer needed.
    fn open(
        node: &Node<IoxService>,
        st: &IpcSettings,
        suffix: &str,
        buffer: usize,
    ) -> Result<PortFactory<IoxService, Self, ()>, IpcError> {
        ipc::open_stream::<Self>(node, st, suffix, buffer)
    }
}

impl Carried for FeatureSample {}
impl Carried for Command {}
impl Carried for HandState {}
impl Carried for GroundTruth {}
impl Carried for Status {}

impl Carried for PlantLatency {
    const EXPORT_BUFFER: usize = qos::LATENCY_BUFFER;
    fn open(
        node: &Node<IoxService>,
        st: &IpcSettings,
        _suffix: &str,
        _buffer: usize,
    ) -> Result<PortFactory<IoxService, Self, ()>, IpcError> {
        ipc::open_latency_stream(node, st)
    }
}

/// The queue of envelopes between an exported stream's subscriber and the sender thread.
type Outbound = Arc<Shedding<Vec<u8>>>;
/// An imported message and its sender's send time in this host's clock.
type Inbound<T> = (T, u64);
/// The queue between an imported stream's Zenoh subscriber and the local thread.
type InboundQueue<T> = Arc<Shedding<Inbound<T>>>;

struct ExportStream<T: Wire> {
    sub: IoxSubscriber<IoxService, T, ()>,
    out: Outbound,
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

struct ImportStream<T: Wire> {
    publ: IoxPublisher<IoxService, T, ()>,
    inq: InboundQueue<T>,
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

/// The local side of an exported stream: a subscriber with the observer buffer (the latency
/// stream's for `plant_latency`).
fn export<T: Carried>(suffix: &'static str, out: Outbound, flow: Arc<Flow>) -> BuildExport {
    Box::new(move |node, st| {
        let svc = T::open(node, st, suffix, T::EXPORT_BUFFER)?;
        let sub = svc
            .subscriber_builder()
            .buffer_size(T::EXPORT_BUFFER)
            .create()
            .with_context(|| format!("subscribing to {}", st.service_name(suffix)))?;
        Ok(Box::new(ExportStream {
            sub,
            out,
            flow,
            seq: 0,
        }) as Box<dyn Export>)
    })
}

/// An imported stream: the Zenoh subscriber (returned, to be kept) and the local side, a
/// publisher (and the `frame_event` notifier when `notify`).
fn import<T: Carried>(
    w: &Wiring,
    suffix: &'static str,
    key: String,
    flow: Arc<Flow>,
    notify: bool,
) -> Result<(BuildImport, zenoh::pubsub::Subscriber<()>)> {
    let inq: InboundQueue<T> = Arc::new(Shedding::new(w.depth));
    let sub = subscribe::<T>(w, key, inq.clone(), flow.clone())?;
    let stats = w.stats.clone();
    let build: BuildImport = Box::new(move |node, st| {
        let svc = T::open(node, st, suffix, qos::LATEST_BUFFER)?;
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
        }) as Box<dyn Import>)
    });
    Ok((build, sub))
}

/// The subscriber callback of an imported stream: decode, check, map, queue, wake the local
/// thread.
fn subscribe<T: Wire + Send>(
    w: &Wiring,
    key: String,
    q: InboundQueue<T>,
    flow: Arc<Flow>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let (stats, local) = (w.stats.clone(), w.local.clone());
    let what = key.clone();
    w.session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            if let Some(v) = receive::<T>(&bytes, &stats, &flow, &what) {
                q.push(v, &flow);
                local.unpark();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))
}

/// The Zenoh side of the streams: kept until the bridge stops.
pub(super) struct Wired {
    /// The exported streams' publishers, for the sender thread.
    senders: Vec<(zenoh::pubsub::Publisher<'static>, Outbound, Arc<Flow>)>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Declares the exported streams' publishers and the imported streams' subscribers, and adds
/// their local sides to `plan`.
pub(super) fn wire(cfg: &BridgeConfig, w: &mut Wiring, plan: &mut Plan) -> Result<Wired> {
    let mut wired = Wired {
        senders: Vec::new(),
        _subs: Vec::new(),
    };
    for &s in &cfg.export_streams {
        let key = cfg.zenoh.key(s.suffix());
        let publ = w
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .priority(priority(s))
            .express(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the publisher on {key}: {e}"))?;
        let q = Arc::new(Shedding::new(w.depth));
        let flow = w.flow(s.suffix(), "export");
        wired.senders.push((publ, q.clone(), flow.clone()));
        plan.exports
            .push(with_type!(s, T => export::<T>(s.suffix(), q, flow)));
    }
    for &s in &cfg.import_streams {
        let key = cfg.zenoh.key(s.suffix());
        let flow = w.flow(s.suffix(), "import");
        let notify = s == Stream::Features && cfg.notify_frame_event;
        let (build, sub) = with_type!(s, T => import::<T>(w, s.suffix(), key, flow, notify))?;
        wired._subs.push(sub);
        plan.imports.push(build);
    }
    Ok(wired)
}

/// The sender thread, woken by the local thread after each pump that queued something.
static SENDER: OnceLock<std::thread::Thread> = OnceLock::new();

/// Wakes the sender thread (once it runs).
pub(super) fn wake_sender() {
    if let Some(s) = SENDER.get() {
        s.unpark();
    }
}

/// Starts the sender thread: the outbound envelopes to Zenoh. It takes the publishers; the
/// subscribers stay in `wired`.
pub(super) fn spawn_sender(wired: &mut Wired, halt: Arc<AtomicBool>) -> Result<JoinHandle<()>> {
    let senders = std::mem::take(&mut wired.senders);
    let sender = std::thread::Builder::new()
        .name("sender".into())
        .spawn(move || {
            while !halt.load(Relaxed) {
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
    SENDER.set(sender.thread().clone()).ok();
    Ok(sender)
}

//! The local thread: the one thread that owns every iceoryx2 port (they are not `Send`). It is
//! started before the Zenoh side is wired (its handle is needed to wake it), receives a [`Plan`]
//! (one builder per bridged stream and service, made by [`super::streams`] and
//! [`super::query`]), builds the ports on its own node, then polls every `poll_interval_us` to
//! an absolute deadline, woken earlier when a Zenoh callback queued something for it.

use super::streams;
use anyhow::{Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{IoxService, IpcSettings};
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// An exported stream's local side: its iceoryx2 subscriber.
pub(super) trait Export {
    /// Moves every received sample into the outbound queue; true if any.
    fn pump(&mut self) -> bool;
}

/// An imported stream's local side: its iceoryx2 publisher.
pub(super) trait Import {
    /// Publishes what the inbound queue holds.
    fn pump(&mut self);
}

/// A bridged service's local side: an iceoryx2 server (imported) or client (exported).
pub(super) trait Offer {
    /// Moves requests and answers between iceoryx2 and the queues; `now` is the poll's time.
    fn pump(&mut self, now: u64);
}

/// Builds one port on the local thread's node (closures: the ports are made where they live).
pub(super) type Build<P> = Box<dyn FnOnce(&Node<IoxService>, &IpcSettings) -> Result<P> + Send>;
/// The builder of an exported stream's local side.
pub(super) type BuildExport = Build<Box<dyn Export>>;
/// The builder of an imported stream's local side.
pub(super) type BuildImport = Build<Box<dyn Import>>;
/// The builder of a bridged service's local side.
pub(super) type BuildOffer = Build<Box<dyn Offer>>;

/// What the local thread builds, in this order (the order of the poll, too).
#[derive(Default)]
pub(super) struct Plan {
    pub exports: Vec<BuildExport>,
    pub imports: Vec<BuildImport>,
    /// The imported services' servers first, then the exported services' clients.
    pub offers: Vec<BuildOffer>,
}

/// What the local thread runs, built on that thread.
struct Local {
    node: Node<IoxService>,
    exports: Vec<Box<dyn Export>>,
    imports: Vec<Box<dyn Import>>,
    offers: Vec<Box<dyn Offer>>,
}

/// The started local thread: send it its plan, then wait for `ready` (the ports built, or why
/// not).
pub(super) struct Started {
    pub thread: JoinHandle<()>,
    pub plan: Sender<Plan>,
    pub ready: Receiver<Result<()>>,
}

/// Starts the local thread; it waits for its plan.
pub(super) fn spawn(
    settings: IpcSettings,
    name: String,
    poll_ns: u64,
    halt: Arc<AtomicBool>,
) -> Result<Started> {
    let (plan_tx, plan_rx) = std::sync::mpsc::channel::<Plan>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<()>>();
    let thread = std::thread::Builder::new()
        .name("local".into())
        .spawn(move || {
            let plan = match plan_rx.recv() {
                Ok(p) => p,
                Err(_) => return,
            };
            let local = match build(&settings, &name, plan) {
                Ok(l) => {
                    let _ = ready_tx.send(Ok(()));
                    l
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            run(local, poll_ns, &halt);
        })
        .context("starting the local thread")?;
    Ok(Started {
        thread,
        plan: plan_tx,
        ready: ready_rx,
    })
}

fn build(settings: &IpcSettings, name: &str, plan: Plan) -> Result<Local> {
    let node = settings.node(&format!("handeye-bridge_{name}_{}", std::process::id()))?;
    let mut local = Local {
        exports: Vec::with_capacity(plan.exports.len()),
        imports: Vec::with_capacity(plan.imports.len()),
        offers: Vec::with_capacity(plan.offers.len()),
        node,
    };
    for b in plan.exports {
        local.exports.push(b(&local.node, settings)?);
    }
    for b in plan.imports {
        local.imports.push(b(&local.node, settings)?);
    }
    for b in plan.offers {
        local.offers.push(b(&local.node, settings)?);
    }
    Ok(local)
}

fn run(mut l: Local, poll_ns: u64, halt: &AtomicBool) {
    let mut next = monotonic_ns();
    while !halt.load(Relaxed) {
        let now = monotonic_ns();
        let mut sent = false;
        for e in &mut l.exports {
            sent |= e.pump();
        }
        if sent {
            streams::wake_sender();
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

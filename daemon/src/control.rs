//! The control thread: everything that is not the servo cycle. It serves client requests
//! (request-response), validates them field by field, forwards accepted ones to the servo thread
//! through a bounded channel, publishes the status topic and streams collected samples.
//!
//! The servo thread never waits on this thread: every channel between them is bounded and used
//! with `try_send` / `try_recv`.

use anyhow::Context;
use crossbeam::channel::{bounded, Receiver, Sender, TryRecvError};
use handeye_core::config::daemon::DaemonConfig;
use handeye_core::ipc::{
    self, qos, result, service, Request, RequestKind, Response, Status, TrainingSample,
    CONTRACT_VERSION,
};
use handeye_core::shutdown as signals;
use handeye_core::vec3::is_finite;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A request the servo thread applies between cycles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ServoRequest {
    /// New target.
    SetTarget([f64; 3]),
    /// Stop and rest.
    Stop,
    /// Start collecting.
    Collect {
        /// Samples.
        count: u64,
        /// Seed.
        seed: u64,
    },
}

/// The servo thread's ends of the channels.
pub struct ServoSide {
    /// Requests in.
    pub requests: Receiver<ServoRequest>,
    /// Status snapshots out.
    pub status: Sender<Status>,
    /// Training samples out.
    pub samples: Sender<TrainingSample>,
    ready: Arc<AtomicBool>,
}

impl ServoSide {
    /// Marks the servo loop as set up.
    pub fn ready(&self) {
        self.ready.store(true, Ordering::SeqCst);
    }
}

/// Both ends, before the threads start.
pub struct Links {
    req_tx: Sender<ServoRequest>,
    req_rx: Receiver<ServoRequest>,
    status_tx: Sender<Status>,
    status_rx: Receiver<Status>,
    sample_tx: Sender<TrainingSample>,
    sample_rx: Receiver<TrainingSample>,
    ready: Arc<AtomicBool>,
}

impl Links {
    /// Creates the bounded channels.
    pub fn new() -> Self {
        let (req_tx, req_rx) = bounded(16);
        let (status_tx, status_rx) = bounded(64);
        let (sample_tx, sample_rx) = bounded(4096);
        Self {
            req_tx,
            req_rx,
            status_tx,
            status_rx,
            sample_tx,
            sample_rx,
            ready: Arc::new(AtomicBool::new(false)),
        }
    }

    /// The servo thread's side (clones of the channel ends).
    pub fn servo_side(&self) -> ServoSide {
        ServoSide {
            requests: self.req_rx.clone(),
            status: self.status_tx.clone(),
            samples: self.sample_tx.clone(),
            ready: self.ready.clone(),
        }
    }
}

fn validate(
    req: &Request,
    cfg: &DaemonConfig,
    has_net: bool,
    status: &Status,
) -> Result<ServoRequest, u32> {
    match RequestKind::from_u32(req.kind) {
        Some(RequestKind::SetTarget) => {
            if !is_finite(req.target) {
                return Err(result::TARGET_NOT_FINITE);
            }
            if !cfg.target_in_range(req.target) {
                return Err(result::TARGET_OUT_OF_RANGE);
            }
            if !has_net {
                return Err(result::NO_NETWORK);
            }
            Ok(ServoRequest::SetTarget(req.target))
        }
        Some(RequestKind::Stop) => Ok(ServoRequest::Stop),
        Some(RequestKind::Collect) => {
            if req.count == 0 || req.count > cfg.collect.max_samples {
                return Err(result::BAD_COUNT);
            }
            if status.mode == ipc::Mode::Collect as u32 {
                return Err(result::COLLECTING);
            }
            Ok(ServoRequest::Collect {
                count: req.count,
                seed: req.seed,
            })
        }
        Some(RequestKind::Status) | None => Err(result::UNKNOWN_REQUEST),
    }
}

/// Runs until shutdown and the servo thread has finished.
pub fn run(cfg: &DaemonConfig, links: Links, has_net: bool) -> anyhow::Result<()> {
    let Links {
        req_tx,
        req_rx,
        status_tx,
        status_rx,
        sample_tx,
        sample_rx,
        ready,
    } = links;
    // Only the servo thread holds these ends from now on, so disconnection means it finished.
    drop((req_rx, status_tx, sample_tx));
    let node = cfg.ipc.node("handeyed_control").context("control node")?;
    let control = ipc::open_control(&node, &cfg.ipc)?;
    let server = control
        .server_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("control server: {e:?}"))?;
    let status_svc =
        ipc::open_stream::<Status>(&node, &cfg.ipc, service::STATUS, qos::LATEST_BUFFER)?;
    let status_pub = status_svc
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("status publisher: {e:?}"))?;
    let sample_svc =
        ipc::open_stream::<TrainingSample>(&node, &cfg.ipc, service::SAMPLES, qos::SAMPLE_BUFFER)?;
    let sample_pub = sample_svc
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("sample publisher: {e:?}"))?;
    let mut newest = Status {
        contract_version: CONTRACT_VERSION,
        feature_age_us: u64::MAX,
        ..Default::default()
    };
    let mut last_pub = std::time::Instant::now();
    let status_period = Duration::from_nanos(cfg.status_period_ns);
    let mut announced = false;
    loop {
        let mut servo_done = false;
        loop {
            match status_rx.try_recv() {
                Ok(s) => newest = s,
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    servo_done = true;
                    break;
                }
            }
        }
        while let Ok(s) = sample_rx.try_recv() {
            let _ = sample_pub.send_copy(s);
        }
        if !announced && ready.load(Ordering::SeqCst) {
            eprintln!(
                "handeyed: serving on prefix {:?} at {} Hz",
                cfg.ipc.service_prefix,
                1e9 / cfg.period_ns as f64
            );
            announced = true;
        }
        while let Ok(Some(active)) = server.receive() {
            let req = *active.payload();
            let code = if RequestKind::from_u32(req.kind) == Some(RequestKind::Status) {
                result::OK
            } else {
                match validate(&req, cfg, has_net, &newest) {
                    Ok(r) => match req_tx.try_send(r) {
                        Ok(()) => result::OK,
                        Err(_) => result::BUSY,
                    },
                    Err(code) => code,
                }
            };
            let _ = active.send_copy(Response {
                result: code,
                reserved: 0,
                status: newest,
            });
        }
        if last_pub.elapsed() >= status_period {
            let _ = status_pub.send_copy(newest);
            last_pub = std::time::Instant::now();
        }
        if servo_done {
            let _ = status_pub.send_copy(newest);
            break;
        }
        if signals::requested() {
            // Keep serving until the servo thread has brought the arm to rest and exited.
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

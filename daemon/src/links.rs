//! The bounded channels between the servo thread and the control thread, and the requests the
//! servo thread applies between cycles.
//!
//! The servo thread never waits on these: it uses only `try_send` and `try_recv`. Capacities:
//! requests 16 (a full channel answers the client `BUSY`), status 64 and samples 4096 (a full
//! channel drops the snapshot or the sample; the loop counts dropped samples).

use crossbeam::channel::{bounded, Receiver, Sender};
use handeye_contract::ipc::{Status, TrainingSample};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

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
    /// Drop the adaptive mapping's online correction.
    ResetAdaptation,
}

/// The servo thread's ends of the channels.
pub struct ServoSide {
    /// Requests in.
    pub requests: Receiver<ServoRequest>,
    /// Status snapshots out.
    pub status: Sender<Status>,
    /// Training samples out.
    pub samples: Sender<TrainingSample>,
    /// Cycles run, stored every cycle (the supervisor's watchdog heartbeat).
    pub heartbeat: Arc<AtomicU64>,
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
    /// Requests, the control thread's end.
    pub req_tx: Sender<ServoRequest>,
    /// Requests, the servo thread's end.
    pub req_rx: Receiver<ServoRequest>,
    /// Status snapshots, the servo thread's end.
    pub status_tx: Sender<Status>,
    /// Status snapshots, the control thread's end.
    pub status_rx: Receiver<Status>,
    /// Training samples, the servo thread's end.
    pub sample_tx: Sender<TrainingSample>,
    /// Training samples, the control thread's end.
    pub sample_rx: Receiver<TrainingSample>,
    /// Set once the servo loop is set up.
    pub ready: Arc<AtomicBool>,
    /// The servo loop's cycle counter.
    pub heartbeat: Arc<AtomicU64>,
}

impl Default for Links {
    fn default() -> Self {
        Self::new()
    }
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
            heartbeat: Arc::new(AtomicU64::new(0)),
        }
    }

    /// The servo thread's side (clones of the channel ends).
    pub fn servo_side(&self) -> ServoSide {
        ServoSide {
            requests: self.req_rx.clone(),
            status: self.status_tx.clone(),
            samples: self.sample_tx.clone(),
            heartbeat: self.heartbeat.clone(),
            ready: self.ready.clone(),
        }
    }
}

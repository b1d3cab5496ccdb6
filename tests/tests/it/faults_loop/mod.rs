//! Fault loops (issue 5): the plant, the daemon and a client killed with SIGKILL again and
//! again; bad files; signals during collect. Each ends with the arm at rest or tracking again,
//! the daemon keeping its period, and no iceoryx2 resources of dead processes left behind.
//!
//! These tests drive the daemon over iceoryx2 directly (status subscriber, control client,
//! ground-truth subscriber) instead of through `handeyectl`, for two reasons: every `handeyectl`
//! run creates a node, and node creation removes dead nodes' resources as a side effect, which
//! would hide whether the daemon cleans up by itself; and each [`Rig`] runs under an iceoryx2
//! prefix of its own, so that its files in `/dev/shm` can be told apart from other tests'.
//!
//! The loops run `HANDEYE_FAULT_LOOPS` times (default 5); `bench/faults/plant_kill.sh` runs
//! them 50 times (`cargo test ... -- --ignored` runs the long variants too).
//!
//! Modules: [`kills`] (plant, daemon and client SIGKILLed in loops), [`bad_files`] (malformed and
//! unsafe config, weights and sample files), [`collect_signals`] (signals during collect).
//! This file holds the [`Rig`] they share.

mod bad_files;
mod collect_signals;
mod kills;
mod startup_kills;

use handeye_contract::ipc::{
    self, qos, result, service, GroundTruth, IoxService, IpcSettings, Request, RequestKind,
    Response, Status,
};
use handeye_contract::process::{self, Signal};
use handeye_tests::{bin_dir, Instance, Pid};
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static RIGS: AtomicU32 = AtomicU32::new(0);

/// An object off target, so that the arm moves when tracking starts.
pub const MOVING: &str = "[object]\ninitial_offset = [0.1, -0.08, 0.06]\n";

/// Loop count: `HANDEYE_FAULT_LOOPS`, or `default`.
pub fn loops(default: usize) -> usize {
    std::env::var("HANDEYE_FAULT_LOOPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// An [`Instance`] with an iceoryx2 prefix of its own and a probe node on it.
pub struct Rig {
    /// The processes, prefix, root and scratch directory.
    pub inst: Instance,
    /// The iceoryx2 settings every process of this rig uses.
    pub settings: IpcSettings,
    ipc_toml: String,
    node: Node<IoxService>,
    status: iceoryx2::port::subscriber::Subscriber<IoxService, Status, ()>,
    truth: iceoryx2::port::subscriber::Subscriber<IoxService, GroundTruth, ()>,
}

impl Rig {
    /// A rig named after the test.
    pub fn new(name: &str) -> Self {
        // The probe's own cleanup of dead nodes (racing the daemon's) logs harmless warnings.
        set_log_level_from_env_or(LogLevel::Error);
        let inst = Instance::new(name);
        let n = RIGS.fetch_add(1, Ordering::SeqCst);
        let iox_prefix = format!("it5_{}_{n}_", std::process::id());
        let settings = IpcSettings {
            service_prefix: inst.prefix.clone(),
            iceoryx2_prefix: iox_prefix.clone(),
            iceoryx2_root: inst.iox_root.display().to_string(),
        };
        let node = settings
            .node(&format!("it_probe_{}_{n}", std::process::id()))
            .expect("probe node");
        let status =
            ipc::open_stream::<Status>(&node, &settings, service::STATUS, qos::LATEST_BUFFER)
                .expect("status service")
                .subscriber_builder()
                .buffer_size(qos::LATEST_BUFFER)
                .create()
                .expect("status subscriber");
        let truth = ipc::open_stream::<GroundTruth>(
            &node,
            &settings,
            service::GROUND_TRUTH,
            qos::LATEST_BUFFER,
        )
        .expect("ground truth service")
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .expect("ground truth subscriber");
        Self {
            inst,
            settings,
            ipc_toml: format!("[ipc]\niceoryx2_prefix = \"{iox_prefix}\"\n"),
            node,
            status,
            truth,
        }
    }

    /// Starts `handeyed` with `toml` (no `[ipc]` section) on this rig.
    pub fn daemon(&mut self, toml: &str) -> Pid {
        let text = format!("{}{toml}", self.ipc_toml);
        self.inst.start_daemon(&text, &[])
    }

    /// Starts `sim-plant` with `toml` (no `[ipc]` section) on this rig.
    pub fn plant(&mut self, toml: &str) -> Pid {
        let text = format!("{}{toml}", self.ipc_toml);
        self.inst.start_plant(&text)
    }

    /// SIGKILLs a started process and reaps it (an unreaped zombie still holds its node's lock).
    pub fn kill(&mut self, pid: Pid) {
        self.inst.signal(pid, Signal::KILL);
        self.inst.wait_exit(pid, Duration::from_secs(10));
        assert!(!self.inst.running(pid), "process survived SIGKILL");
        // Statuses a killed daemon published before it died are not news.
        let _ = ipc::take_newest(&self.status);
    }

    /// The next status published by the daemon, if one arrives within `guard`.
    pub fn next_status(&self, guard: Duration) -> Option<Status> {
        let start = Instant::now();
        loop {
            if let Some(s) = ipc::take_newest(&self.status) {
                return Some(s);
            }
            if start.elapsed() > guard {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Polls the status topic until `pred` holds; panics after `guard` (a hang guard).
    pub fn wait(&self, what: &str, guard: Duration, pred: impl Fn(&Status) -> bool) -> Status {
        let start = Instant::now();
        let mut last = None;
        loop {
            if let Some(s) = self.next_status(Duration::from_millis(200)) {
                if pred(&s) {
                    return s;
                }
                last = Some(s);
            }
            assert!(
                start.elapsed() < guard,
                "hang guard: {what} not reached within {guard:?}; last status {last:?}; logs in {}",
                self.inst.dir.display()
            );
        }
    }

    /// Sends one request over the control service and waits (bounded) for its answer.
    pub fn request(&self, req: Request) -> Option<Response> {
        let svc = ipc::open_control(&self.node, &self.settings).ok()?;
        let client = svc.client_builder().create().ok()?;
        let pending = client.send_copy(req).ok()?;
        let start = Instant::now();
        loop {
            match pending.receive() {
                Ok(Some(r)) => return Some(*r.payload()),
                Ok(None) => {}
                Err(_) => return None,
            }
            if start.elapsed() > Duration::from_secs(2) {
                return None;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// Sets the target, retrying while the daemon is not up yet (bounded).
    pub fn set_target(&self, t: [f64; 3]) {
        let start = Instant::now();
        loop {
            let r = self.request(Request {
                kind: RequestKind::SetTarget as u32,
                target: t,
                ..Default::default()
            });
            if let Some(r) = r {
                assert_eq!(r.result, result::OK, "SetTarget {t:?}");
                return;
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "hang guard: no daemon answered SetTarget"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// All ground-truth samples queued since the last call.
    pub fn truth(&self) -> Vec<GroundTruth> {
        let mut v = Vec::new();
        while let Ok(Some(s)) = self.truth.receive() {
            v.push(*s);
        }
        v
    }

    /// Nodes of this rig's iceoryx2 instance that iceoryx2 reports dead.
    pub fn dead_nodes(&self) -> usize {
        let cfg = self.settings.iceoryx2_config().expect("iceoryx2 config");
        let mut dead = 0;
        Node::<IoxService>::list(&cfg, |s| {
            if let NodeState::Dead(_) = s {
                dead += 1;
            }
            CallbackProgression::Continue
        })
        .expect("listing nodes");
        dead
    }

    /// The dead nodes, each with its directory's files (mode and size), for a failure message.
    pub fn dead_nodes_report(&self) -> String {
        use iceoryx2::node::NodeView;
        use std::os::unix::fs::PermissionsExt;
        let cfg = self.settings.iceoryx2_config().expect("iceoryx2 config");
        let mut out = String::new();
        let _ = Node::<IoxService>::list(&cfg, |s| {
            if let NodeState::Dead(v) = &s {
                let id = v.id().value();
                out += &format!(
                    "\n  dead node {id} (details readable: {}):",
                    v.details().is_some()
                );
                let dir = self.inst.iox_root.join("nodes").join(id.to_string());
                for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                    let m = e.metadata().ok();
                    out += &format!(
                        " {} ({:o}, {} B)",
                        e.file_name().to_string_lossy(),
                        m.as_ref().map_or(0, |m| m.permissions().mode() & 0o777),
                        m.as_ref().map_or(0, |m| m.len())
                    );
                }
            }
            CallbackProgression::Continue
        });
        out
    }

    /// Waits (bounded) until no dead node is left; panics after `guard`.
    pub fn wait_no_dead_nodes(&self, what: &str, guard: Duration) {
        let start = Instant::now();
        while self.dead_nodes() > 0 {
            assert!(
                start.elapsed() < guard,
                "{what}: {} dead nodes still listed after {guard:?}:{}\nfiles: {:?}",
                self.dead_nodes(),
                self.dead_nodes_report(),
                self.iox_files()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits (bounded) until this rig has at most `limit` iceoryx2 files, giving the periodic
    /// housekeeping (about once a second, a leftover removed on its second sighting, 2 s old)
    /// time to remove leftovers; panics after `guard` naming the files.
    pub fn wait_files_at_most(&self, limit: usize, what: &str, guard: Duration) {
        let start = Instant::now();
        loop {
            let files = self.iox_files();
            if files.len() <= limit {
                return;
            }
            assert!(
                start.elapsed() < guard,
                "{what}: iceoryx2 files grow: {} > {limit} after {guard:?}: {files:?}",
                files.len()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Every iceoryx2 file of this rig: under its root, and in `/dev/shm` with its prefix.
    pub fn iox_files(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        walk(&self.inst.iox_root, &mut out);
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name()
                    .to_string_lossy()
                    .starts_with(&self.settings.iceoryx2_prefix)
                {
                    out.push(e.path());
                }
            }
        }
        out.sort();
        out
    }
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            }
            out.push(p);
        }
    }
}

/// The daemon keeps its period: between two snapshots, every elapsed period of its own clock
/// is either a cycle run or a deadline miss counted by the skip policy (a loose check, no wall
/// clock involved), and the cycle count grows.
fn assert_keeps_period(a: &Status, b: &Status, period_ns: u64, what: &str) {
    assert!(
        b.cycles > a.cycles,
        "{what}: cycles stopped at {}",
        a.cycles
    );
    let elapsed = b.time_ns.saturating_sub(a.time_ns) as f64 / period_ns as f64;
    let accounted = ((b.cycles + b.deadline_misses) - (a.cycles + a.deadline_misses)) as f64;
    assert!(
        (accounted - elapsed).abs() <= 0.05 * elapsed + 50.0,
        "{what}: {accounted} periods accounted for over {elapsed:.0} periods of the daemon's clock"
    );
}

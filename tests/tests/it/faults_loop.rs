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

use handeye_core::ipc::{
    self, qos, result, service, GroundTruth, IoxService, IpcSettings, Request, RequestKind,
    Response, Status,
};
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
        self.inst.signal(pid, libc::SIGKILL);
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

    /// Waits (bounded) until no dead node is left; panics after `guard`.
    pub fn wait_no_dead_nodes(&self, what: &str, guard: Duration) {
        let start = Instant::now();
        while self.dead_nodes() > 0 {
            assert!(
                start.elapsed() < guard,
                "{what}: {} dead nodes still listed after {guard:?}; files: {:?}",
                self.dead_nodes(),
                self.iox_files()
            );
            std::thread::sleep(Duration::from_millis(50));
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

fn plant_kill_loop(n: usize) {
    let mut rig = Rig::new("plantkill-loop");
    rig.daemon("");
    let period = 1_000_000; // servo.rate_hz default
    let mut plant = rig.plant(MOVING);
    rig.wait("plant connected", Duration::from_secs(30), |s| {
        s.plant_connected == 1
    });
    rig.set_target([0.0, 0.0, 0.1]);
    let mut baseline: Option<usize> = None;
    for i in 0..n {
        let tracking = rig.wait("tracking", Duration::from_secs(60), |s| {
            s.plant_connected == 1 && s.mode == ipc::Mode::Track as u32
        });
        rig.kill(plant);
        let lost = rig.wait("rest after plant loss", Duration::from_secs(20), |s| {
            s.mode == ipc::Mode::Rest as u32
        });
        assert_eq!(
            lost.rest_reason,
            ipc::rest_reason::FEATURE_STALE,
            "loop {i}"
        );
        assert_eq!(lost.plant_connected, 0, "loop {i}: plant reported lost");
        assert_eq!(lost.last_accel, [0.0; 3], "loop {i}: commands rest");
        assert_eq!(lost.target_set, 1, "loop {i}: the target is kept");
        assert!(
            lost.feature_age_us > 50_000,
            "loop {i}: rest only after the configured age ({} us)",
            lost.feature_age_us
        );
        assert_keeps_period(&tracking, &lost, period, &format!("loop {i}, plant lost"));
        // The daemon removes the dead plant's node by itself (no process is created meanwhile).
        rig.wait_no_dead_nodes(&format!("loop {i}"), Duration::from_secs(30));
        let files = rig.iox_files().len();
        match baseline {
            None => baseline = Some(files),
            Some(b) => assert!(
                files <= b,
                "loop {i}: iceoryx2 files grow: {files} > {b}: {:?}",
                rig.iox_files()
            ),
        }
        let later = rig
            .next_status(Duration::from_secs(5))
            .expect("status while the plant is gone");
        assert_keeps_period(&lost, &later, period, &format!("loop {i}, no plant"));
        // A fresh plant (frame counter from 1 again) is picked up by the same daemon.
        plant = rig.plant(MOVING);
    }
    rig.wait("tracking the last plant", Duration::from_secs(60), |s| {
        s.plant_connected == 1 && s.mode == ipc::Mode::Track as u32
    });
}

#[test]
fn plant_killed_repeatedly_daemon_rests_and_picks_up_each_new_plant() {
    plant_kill_loop(loops(5));
}

#[test]
#[ignore = "long: 50 plant kills (bench/faults/plant_kill.sh runs it)"]
fn plant_killed_fifty_times() {
    plant_kill_loop(loops(50));
}

/// Watches ground truth after a daemon kill: the plant's watchdog must stop applying commands
/// within its timeout, measured on the plant's own time stamps. Returns the measured time from
/// the first frame showing the last applied command to the first resting frame, or None when
/// frames were missed around the transition (a loaded machine) and nothing can be concluded.
fn watchdog_rest_time(rig: &Rig, before: Vec<GroundTruth>, frame_steps: u64) -> Option<u64> {
    let start = Instant::now();
    let mut frames = before;
    loop {
        frames.extend(rig.truth());
        // The first resting frame after the frames that were applying commands.
        let applying = frames.iter().rposition(|g| g.resting == 0);
        let rest = applying.and_then(|a| (a + 1..frames.len()).find(|&k| frames[k].resting == 1));
        if let Some(rest) = rest {
            let last_seq = frames[..rest].last()?.last_command_seq;
            let first_seen = frames[..rest]
                .iter()
                .position(|g| g.last_command_seq == last_seq)?;
            let contiguous = frames[first_seen..=rest]
                .windows(2)
                .all(|w| w[1].step == w[0].step + frame_steps);
            if !contiguous || first_seen == 0 {
                return None;
            }
            return Some(frames[rest].time_ns - frames[first_seen].time_ns);
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: the plant never rested after the daemon was killed"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn daemon_kill_loop(n: usize) {
    let mut rig = Rig::new("daemonkill-loop");
    rig.plant("[object]\ninitial_offset = [0.15, -0.1, 0.08]\n");
    let timeout_ns = 50_000_000; // arm.command_timeout_ms default
    let frame_steps = 10; // physics 1000 Hz, camera 100 Hz
    let frame_ns = 10_000_000;
    let mut measured = 0;
    let mut slowest = 0;
    let mut baseline: Option<usize> = None;
    for i in 0..n {
        let daemon = rig.daemon("");
        rig.wait("plant connected", Duration::from_secs(30), |s| {
            s.plant_connected == 1
        });
        // The new daemon's nodes replaced the dead one's: nothing dead is left.
        rig.wait_no_dead_nodes(&format!("loop {i}"), Duration::from_secs(30));
        let files = rig.iox_files().len();
        match baseline {
            None => baseline = Some(files),
            Some(b) => assert!(
                files <= b,
                "loop {i}: iceoryx2 files grow: {files} > {b}: {:?}",
                rig.iox_files()
            ),
        }
        // Alternate the target so that every round really moves the arm.
        let target = if i % 2 == 0 {
            [0.0, 0.0, 0.1]
        } else {
            [0.05, -0.05, 0.12]
        };
        rig.set_target(target);
        rig.wait("tracking", Duration::from_secs(60), |s| {
            s.mode == ipc::Mode::Track as u32
        });
        let _ = rig.truth();
        std::thread::sleep(Duration::from_millis(100));
        let before = rig.truth();
        assert!(
            before.iter().any(|g| g.resting == 0),
            "loop {i}: the plant applies the daemon's commands while it tracks"
        );
        rig.kill(daemon);
        if let Some(dt) = watchdog_rest_time(&rig, before, frame_steps) {
            assert!(
                dt <= timeout_ns + frame_ns + 2_000_000,
                "loop {i}: the watchdog took {dt} ns (timeout {timeout_ns} ns)"
            );
            measured += 1;
            slowest = slowest.max(dt);
        }
        // The arm comes to a standstill.
        let start = Instant::now();
        loop {
            let g = rig.truth();
            if g.last()
                .is_some_and(|g| g.resting == 1 && handeye_core::vec3::norm(g.hand_vel) == 0.0)
            {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "hang guard: arm still moving after daemon kill {i}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    eprintln!(
        "watchdog timing measured in {measured} of {n} rounds; slowest {:.1} ms (timeout 50 ms)",
        slowest as f64 * 1e-6
    );
    // The last restarted daemon resumes tracking.
    rig.daemon("");
    rig.set_target([0.0, 0.0, 0.1]);
    rig.wait("resumed", Duration::from_secs(60), |s| {
        s.mode == ipc::Mode::Track as u32 && s.plant_connected == 1
    });
    rig.wait_no_dead_nodes("after the last restart", Duration::from_secs(30));
}

#[test]
fn daemon_killed_repeatedly_watchdog_rests_and_a_new_daemon_resumes() {
    daemon_kill_loop(loops(5));
}

#[test]
#[ignore = "long: 50 daemon kills (bench/faults/plant_kill.sh runs it)"]
fn daemon_killed_fifty_times() {
    daemon_kill_loop(loops(50));
}

/// Helper process for [`client_killed_mid_request_leaves_the_daemon_unaffected`]: when started
/// with `HANDEYE_IT_HAMMER` set to `service_prefix|iceoryx2_prefix|root`, sends requests as
/// fast as it can (status, and malformed ones that change nothing) until it is killed. Without
/// the variable it does nothing.
#[test]
#[ignore = "helper process, started by client_killed_mid_request_leaves_the_daemon_unaffected"]
fn helper_request_hammer() {
    let Ok(spec) = std::env::var("HANDEYE_IT_HAMMER") else {
        return;
    };
    let parts: Vec<&str> = spec.split('|').collect();
    let settings = IpcSettings {
        service_prefix: parts[0].into(),
        iceoryx2_prefix: parts[1].into(),
        iceoryx2_root: parts[2].into(),
    };
    let node = settings
        .node(&format!("it_hammer_{}", std::process::id()))
        .expect("node");
    let svc = ipc::open_control(&node, &settings).expect("control");
    let client = svc.client_builder().create().expect("client");
    let mut k = 0u64;
    loop {
        k += 1;
        let req = match k % 3 {
            0 => Request::default(),
            1 => Request {
                kind: RequestKind::SetTarget as u32,
                target: [f64::NAN, 0.0, 0.1],
                ..Default::default()
            },
            _ => Request {
                kind: 77,
                ..Default::default()
            },
        };
        // Sometimes abandon the pending response, sometimes wait for it.
        if let Ok(pending) = client.send_copy(req) {
            if !k.is_multiple_of(5) {
                let start = Instant::now();
                while start.elapsed() < Duration::from_millis(100) {
                    if let Ok(Some(_)) = pending.receive() {
                        break;
                    }
                    std::hint::spin_loop();
                }
            }
        }
    }
}

#[test]
fn client_killed_mid_request_leaves_the_daemon_unaffected() {
    let mut rig = Rig::new("clientkill");
    rig.daemon("");
    rig.plant(MOVING);
    rig.wait("plant connected", Duration::from_secs(30), |s| {
        s.plant_connected == 1
    });
    rig.set_target([0.0, 0.0, 0.1]);
    let spec = format!(
        "{}|{}|{}",
        rig.settings.service_prefix, rig.settings.iceoryx2_prefix, rig.settings.iceoryx2_root
    );
    let exe = std::env::current_exe().expect("test binary");
    for i in 0..loops(5) {
        let before = rig.wait("tracking", Duration::from_secs(60), |s| {
            s.mode == ipc::Mode::Track as u32
        });
        let mut child = Command::new(&exe)
            .args([
                "--ignored",
                "--exact",
                "faults_loop::helper_request_hammer",
                "--nocapture",
            ])
            .env("HANDEYE_IT_HAMMER", &spec)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("helper client");
        // Let it send hundreds of requests, then kill it wherever it is.
        std::thread::sleep(Duration::from_millis(300 + 70 * i as u64));
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
        child.wait().expect("reap helper");
        // The daemon removes the dead client's node by itself (checked before this test opens
        // the control service again, which would clean up as a side effect).
        rig.wait_no_dead_nodes(&format!("client kill {i}"), Duration::from_secs(30));
        let r = rig
            .request(Request::default())
            .expect("the daemon answers after a client died mid-request");
        assert_eq!(r.result, result::OK);
        let after = rig.wait("still tracking", Duration::from_secs(30), |s| {
            s.mode == ipc::Mode::Track as u32 && s.cycles > before.cycles
        });
        assert_keeps_period(&before, &after, 1_000_000, &format!("client kill {i}"));
        assert_eq!(after.target_set, 1);
    }
}

fn run(bin: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(bin_dir().join(bin))
        .args(args)
        .output()
        .expect("run");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn malformed_and_unsafe_configs_are_refused_naming_file_key_and_reason() {
    let inst = Instance::new("badfiles-cfg");
    // (text, what the message must name, a word of the reason)
    let daemon_cases: &[(&str, &str, &str)] = &[
        ("[servo\nrate_hz = 100.0\n", "line 1", "TOML"),
        ("[servo]\nrate_hz = \n", "line 2", "TOML"),
        (
            "[servo]\nrate_hz = 1000.0\nrate_hz = 10.0\n",
            "line 3",
            "duplicate",
        ),
        ("[limits]\nmax_acel = 1.0\n", "max_acel", "unknown"),
        (
            "[limits]\nmax_accel = \"fast\"\n",
            "max_accel",
            "invalid type",
        ),
        // Unsafe for the loop: beyond what it can do, zero or negative limits, not finite.
        ("[servo]\nrate_hz = 20000.0\n", "servo.rate_hz", "outside"),
        ("[servo]\nrate_hz = 0.0\n", "servo.rate_hz", "outside"),
        ("[servo]\nrate_hz = nan\n", "servo.rate_hz", "not finite"),
        (
            "[limits]\nmax_accel = 0.0\n",
            "limits.max_accel",
            "must be > 0",
        ),
        (
            "[limits]\nmax_accel = -2.0\n",
            "limits.max_accel",
            "must be > 0",
        ),
        (
            "[limits]\nmax_speed = 0.0\n",
            "limits.max_speed",
            "must be > 0",
        ),
        (
            "[limits]\nmax_speed = inf\n",
            "limits.max_speed",
            "not finite",
        ),
        (
            "[collect]\nmax_accel = -1.0\n",
            "collect.max_accel",
            "must be > 0",
        ),
        (
            "[collect]\nmax_speed = 0.0\n",
            "collect.max_speed",
            "must be > 0",
        ),
        (
            "[servo]\nmax_feature_age_ms = 0.0\n",
            "servo.max_feature_age_ms",
            "must be > 0",
        ),
        (
            "[features]\nmax_abs_xy = -1.0\n",
            "features.max_abs_xy",
            "must be > 0",
        ),
    ];
    for (text, key, reason) in daemon_cases {
        let p = inst.write("bad.toml", text);
        let (code, err) = run("handeyed", &["--config", p.to_str().unwrap(), "--check"]);
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("bad.toml") && err.contains(key) && err.contains(reason),
            "{text:?}: expected file, {key:?} and {reason:?} in: {err}"
        );
    }
    // `[rt] priority` (issue 4) is checked when the key exists in this build.
    let p = inst.write("rt.toml", "[rt]\npriority = 1000\n");
    let (code, err) = run("handeyed", &["--config", p.to_str().unwrap(), "--check"]);
    if !err.contains("unknown field `rt`") {
        assert_eq!(code, Some(2), "priority 1000: {err}");
        assert!(err.contains("rt.toml") && err.contains("priority"), "{err}");
    }
    let plant_cases: &[(&str, &str, &str)] = &[
        ("[arm\n", "line 1", "TOML"),
        ("[arm]\nmax_accel = -1.0\n", "arm.max_accel", "must be > 0"),
        ("[arm]\nmax_speed = 0.0\n", "arm.max_speed", ""),
        (
            "[arm]\ncommand_timeout_ms = 0.0\n",
            "arm.command_timeout_ms",
            "",
        ),
        (
            "[physics]\nrate_hz = nan\n",
            "physics.rate_hz",
            "not finite",
        ),
        (
            "[object]\nmotion = \"zigzag\"\n",
            "zigzag",
            "unknown variant",
        ),
    ];
    for (text, key, reason) in plant_cases {
        let p = inst.write("plant.toml", text);
        let (code, err) = run(
            "sim-plant",
            &["--config", p.to_str().unwrap(), "--duration", "0.1"],
        );
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("plant.toml") && err.contains(key) && err.contains(reason),
            "{text:?}: expected file, {key:?} and {reason:?} in: {err}"
        );
    }
}

#[test]
fn malformed_weights_and_sample_files_are_refused_naming_file_and_reason() {
    let inst = Instance::new("badfiles-data");
    let good =
        std::fs::read_to_string(handeye_tests::repo_root().join("config/weights/default.json"))
            .expect("default weights");
    let doc: serde_json::Value = serde_json::from_str(&good).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut d = doc.clone();
        f(&mut d);
        d.to_string()
    };
    let weight_cases: Vec<(String, &str)> = vec![
        (
            "{\"format\": \"handeye-mlp\",\n  \"version\": 1,\n  oops".into(),
            "line 3",
        ),
        (good[..good.len() / 2].to_string(), "EOF"),
        (edit(&|d| d["hidden"] = 0.into()), "hidden"),
        (edit(&|d| d["hidden"] = 100000.into()), "hidden"),
        (
            edit(&|d| d["input_scale"][2] = (-1.0).into()),
            "input_scale[2]",
        ),
        (
            edit(&|d| d["w2"][1].as_array_mut().unwrap().truncate(3)),
            "w2[1]",
        ),
        (
            good.replacen("\"b1\": [", "\"b1\": [1e400, ", 1),
            "number out of range",
        ),
        (edit(&|d| d["activation"] = "relu".into()), "activation"),
        (edit(&|d| d["extra"] = 1.into()), "unknown field"),
        (edit(&|d| d["format"] = "other".into()), "format"),
    ];
    for (text, needle) in &weight_cases {
        let p = inst.write("w.json", text);
        let (code, err) = run("handeyed", &["--weights", p.to_str().unwrap(), "--check"]);
        assert_eq!(code, Some(2), "{needle}: {err}");
        assert!(
            err.contains("w.json") && err.contains(needle),
            "expected {needle:?}: {err}"
        );
    }
    let header = handeye_core::samples::HEADER;
    let row = "1,2,3,4,5,6,7,8,9,10,11,12";
    let sample_cases: Vec<(String, &str)> = vec![
        ("x,y,z\n".into(), "s.csv:1:"),
        (String::new(), "s.csv:1:"),
        (format!("{header}\n{row}\n1,2,3,4,5\n"), "s.csv:3:"),
        (
            format!("{header}\n{row}\n{row},13\n"),
            "more than 12 columns",
        ),
        (
            format!("{header}\n1,2,3,4,oops,6,7,8,9,10,11,12\n"),
            "column 5 (v)",
        ),
        (
            format!("{header}\n1,2,3,4,5,6,7,8,9,10,11,inf\n"),
            "not finite",
        ),
        (
            format!("{header}\n{row}\n{row}\n1,2,3,4,5,6,7,8,9,10,1"),
            "s.csv:4:",
        ),
    ];
    for (text, needle) in &sample_cases {
        let p = inst.write("s.csv", text);
        let out = inst.ctl(&[
            "train",
            "--samples",
            p.to_str().unwrap(),
            "--out",
            inst.dir.join("out.json").to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{needle}: {err}");
        assert!(err.contains(needle), "expected {needle:?}: {err}");
        assert!(!inst.dir.join("out.json").exists(), "no weights written");
    }
}

/// SIGTERM, then SIGKILL, to `handeyectl collect` and to the daemon during a collect run: the
/// file keeps every sample up to the last complete row, never a torn one.
#[test]
fn signals_during_collect_keep_whole_rows() {
    for (victim, sig) in [
        ("client", libc::SIGTERM),
        ("daemon", libc::SIGTERM),
        ("daemon", libc::SIGKILL),
    ] {
        let mut inst = Instance::new("collectsig");
        let daemon = inst.start_daemon(
            "[collect]\nsample_interval_ms = 10.0\n",
            &["--weights", "none"],
        );
        inst.start_plant("");
        inst.wait_status("plant connected", Duration::from_secs(30), |s| {
            s["plant_connected"] == true
        });
        let csv = inst.dir.join("samples.csv");
        let mut args = vec![
            "--prefix".to_string(),
            inst.prefix.clone(),
            "--iox-root".into(),
            inst.iox_root.display().to_string(),
        ];
        args.extend(
            [
                "collect",
                "--samples",
                "100000",
                "--out",
                csv.to_str().unwrap(),
            ]
            .map(String::from),
        );
        let mut child = Command::new(bin_dir().join("handeyectl"))
            .args(&args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        inst.wait_status("collecting", Duration::from_secs(30), |s| {
            s["collected"].as_u64().unwrap_or(0) > 20
        });
        if victim == "client" {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(child.id() as i32, sig) };
        } else {
            inst.signal(daemon, sig);
        }
        // The client exits by itself: on its signal, or when the daemon's stream ends.
        let start = Instant::now();
        let status = loop {
            if let Some(st) = child.try_wait().unwrap() {
                break st;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "hang guard: collect client still running after {sig} to the {victim}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(text.ends_with('\n'), "{victim}/{sig}: torn last row");
        let rows = handeye_core::samples::load(&csv)
            .unwrap_or_else(|e| panic!("{victim}/{sig}: whole rows only: {e}"));
        assert!(rows.len() > 20, "{victim}/{sig}: {} rows kept", rows.len());
        assert_eq!(rows.len(), text.lines().count() - 1);
        let _ = status;
        if victim == "client" {
            // The client told the daemon to stop: the arm rests.
            inst.wait_status(
                "rest after interrupted collect",
                Duration::from_secs(20),
                |s| s["mode"] == "rest",
            );
        }
    }
}

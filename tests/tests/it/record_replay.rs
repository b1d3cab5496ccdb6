//! Record and replay (issue 6): `handeyectl record` captures a real session into a recording
//! log, `handeyectl log summary/plot` read it, and `sim-plant replay` plays it back: in real
//! time into a real-time daemon, and in lockstep into a fresh daemon with
//! `servo.trigger = "lockstep"`, which must reproduce every recorded command bit for bit. Also:
//! a SIGKILLed recorder leaves a readable file, and bad files are refused naming file, offset
//! and reason.

use handeye_contract::process::Signal;
use handeye_tests::{bin_dir, num, Instance, Pid};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The plant starts off target, so that the first target is a real approach.
const PLANT: &str = "[object]\ninitial_offset = [0.03, -0.02, 0.02]\n";
/// The recorded sessions' daemon config (the defaults: fixed-rate 1 kHz).
const DAEMON: &str = "[servo]\nrate_hz = 1000.0\n";
/// The same, in lockstep.
const DAEMON_LOCKSTEP: &str = "[servo]\nrate_hz = 1000.0\ntrigger = \"lockstep\"\n";

/// Starts `handeyectl record --out FILE` (plus `extra`) and waits until it is subscribed.
fn start_recorder(inst: &mut Instance, out: &Path, extra: &[&str]) -> Pid {
    let mut args = vec![
        "record".to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let pid = inst.start_program("recorder", bin_dir().join("handeyectl"), &args);
    let start = Instant::now();
    while !inst.log(pid).contains("record: recording prefix") {
        assert!(
            inst.running(pid),
            "the recorder exited early: {}",
            inst.log(pid)
        );
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: the recorder did not start: {}",
            inst.log(pid)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    pid
}

/// Runs `bin args… --prefix P --iox-root R` to completion under a hang guard; returns the exit
/// code, stdout and stderr.
fn run_bounded(
    inst: &Instance,
    bin: &str,
    args: &[&str],
    guard: Duration,
) -> (i32, String, String) {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let out_p = inst.dir.join(format!("run-{bin}-{n}.out"));
    let err_p = inst.dir.join(format!("run-{bin}-{n}.err"));
    let mut child = Command::new(bin_dir().join(bin))
        .args(args)
        .arg("--prefix")
        .arg(&inst.prefix)
        .arg("--iox-root")
        .arg(&inst.iox_root)
        .current_dir(&inst.dir)
        .stdout(std::fs::File::create(&out_p).unwrap())
        .stderr(std::fs::File::create(&err_p).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {bin}: {e}"));
    let start = Instant::now();
    let code = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st.code().unwrap_or(-1);
        }
        if start.elapsed() > guard {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "hang guard: {bin} {args:?} still running after {guard:?}; stderr: {}",
                std::fs::read_to_string(&err_p).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (
        code,
        std::fs::read_to_string(&out_p).unwrap_or_default(),
        std::fs::read_to_string(&err_p).unwrap_or_default(),
    )
}

fn ctl_ok(inst: &Instance, args: &[&str]) -> String {
    let out = inst.ctl(args);
    assert!(
        out.status.success(),
        "handeyectl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn summary(inst: &Instance, file: &Path) -> serde_json::Value {
    let text = ctl_ok(
        inst,
        &["log", "summary", &file.display().to_string(), "--json"],
    );
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("summary JSON: {e}: {text}"))
}

fn u(v: &serde_json::Value) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("not an unsigned integer: {v}"))
}

fn stop(inst: &mut Instance, pid: Pid, what: &str) {
    inst.signal(pid, Signal::TERM);
    assert_eq!(
        inst.wait_exit(pid, Duration::from_secs(20)),
        Some(0),
        "{what} did not exit 0 on SIGTERM: {}",
        inst.log(pid)
    );
}

/// A daemon and a plant tracking under `inst`, recorded from before the daemon's first command.
/// Returns the recorder.
fn start_recorded_session(inst: &mut Instance, file: &Path) -> (Pid, Pid, Pid) {
    let rec = start_recorder(inst, file, &[]);
    let daemon = inst.start_daemon(DAEMON, &[]);
    let plant = inst.start_plant(PLANT);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    (rec, daemon, plant)
}

#[test]
fn a_recorded_session_is_summarised_plotted_and_replayed_exactly_in_lockstep() {
    let mut inst = Instance::new("recrep");
    let file = inst.dir.join("session.hel");
    let (rec, daemon, plant) = start_recorded_session(&mut inst, &file);
    ctl_ok(&inst, &["target", "0", "0", "0.1"]);
    std::thread::sleep(Duration::from_millis(2500));
    ctl_ok(&inst, &["target", "0.02", "-0.01", "0.1"]);
    std::thread::sleep(Duration::from_millis(2500));
    let before = num(&inst.status().expect("status"), "cycles") as u64;
    stop(&mut inst, rec, "the recorder");
    let after = num(&inst.status().expect("status"), "cycles") as u64;
    stop(&mut inst, plant, "the plant");
    stop(&mut inst, daemon, "the daemon");

    let s = summary(&inst, &file);
    eprintln!("{}", serde_json::to_string_pretty(&s).unwrap());
    assert_eq!(s["ended_cleanly"], true, "{s}");
    assert_eq!(u(&s["torn_tail_bytes"]), 0);
    assert_eq!(u(&s["dropped_by_recorder"]), 0);
    let c = &s["streams"]["commands"];
    let n = u(&c["count"]);
    // Every command of the session, from seq 1, none lost: as many as the daemon's cycles up
    // to the recorder's stop (status lags the loop by up to ~55 ms: 5 ms snapshots, 20 Hz).
    assert_eq!(u(&c["first_seq"]), 1, "{c}");
    assert_eq!(u(&c["lost"]), 0, "{c}");
    assert_eq!(u(&c["last_seq"]), n, "{c}");
    assert!(
        n + 100 >= before && n <= after + 100,
        "{n} commands recorded; the daemon reported {before} cycles before the recorder's stop \
         and {after} after"
    );
    assert!(n > 4000, "about 5 s at 1 kHz, got {n}");
    let f = &s["streams"]["features"];
    assert_eq!(u(&f["lost"]), 0, "{f}");
    assert!(u(&f["count"]) > 400, "about 5 s at 100 Hz: {f}");
    assert!(u(&s["streams"]["status"]["count"]) > 50, "20 Hz");
    assert!(u(&s["streams"]["ground_truth"]["count"]) > 400);
    assert_eq!(u(&s["streams"]["lockstep_tick"]["count"]), 0);
    let cm = &s["commands"];
    assert_eq!(u(&cm["target_changes"]), 2, "{cm}");
    assert!(u(&cm["modes"]["track"]) > 3000, "{cm}");
    assert!(
        u(&cm["modes"]["rest"]) > 0,
        "rest before the first target: {cm}"
    );
    assert!(u(&cm["regimes"]["3"]) > 0, "reached the PI regime: {cm}");
    let peak = cm["peak_accel"].as_f64().unwrap();
    assert!(peak > 0.01 && peak <= 2.0 + 1e-12, "peak |accel| {peak}");
    let age = &cm["feature_age"];
    let p50 = age["p50_ms"].as_f64().unwrap();
    assert!(p50 > 0.0 && p50 < 50.0, "feature age p50 {p50} ms");
    assert_eq!(u(&s["invalid_features"]), 0);
    // Text form.
    let text = ctl_ok(&inst, &["log", "summary", &file.display().to_string()]);
    assert!(
        text.contains("target changes: 2") && text.contains("ended cleanly"),
        "{text}"
    );

    // Plots.
    let plots = inst.dir.join("plots");
    ctl_ok(
        &inst,
        &[
            "log",
            "plot",
            &file.display().to_string(),
            "--out",
            &plots.display().to_string(),
        ],
    );
    for p in ["features.svg", "error.svg", "accel.svg"] {
        let svg = std::fs::read_to_string(plots.join(p)).expect(p);
        assert!(
            svg.starts_with("<svg") && svg.contains("<path d=\"M"),
            "{p}"
        );
    }

    // The exact check: a fresh lockstep daemon (own prefix and root) reproduces every command.
    let mut ls = Instance::new("recrep-ls");
    ls.start_daemon(DAEMON_LOCKSTEP, &[]);
    let (code, out, err) = run_bounded(
        &ls,
        "sim-plant",
        &["replay", &file.display().to_string(), "--lockstep"],
        Duration::from_secs(300),
    );
    assert!(
        out.contains(&format!("replayed {n} commands: {n} identical")),
        "exit {code}\nstdout: {out}\nstderr: {err}"
    );
    assert_eq!(code, 0, "stderr: {err}");
}

#[test]
fn a_sigkilled_recorder_leaves_a_readable_file() {
    let mut inst = Instance::new("reckill");
    // The daemon first: the recording then misses the session's first commands.
    inst.start_daemon(DAEMON, &[]);
    inst.start_plant(PLANT);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let file = inst.dir.join("killed.hel");
    let rec = start_recorder(&mut inst, &file, &[]);
    std::thread::sleep(Duration::from_millis(1500));
    inst.signal(rec, Signal::KILL);
    inst.wait_exit(rec, Duration::from_secs(10));

    let s = summary(&inst, &file);
    assert_eq!(s["ended_cleanly"], false, "{s}");
    assert!(s["dropped_by_recorder"].is_null());
    let c = &s["streams"]["commands"];
    // At most the last flush interval (100 ms) is lost.
    assert!(u(&c["count"]) > 1000, "{c}");
    assert!(u(&c["first_seq"]) > 1, "{c}");
    assert_eq!(u(&c["lost"]), 0, "{c}");
    let text = ctl_ok(&inst, &["log", "summary", &file.display().to_string()]);
    assert!(text.contains("killed"), "{text}");

    // Cut inside a record, as a write interrupted by SIGKILL can leave it: still readable.
    let bytes = std::fs::read(&file).unwrap();
    let torn = inst.dir.join("torn.hel");
    std::fs::write(&torn, &bytes[..bytes.len() - 7]).unwrap();
    let t = summary(&inst, &torn);
    assert_eq!(t["ended_cleanly"], false);
    assert!(u(&t["torn_tail_bytes"]) > 0, "{t}");
    assert!(t["ending"].as_str().unwrap().contains("torn"), "{t}");

    // A lockstep replay needs the session from command seq 1, and says so.
    let (code, _, err) = run_bounded(
        &inst,
        "sim-plant",
        &["replay", &file.display().to_string(), "--lockstep"],
        Duration::from_secs(60),
    );
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("killed.hel")
            && err.contains("starts at command seq")
            && err.contains("not 1"),
        "{err}"
    );
}

#[test]
fn corrupt_and_truncated_recordings_are_refused_naming_file_offset_and_reason() {
    let mut inst = Instance::new("recbad");
    inst.start_daemon(DAEMON, &[]);
    inst.wait_status("daemon up", Duration::from_secs(30), |s| {
        num(s, "cycles") > 0.0
    });
    let good = inst.dir.join("good.hel");
    // --duration ends the recording by itself, cleanly.
    let (code, out, err) = run_bounded(
        &inst,
        "handeyectl",
        &[
            "record",
            "--out",
            &good.display().to_string(),
            "--duration",
            "1",
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("recorded"), "{out}");
    let s = summary(&inst, &good);
    assert_eq!(s["ended_cleanly"], true);
    assert!(u(&s["streams"]["commands"]["count"]) > 500, "{s}");

    let bytes = std::fs::read(&good).unwrap();
    let bad = |name: &str, data: &[u8]| -> PathBuf {
        let p = inst.dir.join(name);
        std::fs::write(&p, data).unwrap();
        p
    };
    let refused = |p: &Path, reason: &[&str]| {
        let file = p.display().to_string();
        for args in [
            vec!["log", "summary", file.as_str()],
            vec!["log", "plot", file.as_str(), "--out", "plots-bad"],
        ] {
            let o = inst.ctl(&args);
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
            assert!(e.contains(&file), "names the file: {e}");
            for r in reason {
                assert!(e.contains(r), "{args:?}: expected {r:?} in: {e}");
            }
        }
        let (code, _, e) = run_bounded(
            &inst,
            "sim-plant",
            &["replay", &file],
            Duration::from_secs(60),
        );
        assert_eq!(code, 1, "{e}");
        assert!(
            e.contains(&file) && e.contains(reason[0]),
            "sim-plant replay: {e}"
        );
    };
    // A bit flipped in the payload of the last data record (the end record, 48 bytes, follows).
    let mut v = bytes.clone();
    let at = v.len() - 48 - 4;
    v[at] ^= 0x40;
    refused(
        &bad("flipped.hel", &v),
        &["corrupt", "offset ", "checksum mismatch"],
    );
    // Truncated inside the header.
    refused(
        &bad("short.hel", &bytes[..30]),
        &["truncated", "offset 30", "header"],
    );
    // Not a recording at all.
    refused(
        &bad("text.hel", b"t,x,y,z\n0,1,2,3\n"),
        &["not a handeye recording", "offset 0"],
    );
    // A later format version.
    let mut v = bytes.clone();
    v[8] = 2;
    refused(&bad("v2.hel", &v), &["format version 2", "offset 8"]);
    // A missing file.
    refused(&inst.dir.join("missing.hel"), &["cannot open"]);
}

#[test]
fn a_realtime_replay_feeds_a_daemon_fresh_features() {
    let mut inst = Instance::new("recrt");
    let file = inst.dir.join("rt.hel");
    let (rec, daemon, plant) = start_recorded_session(&mut inst, &file);
    ctl_ok(&inst, &["target", "0", "0", "0.1"]);
    std::thread::sleep(Duration::from_millis(2000));
    stop(&mut inst, rec, "the recorder");
    stop(&mut inst, plant, "the plant");
    stop(&mut inst, daemon, "the daemon");
    let s = summary(&inst, &file);
    let features = u(&s["streams"]["features"]["count"]);
    assert!(features > 150, "{s}");

    // A fresh real-time daemon, no plant: the replay is its camera.
    let mut rt = Instance::new("recrt-replay");
    rt.start_daemon(DAEMON, &[]);
    rt.wait_status("daemon up", Duration::from_secs(30), |s| {
        num(s, "cycles") > 0.0
    });
    let file2 = rt.dir.join("replayed.hel");
    let rec2 = start_recorder(&mut rt, &file2, &[]);
    let args = ["replay".to_string(), file.display().to_string()];
    let replay = rt.start_program("replay", bin_dir().join("sim-plant"), &args);
    // The daemon takes the replayed, re-stamped features as fresh: connected, not stale.
    rt.wait_status(
        "plant connected through the replay",
        Duration::from_secs(30),
        |s| s["plant_connected"] == true && s["rejected_features"] == 0,
    );
    assert_eq!(
        rt.wait_exit(replay, Duration::from_secs(60)),
        Some(0),
        "{}",
        rt.log(replay)
    );
    stop(&mut rt, rec2, "the second recorder");
    let r = summary(&rt, &file2);
    let f = &r["streams"]["features"];
    assert_eq!(
        u(&f["count"]),
        features,
        "every recorded feature replayed: {f}"
    );
    assert_eq!(u(&f["lost"]), 0);
    assert_eq!(f["first_seq"], s["streams"]["features"]["first_seq"]);
    assert_eq!(f["last_seq"], s["streams"]["features"]["last_seq"]);
    // Time stamps shifted to now: the daemon's feature ages are those of a live camera.
    let p50 = r["commands"]["feature_age"]["p50_ms"].as_f64().unwrap();
    assert!(p50 > 0.0 && p50 < 50.0, "feature age p50 {p50} ms");
    assert_eq!(u(&r["status"]["rejected_features"]), 0, "{r}");
}

/// The goal arm of issue 12 (gain error, lag, 500 Hz, newest), which publishes its hand state
/// (the default), starting off target.
const PLANT_HAND: &str = "[object]\ninitial_offset = [0.03, -0.02, 0.02]\n\n[arm]\n\
     velocity_lag_ms = 10.0\naccel_gain_error = 0.1\nbraking_accel = 3.0\n\
     control_rate_hz = 500.0\ncommand_rule = \"newest\"\n";

/// A controller whose commands depend on the hand's state directly (the Broyden estimator
/// pairs feature changes with the hand's displacement), so that a replay without the recorded
/// hand state could not reproduce them.
const DAEMON_HAND: &str = "[servo]\nrate_hz = 1000.0\n\n[mapping]\ncontroller = \"broyden\"\n";
const DAEMON_HAND_LOCKSTEP: &str =
    "[servo]\nrate_hz = 1000.0\ntrigger = \"lockstep\"\n\n[mapping]\ncontroller = \"broyden\"\n";

/// Records a real-time session of the goal arm with its hand state under `daemon`, and replays
/// it in lockstep into a fresh daemon with `daemon_lockstep`.
fn hand_state_session_replays_exactly(name: &str, daemon_cfg: &str, daemon_lockstep: &str) {
    let mut inst = Instance::new(name);
    let file = inst.dir.join("session.hel");
    let rec = start_recorder(&mut inst, &file, &[]);
    let daemon = inst.start_daemon(daemon_cfg, &[]);
    let plant = inst.start_plant(PLANT_HAND);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    ctl_ok(&inst, &["target", "0", "0", "0.1"]);
    std::thread::sleep(Duration::from_millis(2000));
    // The daemon uses the measured hand state (docs/ipc.md §4.6).
    let st = ctl_ok(&inst, &["status"]);
    assert!(st.contains("hand velocity    measured"), "{st}");
    ctl_ok(&inst, &["target", "0.02", "-0.01", "0.1"]);
    std::thread::sleep(Duration::from_millis(2000));
    stop(&mut inst, rec, "the recorder");
    stop(&mut inst, plant, "the plant");
    stop(&mut inst, daemon, "the daemon");

    let s = summary(&inst, &file);
    let c = &s["streams"]["commands"];
    let n = u(&c["count"]);
    assert_eq!(u(&c["lost"]), 0, "{c}");
    let h = &s["streams"]["hand_state"];
    assert!(u(&h["count"]) > 3000, "about 4 s at 1 kHz: {h}");
    assert_eq!(u(&h["lost"]), 0, "{h}");

    let mut ls = Instance::new(&format!("{name}-ls"));
    ls.start_daemon(daemon_lockstep, &[]);
    let (code, out, err) = run_bounded(
        &ls,
        "sim-plant",
        &["replay", &file.display().to_string(), "--lockstep"],
        Duration::from_secs(300),
    );
    assert!(
        out.contains(&format!("replayed {n} commands: {n} identical")),
        "exit {code}\nstdout: {out}\nstderr: {err}"
    );
    assert_eq!(code, 0, "stderr: {err}");
}

#[test]
fn a_session_with_hand_state_is_recorded_and_replayed_exactly_in_lockstep() {
    // The network controller: its commands hardly depend on V (docs/results.md, "Real arms"),
    // so this checks the recording and replay of the hand-state stream (lossless, replayed
    // without disturbing the commands) more than its effect.
    hand_state_session_replays_exactly("recrep-hand", DAEMON, DAEMON_LOCKSTEP);
}

/// A real-time Broyden session with hand state replays exactly: each command names the hand
/// state its cycle read (`Command.hand_seq`, contract 8). Before contract 8 the replay matched
/// states by time and this session differed from seq 1256 on (of 4032): a real-time cycle may
/// read a state stamped microseconds after its own clock reading.
#[test]
fn a_broyden_session_with_hand_state_is_replayed_exactly_in_lockstep() {
    hand_state_session_replays_exactly("recrep-hand-b", DAEMON_HAND, DAEMON_HAND_LOCKSTEP);
}

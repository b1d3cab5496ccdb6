//! Real-time set-up, trigger modes and latency reports, with the real processes. Nothing here
//! asserts a performance figure: the tests hold whether or not the system permits SCHED_FIFO,
//! pinning, memory locking and /dev/cpu_dma_latency (root or not), and on a loaded machine.
//! Daemons run without real-time priority (the harness's default) except in the two tests
//! that need the `[rt]` defaults, which use `Instance::realtime` and so run one at a time.

use handeye_contract::latency::parse_log;
use handeye_contract::process::Signal;
use handeye_tests::{num, Instance};
use std::time::Duration;

const MOVING: &str = "[object]\ninitial_offset = [0.05, -0.04, 0.03]\n";
const NAMES: [&str; 5] = ["wakeup", "compute", "feature_age", "period", "e2e"];

fn count(r: &serde_json::Value, scope: &str, h: &str) -> u64 {
    r[scope]["histograms"][h]["count"].as_u64().unwrap_or(0)
}

#[test]
fn status_reports_what_is_in_force_and_each_refusal_warns_once() {
    // The defaults themselves are under test: SCHED_FIFO 80 on CPU 1 where permitted.
    let mut inst = Instance::realtime("rtstatus");
    let d = inst.start_daemon("", &[]);
    let s = inst.wait_status("first snapshot", Duration::from_secs(30), |s| {
        num(s, "cycles") > 0.0
    });
    let rt = &s["rt"];
    assert_eq!(s["trigger"], "fixed-rate");
    let log = inst.log(d);
    for (flag, key) in [
        ("fifo", "rt.priority"),
        ("pinned", "rt.cpu"),
        ("memory_locked", "rt.lock_memory"),
        ("dma_latency", "rt.cpu_dma_latency"),
    ] {
        let on = rt[flag].as_bool().unwrap_or_else(|| panic!("{flag}: {rt}"));
        let warnings = log
            .lines()
            .filter(|l| l.contains("warning") && l.contains(&format!("{key}:")))
            .count();
        assert_eq!(
            warnings,
            if on { 0 } else { 1 },
            "{flag} = {on}, log:\n{log}"
        );
    }
    if rt["fifo"] == true {
        assert_eq!(rt["priority"], 80);
    }
    if rt["pinned"] == true {
        assert_eq!(rt["cpu"], 1);
    }
}

#[test]
fn disabled_measures_are_reported_off_without_warnings() {
    let mut inst = Instance::new("rtoff");
    let d = inst.start_daemon(
        "[rt]\npriority = 0\ncpu = -1\nlock_memory = false\nprefault_stack_kib = 0\ncpu_dma_latency = false\n",
        &[],
    );
    let s = inst.wait_status("first snapshot", Duration::from_secs(30), |s| {
        num(s, "cycles") > 0.0
    });
    assert_eq!(
        s["rt"],
        serde_json::json!({"fifo": false, "priority": 0, "pinned": false, "cpu": null,
                           "memory_locked": false, "dma_latency": false})
    );
    assert!(!inst.log(d).contains("warning"), "{}", inst.log(d));
}

#[test]
fn report_has_every_histogram_writes_hdr_log_and_plot_and_resets() {
    let mut inst = Instance::new("report");
    inst.start_daemon("[report]\ninterval_ms = 200.0\n", &[]);
    inst.start_plant(MOVING);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    let r = inst.wait_report("every histogram filled", Duration::from_secs(60), |r| {
        NAMES.iter().all(|h| count(r, "since_start", h) > 0)
            && count(r, "last_interval", "period") > 0
    });
    assert_eq!(r["unit"], "ns");
    for scope in ["since_start", "last_interval"] {
        for h in NAMES {
            let s = &r[scope]["histograms"][h];
            let v: Vec<u64> = ["min", "p50", "p90", "p99", "p99_9", "p99_99", "max"]
                .iter()
                .map(|k| s[*k].as_u64().unwrap())
                .collect();
            if s["count"].as_u64().unwrap() > 0 {
                assert!(v.windows(2).all(|w| w[0] <= w[1]), "{scope}.{h}: {s}");
            }
        }
        assert!(r[scope]["deadline_misses"].is_u64());
    }
    assert!(num(&r["since_start"], "cycles") >= num(&r["last_interval"], "cycles"));
    // A local plant's features crossed no bridge: the link histogram (contract 9) stays empty
    // (`bridge::` fills it).
    assert_eq!(count(&r, "since_start", "link"), 0, "{r}");
    // The period histogram holds one value per cycle but the first.
    assert!(count(&r, "since_start", "period") + 1 >= r["since_start"]["cycles"].as_u64().unwrap());

    let hdr = inst.dir.join("lat.hdr");
    let svg = inst.dir.join("lat.svg");
    let out = inst.ctl(&[
        "report",
        "--hdr-log",
        hdr.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("since start") && text.contains("p99.99"),
        "{text}"
    );
    assert!(text.contains("no feature crossed a bridge"), "{text}");
    let log = std::fs::read(&hdr).unwrap();
    let intervals = parse_log(&log).unwrap();
    for h in NAMES {
        assert!(intervals.iter().any(|i| i.tag == h), "no {h} in the log");
    }
    assert!(intervals
        .iter()
        .any(|i| i.tag == "period" && !i.hist.is_empty()));
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert!(
        plot.starts_with("<svg") && plot.contains("<path d=\"M"),
        "{plot}"
    );

    let before = inst.report(&["--reset"]).expect("report --reset");
    let after = inst.report(&[]).expect("report after reset");
    let end_before = before["since_start"]["end_time_ns"].as_u64().unwrap();
    let start_after = after["since_start"]["start_time_ns"].as_u64().unwrap();
    assert!(
        start_after == 0 || start_after >= end_before,
        "since-start was not reset: before {before}, after {after}"
    );
}

#[test]
fn sigterm_writes_the_final_report() {
    let mut inst = Instance::new("finalreport");
    let path = inst.dir.join("final.json");
    let d = inst.start_daemon(
        &format!(
            "[report]\ninterval_ms = 100.0\nfinal_path = \"{}\"\n",
            path.display()
        ),
        &[],
    );
    inst.wait_report("a full interval", Duration::from_secs(30), |r| {
        count(r, "since_start", "wakeup") > 0
    });
    inst.signal(d, Signal::TERM);
    assert_eq!(
        inst.wait_exit(d, Duration::from_secs(20)),
        Some(0),
        "{}",
        inst.log(d)
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(j["since_start"]["cycles"].as_u64().unwrap() > 0, "{j}");
    let hdr = std::fs::read(inst.dir.join("final.hdr")).unwrap();
    assert!(!parse_log(&hdr).unwrap().is_empty());
}

fn frame_mode_tracks(name: &str, wait: &str) {
    let mut inst = Instance::new(name);
    // A 50 Hz watchdog under a 100 Hz camera: every cycle should start on a frame.
    inst.start_daemon(
        &format!(
            "[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\nframe_wait = \"{wait}\"\n\
             [report]\ninterval_ms = 200.0\n"
        ),
        &[],
    );
    inst.start_plant(MOVING);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    let s = inst.wait_status("converged", Duration::from_secs(60), |s| {
        s["mode"] == "track" && num(s, "error") < 1e-4
    });
    assert_eq!(s["trigger"], format!("frame-{wait}"));
    // In an interval wholly after convergence (the plant has long been sending), frames
    // started most cycles: with frames every 10 ms the 20 ms watchdog fires only when a frame
    // is late by more than a frame period (on a loaded machine, now and then; measured 16 of
    // 17 to 21 of 21 with the machine's load average near 19), and a trigger that ignored
    // frames would start none.
    let li = |r: &serde_json::Value, k: &str| r["last_interval"][k].as_u64().unwrap_or(0);
    let first = inst.wait_report("a first interval", Duration::from_secs(30), |r| {
        li(r, "end_time_ns") > 0
    });
    let converged_by = li(&first, "end_time_ns");
    let r = inst.wait_report(
        "an interval after convergence",
        Duration::from_secs(30),
        |r| li(r, "start_time_ns") >= converged_by && count(r, "since_start", "e2e") > 0,
    );
    let (frame_cycles, cycles) = (li(&r, "frame_cycles"), li(&r, "cycles"));
    assert!(
        cycles > 0 && frame_cycles * 2 > cycles,
        "{frame_cycles} of {cycles} cycles started by a frame: {r}"
    );
}

#[test]
fn frame_trigger_woken_by_event_tracks() {
    frame_mode_tracks("frameevent", "event");
}

#[test]
fn frame_trigger_by_polling_tracks() {
    // Busy-polling at real-time priority would hold a core of the shared test machine: like
    // every test daemon (the harness's default), this one runs SCHED_OTHER, unpinned.
    frame_mode_tracks("framepoll", "poll");
}

#[test]
fn frame_trigger_watchdog_rests_the_arm_without_frames() {
    let mut inst = Instance::new("framewd");
    inst.start_daemon("[servo]\nrate_hz = 100.0\ntrigger = \"frame\"\n", &[]);
    // No plant: only the watchdog starts cycles, and they command rest.
    let s = inst.wait_status("watchdog cycles", Duration::from_secs(30), |s| {
        num(s, "cycles") > 20.0
    });
    assert_eq!(s["mode"], "rest");
    assert_eq!(s["rest_reason"], "feature-stale");
    let r = inst.wait_report("an interval", Duration::from_secs(30), |r| {
        r["since_start"]["cycles"].as_u64().unwrap_or(0) > 0
    });
    assert_eq!(r["since_start"]["frame_cycles"], 0);
    assert!(count(&r, "since_start", "wakeup") > 0);
}

/// A stall of the whole daemon (SIGSTOP for 300 ms at 1 kHz) is one late wake-up that skips
/// about 300 deadlines: the report counts both, the way cyclictest would count the one overrun.
/// Real-time priority keeps the load of the machine from adding late wake-ups of its own.
#[test]
fn a_stall_is_one_late_wake_up_skipping_many_deadlines() {
    let mut inst = Instance::realtime("latewake");
    let d = inst.start_daemon("[report]\ninterval_ms = 200.0\n", &[]);
    let scope = |r: &serde_json::Value, k: &str| r["since_start"][k].as_u64().unwrap();
    let before = inst.wait_report("a first interval", Duration::from_secs(30), |r| {
        r["since_start"]["cycles"].as_u64().unwrap_or(0) > 0
    });
    inst.signal(d, Signal::STOP);
    std::thread::sleep(Duration::from_millis(300));
    inst.signal(d, Signal::CONT);
    let after = inst.wait_report("the stall reported", Duration::from_secs(30), |r| {
        scope(r, "deadline_misses") >= scope(&before, "deadline_misses") + 250
    });
    let misses = scope(&after, "deadline_misses") - scope(&before, "deadline_misses");
    let late = scope(&after, "late_wakeups") - scope(&before, "late_wakeups");
    // The stall itself is one; a loaded VM adds a few late wake-ups of its own, each skipping
    // at least one deadline.
    assert!(late >= 1, "late wake-ups {late}, skipped {misses}: {after}");
    assert!(
        late * 10 < misses,
        "late wake-ups {late}, skipped {misses}: {after}"
    );
    // That wake-up came at least the 300 ms of the stall after its deadline (the deadline was
    // at most one period after SIGSTOP), and the deadlines it skipped are all counted.
    let longest = after["since_start"]["histograms"]["wakeup"]["max"]
        .as_u64()
        .unwrap();
    assert!(
        longest >= 290_000_000,
        "longest wake-up delay {longest} ns after a 300 ms stall: {after}"
    );
    assert!(
        misses + 1 >= longest * 99 / 100 / 1_000_000,
        "the longest wake-up ({longest} ns) skipped more deadlines than the {misses} counted"
    );
}

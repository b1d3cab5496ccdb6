//! Scenario runs (issue 3): `handeyectl scenario run` with the real processes, in lockstep for
//! every case of the paper's Fig. 5 (deterministic, so the bounds are tight), once in real time
//! (Fig. 5(a)), the identical-traces check, the refusal of bad scenario files before anything
//! starts, and where `scenario compare` writes its table.

use handeye_tests::{repo_root, Instance};
use std::path::{Path, PathBuf};

fn metric(m: &serde_json::Value, key: &str) -> f64 {
    m["metrics"][key]
        .as_f64()
        .unwrap_or_else(|| panic!("metrics.{key} missing or null: {m}"))
}

/// Runs `scenarios/paper/{name}.toml` in lockstep (optionally with another controller) into
/// `inst.dir/{out}`; returns the metrics and the output directory.
fn lockstep(
    inst: &Instance,
    name: &str,
    controller: Option<&str>,
    out: &str,
) -> (serde_json::Value, PathBuf) {
    let file = repo_root().join(format!("scenarios/paper/{name}.toml"));
    lockstep_file(inst, &file, controller, out)
}

/// Runs the scenario `file` in lockstep from the repository root into `inst.dir/{out}`.
fn lockstep_file(
    inst: &Instance,
    file: &Path,
    controller: Option<&str>,
    out: &str,
) -> (serde_json::Value, PathBuf) {
    let name = file.display().to_string();
    let dir = inst.dir.join(out);
    let mut args = vec![
        "scenario".to_string(),
        "run".into(),
        file.display().to_string(),
        "--out".into(),
        dir.display().to_string(),
        "--lockstep".into(),
    ];
    if let Some(c) = controller {
        args.extend(["--controller".into(), c.into()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    // From the repository root, as docs/scenarios.md says (5d names its weights by a relative path).
    let run = inst.ctl_in(&repo_root(), &args);
    assert!(
        run.status.success(),
        "{name}: {}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    (read_metrics(&dir), dir)
}

fn read_metrics(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

/// Fig. 5(a) in lockstep. Measured (deterministic): PI regime entered at 1.26 s, error first
/// below 1e-6 at 2.28 s (1.02 s later; goal: within 2 s), and below it for good from 5.96 s (the
/// object starts at 5 s); steady-state max 6.7e-16; hand 0.45 m out (twice the training
/// half-range is 0.2 m); final hand-object drift 4.5e-15 m.
#[test]
fn lockstep_paper_5a_converges_below_1e_6_within_2_s_of_the_pi_regime() {
    let inst = Instance::new("ls5a");
    let (m, dir) = lockstep(&inst, "5a", None, "5a");
    assert_eq!(m["lockstep"], true);
    assert!(
        metric(&m, "first_below_threshold_s") - metric(&m, "pi_entry_s") < 2.0,
        "{m}"
    );
    assert!(metric(&m, "below_threshold_from_s") < 6.5, "{m}");
    assert!(metric(&m, "steady_state_max") < 1e-12, "{m}");
    assert!(metric(&m, "settling_time_s") < 2.0, "{m}");
    assert!(metric(&m, "hand_max_axis_excursion_m") > 0.4, "{m}");
    assert!(metric(&m, "offset_drift_final_m") < 1e-9, "{m}");
    assert_eq!(m["metrics"]["stayed_in_view"], true);
    assert_eq!(m["daemon"]["deadline_misses"], 0);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(
        trace.lines().count(),
        3002,
        "header + one row per 100 Hz frame, 0..=30 s"
    );
}

/// Fig. 5(b)-(d) in lockstep, against the calibrated oracle on 5b. Measured: 5b network RMS
/// 3.44e-4 against the oracle's 3.58e-4 (0.96x; goal <= 1.05x); 5c (mount changed, not
/// retrained) 3.50e-4 and 5d (rough network) 3.50e-4, 1.02x the network on 5b (goal <= 2x);
/// their constant-velocity variants converge to 8.3e-16 and 6.2e-16 (goal: below 1e-5).
#[test]
fn lockstep_paper_5b_5c_5d_against_the_calibrated_oracle() {
    let inst = Instance::new("ls5bcd");
    let (b, _) = lockstep(&inst, "5b", None, "5b");
    let (oracle, _) = lockstep(&inst, "5b", Some("jacobian-oracle"), "5b-oracle");
    let (c, _) = lockstep(&inst, "5c", None, "5c");
    let (d, _) = lockstep(&inst, "5d", None, "5d");
    let rms = |m: &serde_json::Value| metric(m, "rms_error");
    assert!(rms(&b) <= 1.05 * rms(&oracle), "5b {b}\noracle {oracle}");
    for (name, m) in [("5c", &c), ("5d", &d)] {
        assert!(rms(m) <= 2.0 * rms(&b), "{name} {m}\n5b {b}");
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{name}");
        assert!(metric(m, "settling_time_s") < 6.0, "{name} {m}");
    }
    for name in ["5c-cv", "5d-cv"] {
        let (m, _) = lockstep(&inst, name, None, name);
        assert!(metric(&m, "steady_state_max") < 1e-5, "{name} {m}");
        // Measured with the feature estimator's disturbance feed-forward: 5c-cv (changed mount)
        // stays below 1e-6 from 12.1 s (its steady state is 7e-14): the feed-forward's low-pass
        // gives the changed mount a slow tail. A regression of the time to 1e-6, reported in
        // docs/method.md §3a.
        assert!(metric(&m, "below_threshold_from_s") < 15.0, "{name} {m}");
    }
}

/// A plan beyond the network's box of trained accelerations is extrapolated along its ray
/// (`mapping.plan_reach = "ray"`, the default since session 15; docs/method.md §3): the rough
/// network of Fig. 5(d), whose box maps to at most 1.38 m/s², then commands the arm's 2 m/s²
/// (`limits.max_accel`) at the onset of the motion. Measured (lockstep, deterministic): peak
/// 2.00 m/s² and RMS 1.11e-4 with the ray, 1.38 m/s² and 1.39e-4 with the plan scaled into the
/// box (`"box"`, the behaviour before); the calibrated controller 1.09e-4.
#[test]
fn lockstep_a_plan_beyond_the_box_reaches_the_arms_limit_along_its_ray() {
    let inst = Instance::new("lsray");
    let (ray, _) = lockstep(&inst, "5d", None, "5d-ray");
    let src = std::fs::read_to_string(repo_root().join("scenarios/paper/5d.toml")).unwrap();
    assert!(
        src.contains("[daemon.mapping]\n"),
        "5d.toml has a mapping table"
    );
    let boxed = src.replacen(
        "[daemon.mapping]\n",
        "[daemon.mapping]\nplan_reach = \"box\"\n",
        1,
    );
    let file = inst.dir.join("5d-box.toml");
    std::fs::write(&file, boxed).unwrap();
    let (bx, _) = lockstep_file(&inst, &file, None, "5d-box");
    let peak = |m: &serde_json::Value| metric(m, "peak_accel");
    let rms = |m: &serde_json::Value| metric(m, "rms_error");
    assert!(peak(&ray) > 1.99, "ray {ray}");
    assert!(peak(&bx) < 1.6, "box {bx}");
    assert!(rms(&ray) < 0.9 * rms(&bx), "ray {ray}\nbox {bx}");
    for m in [&ray, &bx] {
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
        assert_eq!(m["daemon"]["faults"], 0, "{m}");
    }
}

/// The circle of 0.1 m at 0.2 Hz (issue 11), network, in lockstep. Measured: RMS 4.24e-4
/// (goal 3e-4, missed: docs/method.md §3a), steady-state mean 2.47e-4, always in the PI regime
/// after the onset. Before the switching rules of docs/method.md §3 the loop sat at the d1
/// boundary in regimes 1-2: steady-state mean 3.000e-3 = d1, RMS 3.10e-3.
#[test]
fn lockstep_circle_is_tracked_in_the_pi_regime() {
    let inst = Instance::new("lscircle");
    let file = repo_root().join("scenarios/real-camera/circle-0.1m-0.2hz.toml");
    let (m, dir) = lockstep_file(&inst, &file, None, "circle");
    assert!(metric(&m, "rms_error") < 5e-4, "{m}");
    assert!(metric(&m, "steady_state_mean") < 3.5e-4, "{m}");
    // From 1 s after the onset on, every tracked row is in the PI regime.
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, regime) = (col("t"), col("regime"));
    let mut rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[t].parse::<f64>().unwrap() >= 6.0 {
            assert_eq!(f[regime], "3", "{line}");
            rows += 1;
        }
    }
    assert!(rows > 2000, "{rows} rows");
}

/// The static object seen by a 0.5 px, 50 Hz, 15 ms camera (issue 11), with the camera's noise
/// configured, in lockstep: the network trained on noisy samples (`noisy-50hz.json`) against
/// the calibrated controller. Measured before session 11's defaults: mean true error over the
/// final 5 s 3.64e-4 against 3.46e-4 (1.05x; goal <= 1.5x). Before the feed-forward time rule of docs/method.md §3a the
/// network was lost (6.2e-2).
#[test]
fn lockstep_noisy_static_network_is_within_1_5x_of_the_calibrated_controller() {
    let inst = Instance::new("lsnoisy");
    let committed =
        std::fs::read_to_string(repo_root().join("scenarios/real-camera/static-noisy-50hz.toml"))
            .unwrap();
    let file = inst.dir.join("static-noisy-configured.toml");
    std::fs::write(
        &file,
        format!("{committed}\n[daemon.estimator]\nnoise_xy = 6.25e-4\nnoise_z = 8.8e-4\n"),
    )
    .unwrap();
    let (net, _) = lockstep_file(&inst, &file, None, "network");
    let (cal, _) = lockstep_file(&inst, &file, Some("jacobian-oracle"), "calibrated");
    let mean = |m: &serde_json::Value| metric(m, "steady_state_mean");
    assert!(mean(&cal) < 4e-4, "{cal}");
    assert!(
        mean(&net) <= 1.5 * mean(&cal),
        "network {net}\ncalibrated {cal}"
    );
}

/// The same camera with the default config, its noise never stated (issue 11): the daemon
/// measures the noise and lets the process noise fall while the object is still, and the loop
/// runs slower while the filter is that slow (docs/method.md §3, "The loop's bandwidth", and
/// §3a). Measured (session 12): final mean 2.57e-4 network, 2.60e-4 calibrated, commanded
/// acceleration RMS there 0.044 and 0.031 m/s² (goal 0.05); without the slow-down
/// (`generator.min_speedup = 1`, session 11) 2.40e-4 and 2.51e-4, 0.088 and 0.061 m/s². Until
/// session 11 the default lost the object with the network (2.6e-1) and the calibrated
/// controller hunted (4.95e-3).
#[test]
fn lockstep_a_noisy_camera_never_configured_is_held_with_the_default_config() {
    let inst = Instance::new("lsnoisydef");
    let file = repo_root().join("scenarios/real-camera/static-noisy-50hz.toml");
    let accel = |m: &serde_json::Value| m["metrics"]["accel_rms_final"].as_f64().unwrap();
    for (controller, label) in [(None, "network"), (Some("jacobian-oracle"), "calibrated")] {
        let (m, _) = lockstep_file(&inst, &file, controller, label);
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
        assert!(metric(&m, "steady_state_mean") < 3.5e-4, "{label}: {m}");
        assert!(accel(&m) < 0.05, "{label}: {m}");
        assert_eq!(m["metrics"]["rest_fraction_final"], 0.0, "{label}: {m}");
    }
    // The slow-down is what meets the acceleration goal: without it the network chatters
    // twice as much.
    let committed = std::fs::read_to_string(&file).unwrap();
    let never = inst.dir.join("static-noisy-never-slowed.toml");
    std::fs::write(
        &never,
        format!("{committed}\n[daemon.generator]\nmin_speedup = 1.0\n"),
    )
    .unwrap();
    let (m, _) = lockstep_file(&inst, &never, None, "network-never-slowed");
    assert!(accel(&m) > 0.07, "{m}");
}

/// A detector that reports whole pixels (0.3 px of noise rounded to the pixel grid, 60 Hz,
/// 25 ms), a still object, the default config. Most frames repeat exactly; until session 13 the
/// online noise measurement took that for a noise-free camera and the loop chattered at the
/// acceleration limit (network: final mean 5.2e-3, acceleration RMS 1.46 m/s²). Measured
/// (session 13): final mean 5.5e-4 (network) and 3.3e-4 (calibrated), acceleration RMS
/// 0.164 and 0.065 m/s².
#[test]
fn lockstep_a_camera_reporting_whole_pixels_is_held_with_the_default_config() {
    let inst = Instance::new("lswholepx");
    let file = repo_root().join("scenarios/real-camera/static-whole-pixels-60hz.toml");
    for (controller, label) in [(None, "network"), (Some("jacobian-oracle"), "calibrated")] {
        let (m, _) = lockstep_file(&inst, &file, controller, label);
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
        assert!(metric(&m, "steady_state_mean") < 1e-3, "{label}: {m}");
        assert!(metric(&m, "accel_rms_final") < 0.2, "{label}: {m}");
        assert_eq!(m["metrics"]["rest_fraction_final"], 0.0, "{label}: {m}");
    }
}

/// A waypoint trajectory (four legs, a velocity step at each corner) and a target change, in
/// lockstep. Measured: in view throughout, two target segments, the error below 1e-6 from
/// t = 20.95 s (the object stops at 20 s), steady-state max 6.6e-7, peak accel 0.39 m/s².
#[test]
fn lockstep_waypoints_with_a_target_change() {
    let inst = Instance::new("lswp");
    let file = repo_root().join("scenarios/examples/waypoints.toml");
    let dir = inst.dir.join("wp");
    let run = inst.ctl_in(
        &repo_root(),
        &[
            "scenario",
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--lockstep",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let m = read_metrics(&dir);
    assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
    assert_eq!(m["metrics"]["segments"].as_array().unwrap().len(), 2, "{m}");
    assert!(metric(&m, "below_threshold_from_s") < 22.0, "{m}");
    assert!(metric(&m, "steady_state_max") < 1e-5, "{m}");
    assert!(
        metric(&m, "object_max_axis_excursion_m") > 0.029,
        "the object moved: {m}"
    );
}

/// Runs `scenarios/real-arm/{name}.toml` in lockstep into `inst.dir/{name}`.
fn lockstep_real_arm(inst: &Instance, name: &str) -> (serde_json::Value, PathBuf) {
    let file = repo_root().join(format!("scenarios/real-arm/{name}.toml"));
    let dir = inst.dir.join(name);
    let run = inst.ctl_in(
        &repo_root(),
        &[
            "scenario",
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--lockstep",
        ],
    );
    assert!(
        run.status.success(),
        "{name}: {}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    (read_metrics(&dir), dir)
}

/// Issue 12: realistic arms (the measured-goal arm: 10 ms lag, +10 % gain, braking 3 m/s²,
/// 500 Hz newest; and 40 ms plant stalls) run in lockstep, and every command the daemon sends
/// stays finite and within its `limits.max_accel` (2 m/s², the default), with no mapping fault;
/// the hand stays within the arm's speed limit and the object in view. Tracking is no worse
/// than 1.3 × the ideal arm's RMS (measured: 1.14 × for the goal arm, 1.00 × for the stalls;
/// before the daemon uses a measured hand state).
#[test]
fn lockstep_real_arms_keep_commands_finite_and_within_limits() {
    let inst = Instance::new("lsarm");
    let (ideal, _) = lockstep_real_arm(&inst, "5b-ideal-arm");
    for name in ["5b-goal-arm", "5b-stall-40ms"] {
        let (m, dir) = lockstep_real_arm(&inst, name);
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{name} {m}");
        assert_eq!(m["daemon"]["faults"], 0, "{name} {m}");
        let peak = metric(&m, "peak_accel");
        assert!(peak.is_finite() && peak <= 2.0 + 1e-9, "{name}: {peak}");
        assert!(
            metric(&m, "rms_error") <= 1.3 * metric(&ideal, "rms_error"),
            "{name} {m}\nideal {ideal}"
        );
        let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
        let mut lines = trace.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
        let (ax, vx) = (col("ax"), col("hand_vx"));
        let mut rows = 0;
        for line in lines {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            let a = [f[ax], f[ax + 1], f[ax + 2]];
            let v = [f[vx], f[vx + 1], f[vx + 2]];
            assert!(a.iter().chain(&v).all(|x| x.is_finite()), "{name}: {line}");
            assert!(
                handeye_contract::vec3::norm(a) <= 2.0 + 1e-9,
                "{name}: {line}"
            );
            assert!(
                handeye_contract::vec3::norm(v) <= 0.5 + 1e-9,
                "{name}: {line}"
            );
            rows += 1;
        }
        assert_eq!(rows, 3001, "{name}: one row per frame");
    }
}

/// A sluggish arm (50 ms velocity lag) in lockstep: with the lag stated
/// (`generator.arm_lag_ms`, as `scenarios/real-arm/5b-lag-50ms.toml` does) the loop's bandwidth
/// stays within what the lag allows and it tracks; stated at half its value it still tracks;
/// unstated, it is measured from the hand state; unstated without hand state, the ring guard (`generator.ring_guard`) finds the loop ringing and cuts its
/// bandwidth, and without the guard it rings at the acceleration limit throughout. Measured
/// (session 13, network): stated, final mean 6.3e-5, RMS 3.8e-4; at half, 9.0e-6; unstated,
/// found after 15–20 s, 1.3e-5 and 6.9e-4 RMS; unstated without the guard, 1.1e-3 and a final
/// acceleration RMS of 1.5 m/s². Since session 14 an unstated lag is measured from the hand
/// state (`generator.measure_arm_lag`: 49.7 ms, believed at 1.86 s, final mean 6.2e-5); the guard's case
/// is the plant without hand state.
#[test]
fn lockstep_an_arm_that_lags_tracks_once_its_lag_is_stated_or_found() {
    let inst = Instance::new("lslag");
    let (m, _) = lockstep_real_arm(&inst, "5b-lag-50ms");
    assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
    assert!(metric(&m, "steady_state_mean") < 2e-4, "{m}");
    assert!(metric(&m, "accel_rms_final") < 0.2, "{m}");
    let committed =
        std::fs::read_to_string(repo_root().join("scenarios/real-arm/5b-lag-50ms.toml")).unwrap();
    let stated = "arm_lag_ms = 50.0";
    assert!(
        committed.contains(stated),
        "5b-lag-50ms changed: update this test"
    );
    let no_hand_state = "\n[plant.hand_state]\npublish = false\n";
    for (keys, label, rings, measured) in [
        // Stated at half its value, no hand state (which would measure it).
        ("arm_lag_ms = 25.0", "half", false, false),
        // Not stated: measured from the plant's hand state, which sim-plant publishes.
        ("arm_lag_ms = 0.0", "unstated", false, true),
        // Not stated, and no hand state to measure it from: the ring guard finds the ring.
        ("arm_lag_ms = 0.0", "unstated-no-hand-state", false, false),
        (
            "arm_lag_ms = 0.0\nring_guard = false",
            "unguarded",
            true,
            false,
        ),
    ] {
        let file = inst.dir.join(format!("lag-{label}.toml"));
        let mut text = committed.replace(stated, keys);
        if label != "unstated" {
            text += no_hand_state;
        }
        std::fs::write(&file, text).unwrap();
        let (m, out) = lockstep_file(&inst, &file, None, label);
        assert_eq!(m["metrics"]["stayed_in_view"], true, "{label}: {m}");
        if rings {
            assert!(metric(&m, "steady_state_mean") > 5e-4, "{label}: {m}");
            assert!(metric(&m, "accel_rms_final") > 0.5, "{label}: {m}");
        } else {
            assert!(metric(&m, "steady_state_mean") < 2e-4, "{label}: {m}");
            assert!(metric(&m, "accel_rms_final") < 0.2, "{label}: {m}");
        }
        // The daemon says what it measured, once; within 10 % of the arm's 50 ms.
        let log = std::fs::read_to_string(out.join("handeyed.log")).unwrap();
        let said: Vec<f64> = log
            .lines()
            .filter_map(|l| l.split("handeyed: arm: lag ").nth(1))
            .filter_map(|r| r.split(" ms measured").next()?.parse().ok())
            .collect();
        if measured {
            assert_eq!(said.len(), 1, "{label}: {log}");
            assert!((said[0] - 50.0).abs() < 5.0, "{label}: {log}");
        } else {
            assert!(
                said.is_empty(),
                "{label}: nothing measured without hand state: {log}"
            );
        }
    }
    // No lag, but an arm whose own acceleration limit (1 m/s²) is below the daemon's (2): it
    // falls short of the commands at the onset of the motion for a moment, which fits a lag
    // that grows and goes; no such lag is believed (measured: 0.0, 2.6, 4.6, 0.0 ms logged;
    // the first version, without the agreement over 0.5 s, believed up to 47.6 ms and ran 1.78
    // times the RMS of the run without the measurement).
    let file = inst.dir.join("lag-short-arm.toml");
    let text = committed.replace(stated, "arm_lag_ms = 0.0").replace(
        "velocity_lag_ms = 50.0",
        "velocity_lag_ms = 0.0\nmax_accel = 1.0",
    );
    std::fs::write(&file, text).unwrap();
    let (m, out) = lockstep_file(&inst, &file, None, "short-arm");
    assert_eq!(m["metrics"]["stayed_in_view"], true, "{m}");
    let log = std::fs::read_to_string(out.join("handeyed.log")).unwrap();
    for l in log
        .lines()
        .filter_map(|l| l.split("handeyed: arm: lag ").nth(1))
    {
        let ms: f64 = l.split(" ms measured").next().unwrap().parse().unwrap();
        assert!(ms < 10.0, "no lag taken from the arm's own limit: {log}");
    }
}

/// Lockstep is deterministic: two runs of one scenario write byte-identical traces.
#[test]
fn two_lockstep_runs_give_identical_traces() {
    let inst = Instance::new("lsdet");
    let (_, one) = lockstep(&inst, "5b", None, "one");
    let (_, two) = lockstep(&inst, "5b", None, "two");
    let a = std::fs::read(one.join("trace.csv")).unwrap();
    let b = std::fs::read(two.join("trace.csv")).unwrap();
    assert!(a.len() > 100_000, "a full trace ({} bytes)", a.len());
    assert!(a == b, "the traces differ");
}

/// Fig. 5(a) with the network in real time: acquire the object, then track it at constant
/// velocity out of the training space. Bounds the code reaches, with margin: on the development VM the
/// steady-state error over the final 3 s was 5.5e-16 (max) and the error stayed below 1e-6
/// from t = 5.96 s (the object starts moving at 5.0 s) to the end.
#[test]
fn paper_5a_converges_with_the_network() {
    // A real-time scenario run: the runner starts handeyed with the scenario's `[daemon]`
    // config, whose `[rt]` defaults (SCHED_FIFO 80, CPU 1) the harness cannot change, so it
    // runs as a real-time test, one at a time with the others.
    let inst = Instance::realtime("scn5a");
    let file = repo_root().join("scenarios/paper/5a.toml");
    let out = inst.dir.join("5a");
    let run = inst.ctl(&[
        "scenario",
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["controller"], "network");
    assert!(metric(&m, "steady_state_max") < 1e-9, "{m}");
    // First below 1e-6 early. (That it then *stays* below is not asserted: these runs are real
    // time, not lockstep, and a CPU-starved plant on a loaded 2-core machine can kick the error
    // up once, as in one CI-like run where it peaked at 3.7e-3 at t = 19 s and recovered.)
    assert!(metric(&m, "first_below_threshold_s") < 9.0, "{m}");
    // 1.3 s on a quiet machine; a late disturbance (see above) moves the last band exit.
    assert!(metric(&m, "settling_time_s") < 29.0, "{m}");
    assert_eq!(m["metrics"]["stayed_in_view"], true);
    // It kept tracking while the hand went twice the training half-range (0.2 m) away.
    assert!(metric(&m, "hand_max_axis_excursion_m") > 0.39, "{m}");
    // Under 1e-4 m on a quiet machine; 1.3e-3 m in the disturbed run described above.
    assert!(metric(&m, "offset_drift_final_m") < 5e-3, "{m}");
    for f in [
        "trace.csv",
        "fig5.svg",
        "error.svg",
        "sim-plant.toml",
        "handeyed.toml",
    ] {
        assert!(out.join(f).exists(), "{f} written");
    }
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,x,y,z,valid,"));
    assert!(
        trace.lines().count() > 2900,
        "one row per 100 Hz frame over 30 s"
    );
}

#[test]
fn bad_scenario_files_are_refused_with_file_key_and_reason() {
    let inst = Instance::new("scnbad");
    let base = "[scenario]\nname = \"bad\"\nduration_s = 5.0\n\
                [[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n";
    for (name, extra, want) in [
        (
            "unknown.toml",
            "[plant.camera]\nfocal_length = 2.0\n",
            vec!["unknown.toml", "focal_length", "unknown field"],
        ),
        (
            "rate.toml",
            "[plant.camera]\nrate_hz = -1.0\n",
            vec!["rate.toml", "plant.camera.rate_hz", "outside"],
        ),
        (
            "away.toml",
            "[plant.camera]\npitch_deg = 200.0\n",
            vec!["away.toml", "plant.object.home", "not in the camera's view"],
        ),
        (
            "daemon.toml",
            "[daemon.servo]\nrate_hz = -5.0\n",
            vec!["daemon.toml", "daemon.servo.rate_hz", "outside"],
        ),
    ] {
        let path = inst.write(name, &format!("{base}{extra}"));
        for cmd in [
            vec!["scenario", "check", path.to_str().unwrap()],
            vec![
                "scenario",
                "run",
                path.to_str().unwrap(),
                "--out",
                inst.dir.join("never").to_str().unwrap(),
            ],
        ] {
            let out = inst.ctl(&cmd);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{name}: {err}");
            for w in &want {
                assert!(err.contains(w), "{name}: `{w}` missing in: {err}");
            }
        }
        assert!(
            !inst.dir.join("never").exists(),
            "nothing started for {name}"
        );
    }
}

/// `scenario check` says what the daemon will make of a lagging arm: measured from the hand
/// state (a note), stated (nothing), or neither (a warning that names why).
#[test]
fn scenario_check_says_whether_an_arm_lag_is_stated_measured_or_neither() {
    let inst = Instance::new("scnlag");
    let base = "[scenario]\nname = \"lag\"\nduration_s = 5.0\n\
                [[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n\
                [plant.arm]\nvelocity_lag_ms = 50.0\n";
    for (name, extra, want) in [
        (
            "measured.toml",
            "",
            Some("the daemon measures it from the hand state"),
        ),
        (
            "stated.toml",
            "[daemon.generator]\narm_lag_ms = 50.0\n",
            None,
        ),
        (
            "no-hand-state.toml",
            "[plant.hand_state]\npublish = false\n",
            Some("warning: arm: 50 ms velocity lag, neither stated"),
        ),
        (
            "off.toml",
            "[daemon.generator]\nmeasure_arm_lag = false\n",
            Some("generator.measure_arm_lag is off"),
        ),
    ] {
        let path = inst.write(name, &format!("{base}{extra}"));
        let out = inst.ctl(&["scenario", "check", path.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{name}: {text}");
        match want {
            Some(w) => assert!(text.contains(w), "{name}: `{w}` missing in: {text}"),
            None => assert!(!text.contains("arm:"), "{name}: {text}"),
        }
    }
}

/// `scenario compare DIR --out OUT` writes its table into OUT/results.md and nothing into the
/// folder it runs in; `--table FILE` replaces only the generated section of FILE.
#[test]
fn compare_writes_the_table_into_out_unless_told_otherwise() {
    let inst = Instance::new("scncmp");
    let dir = inst.dir.join("scenarios");
    let cwd = inst.dir.join("cwd");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::create_dir_all(&cwd).unwrap();
    std::fs::write(
        dir.join("short.toml"),
        "[scenario]\nname = \"short\"\nduration_s = 4.0\n\
         [[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n",
    )
    .unwrap();
    let compare = |out: &Path, table: Option<&Path>| {
        let mut args = vec![
            "scenario".to_string(),
            "compare".into(),
            dir.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--controllers".into(),
            "network".into(),
        ];
        if let Some(t) = table {
            args.extend(["--table".into(), t.display().to_string()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = inst.ctl_in(&cwd, &args);
        assert!(
            run.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        );
    };

    let out = inst.dir.join("out");
    compare(&out, None);
    let table = std::fs::read_to_string(out.join("results.md")).expect("OUT/results.md");
    assert!(table.starts_with("# Results\n"), "{table}");
    // One row, linking the scenario and the plots relative to the table's folder.
    let row = table
        .lines()
        .find(|l| l.starts_with("| [short]("))
        .unwrap_or_else(|| panic!("no row for the scenario: {table}"));
    assert!(row.contains("(short/network/fig5.svg)"), "{row}");
    assert!(out.join("short/network/fig5.svg").exists());
    assert!(
        table.contains(&format!("--out {} --controllers network`", out.display())),
        "the regenerating command: {table}"
    );
    let left: Vec<_> = std::fs::read_dir(&cwd).unwrap().collect();
    assert!(left.is_empty(), "written into the working folder: {left:?}");

    // --table: the section is appended to a file without markers, then replaced in place.
    let mine = inst.dir.join("notes.md");
    std::fs::write(&mine, "# My notes\n\nkept\n").unwrap();
    let out2 = inst.dir.join("out2");
    compare(&out2, Some(&mine));
    let once = std::fs::read_to_string(&mine).unwrap();
    assert!(once.starts_with("# My notes\n\nkept\n"), "{once}");
    assert_eq!(once.matches("| [short](").count(), 1, "{once}");
    compare(&out2, Some(&mine));
    let twice = std::fs::read_to_string(&mine).unwrap();
    assert_eq!(twice, once, "lockstep: the same table, replaced in place");
    assert!(
        !out2.join("results.md").exists(),
        "--table given: no OUT/results.md"
    );
}

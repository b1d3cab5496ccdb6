//! The adaptive network (issue 13), with the real processes: on a mount and a stick the network
//! was not trained on, `network-adaptive` tracks where the plain network does not (lockstep,
//! against the calibrated controller too); in real time its correction shows in the status,
//! `handeyectl adapt save` writes a refined network that a plain-network `handeyed --weights`
//! then tracks the same plant with, and `handeyectl adapt reset` drops the correction.

use handeye_tests::{num, repo_root, Instance};
use std::time::Duration;

fn lockstep(inst: &Instance, file: &str, controller: &str) -> serde_json::Value {
    inst.scenario_lockstep(file, controller, controller)
}

fn rms(m: &serde_json::Value) -> f64 {
    m["metrics"]["rms_error"].as_f64().expect("rms_error")
}

/// Mount roll −20°, pitch 40° and a 0.15 m stick (trained: roll 30°, pitch 20°, 0.1 m), Fig.
/// 5(b)'s motion. Measured (lockstep, deterministic, session 11, on 442bd58's estimator): RMS network 1.57e-3,
/// network-adaptive 3.35e-5, calibrated 3.24e-5, all three with the loop's speed-up (the
/// adaptive network's second-difference identification does not drift with the object's
/// motion, so the loop is sped up for it too, docs/method.md §11; with the first-difference
/// model of sessions 7–10 it kept the configured gains, 5.61e-5).
#[test]
fn lockstep_unseen_mount_and_stick_adaptive_beats_the_network() {
    let inst = Instance::new("adapt-ls");
    let file = "scenarios/generalisation/both-roll-20-pitch40-stick0.15.toml";
    let net = lockstep(&inst, file, "network");
    let ad = lockstep(&inst, file, "network-adaptive");
    let cal = lockstep(&inst, file, "jacobian-oracle");
    let (n, a, c) = (rms(&net), rms(&ad), rms(&cal));
    assert!(a < 0.5 * n, "adaptive {a:e} against network {n:e}");
    assert!(a <= 1.5 * c, "adaptive {a:e} against calibrated {c:e}");
    assert_eq!(ad["metrics"]["stayed_in_view"], true, "{ad}");
    assert_eq!(ad["daemon"]["faults"], 0, "{ad}");
}

const PLANT: &str = "[camera]\nroll_deg = -20.0\npitch_deg = 40.0\n\
    [object]\nhome = [0.906035, 0.513030, 1.079769]\n\
    stick_direction = [-0.219846, 0.939693, -0.262003]\nstick_length = 0.15\n\
    initial_offset = [0.03, -0.02, 0.02]\n";

/// In real time: the correction learns (status), is saved as weights a plain network tracks
/// with, and is reset on request. The second-difference identification learns from the
/// approach's changes of velocity only: 5 updates in one run at load 7.8 (G learned,
/// ‖G − I‖_F = 1.83), hence at least 3 here.
#[test]
fn correction_shows_in_status_saves_and_resets() {
    let mut inst = Instance::new("adapt-rt");
    inst.start_daemon("[mapping]\ncontroller = \"network-adaptive\"\n", &[]);
    inst.start_plant(PLANT);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let out = inst.ctl(&["target", "0", "0", "0.1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = inst.wait_status(
        "converged with a correction",
        Duration::from_secs(90),
        |s| {
            s["mode"] == "track"
                && num(s, "error") < 1e-5
                && s["adaptation"]["updates"].as_u64().unwrap_or(0) >= 3
        },
    );
    let moved = s["adaptation"]["correction"].as_f64().unwrap();
    // G ≈ 1.5 · R: far from I.
    assert!(moved > 0.5, "correction {moved}: {s}");
    let shown = inst.ctl(&["adapt", "show"]);
    assert!(String::from_utf8_lossy(&shown.stdout).contains("|G - I|_F"));
    // Save the refined network; a wrong base network is refused.
    let saved = inst.dir.join("refined.json");
    let wrong = repo_root().join("config/weights/rough-16.json");
    let bad = inst.ctl(&[
        "adapt",
        "save",
        "--out",
        &saved.display().to_string(),
        "--weights",
        &wrong.display().to_string(),
    ]);
    assert!(!bad.status.success() && !saved.exists());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not the network the daemon runs"));
    let ok = inst.ctl(&["adapt", "save", "--out", &saved.display().to_string()]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    // Reset: back to the trained network.
    let r = inst.ctl(&["adapt", "reset"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    inst.wait_status("correction reset", Duration::from_secs(10), |s| {
        s["adaptation"]["updates"].as_u64() == Some(0)
            || num(&s["adaptation"], "correction") < 0.9 * moved
    });
    let refined = std::fs::read_to_string(&saved).unwrap();
    drop(inst);

    // A plain network from the refined weights tracks the same plant.
    let mut again = Instance::new("adapt-rt2");
    let saved = again.write("refined.json", &refined);
    again.start_daemon("", &["--weights", &saved.display().to_string()]);
    again.start_plant(PLANT);
    again.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let out = again.ctl(&["target", "0", "0", "0.1"]);
    assert!(out.status.success());
    let s = again.wait_status("refined network converged", Duration::from_secs(90), |s| {
        s["mode"] == "track" && num(s, "error") < 1e-5
    });
    assert!(s["adaptation"].is_null(), "a plain network: {s}");
    // And it refuses a reset: it does not adapt.
    let r = again.ctl(&["adapt", "reset"]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("does not adapt"));
}

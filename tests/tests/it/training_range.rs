//! Beyond the training range (issue 13): the weights file records the box of inputs the network
//! was trained on; the daemon says in status when it extrapolates, and a target whose depth lies
//! far outside that box is still reached (`mapping.extrapolation = "scale-depth"`,
//! `docs/method.md` §4).

use handeye_tests::{num, Instance};
use std::time::Duration;

/// The names in `status --json`'s `extrapolating` list.
fn extrapolating(s: &serde_json::Value) -> Vec<String> {
    s["extrapolating"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|v| v.as_str().unwrap_or_default().to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// Real time: a target at z = 0.05 (the builtin network was trained on z in 0.083–0.133, so
/// twice the deepest trained depth). While it tracks, status names `z` as extrapolated, and the
/// error still goes below 1e-5; a target inside the range clears the flag.
#[test]
fn a_target_deeper_than_trained_is_reached_and_status_says_so() {
    let mut inst = Instance::new("range-deep");
    inst.start_daemon("", &[]);
    inst.start_plant(
        "[arm]\nworkspace_min = [-4.0, -4.0, -4.0]\nworkspace_max = [4.0, 4.0, 4.0]\n",
    );
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let out = inst.ctl(&["target", "0", "0", "0.05"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    inst.wait_status(
        "z extrapolated while tracking",
        Duration::from_secs(30),
        |s| s["mode"] == "track" && extrapolating(s).iter().any(|n| n == "z"),
    );
    let s = inst.wait_status("deep target reached", Duration::from_secs(90), |s| {
        s["mode"] == "track" && num(s, "error") < 1e-5
    });
    assert!(
        extrapolating(&s).iter().any(|n| n == "z"),
        "still beyond the trained depth at the target: {s}"
    );
    let text = inst.ctl(&["status"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("extrapolating") && text.contains("z"),
        "the text status names it:\n{text}"
    );

    let out = inst.ctl(&["target", "0", "0", "0.1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = inst.wait_status("back inside the range", Duration::from_secs(90), |s| {
        s["mode"] == "track" && num(s, "error") < 1e-5
    });
    assert!(
        !extrapolating(&s)
            .iter()
            .any(|n| n == "x" || n == "y" || n == "z"),
        "at z = 0.1 the feature is inside the trained box: {s}"
    );
}

/// Lockstep, `scenarios/generalisation/depth-3x.toml`: a target at three times the trained depth.
/// The goal: reached within 2× the calibrated controller's settling time. Measured
/// (deterministic): network 10.58 s, calibrated 9.63 s, and the network settles exactly (no
/// limit cycle; with `extrapolation = "off"` it settles at 10.25 s but keeps chattering at
/// 0.24 m/s² RMS with a 1.2e-4 steady-state error).
#[test]
fn lockstep_three_times_the_trained_depth_within_twice_the_calibrated_settling_time() {
    let inst = Instance::new("range-3x");
    let file = "scenarios/generalisation/depth-3x.toml";
    let net = inst.scenario_lockstep(file, "network", "network");
    let cal = inst.scenario_lockstep(file, "jacobian-oracle", "calibrated");
    let t_net = num(&net["metrics"], "settling_time_s");
    let t_cal = num(&cal["metrics"], "settling_time_s");
    assert!(
        t_net <= 2.0 * t_cal,
        "network settles in {t_net} s, calibrated in {t_cal} s"
    );
    assert_eq!(net["metrics"]["stayed_in_view"], true);
    assert!(
        num(&net["metrics"], "steady_state_max") < 1e-6,
        "steady state {}",
        net["metrics"]["steady_state_max"]
    );
    assert!(
        num(&net["metrics"], "accel_rms_final") < 1e-3,
        "no limit cycle at the target: final accel RMS {}",
        net["metrics"]["accel_rms_final"]
    );
}

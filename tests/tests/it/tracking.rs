//! Tracking: the daemon and the plant as separate processes close the loop through the network
//! and drive the feature error below a stated bound.

use handeye_tests::{num, Instance};
use std::time::Duration;

/// The bound the default network reaches on these plants (measured well below it; see
/// docs/method.md). Normalised image units.
const BOUND: f64 = 1e-5;

fn track(inst: &mut Instance, plant: &str, daemon: &str) -> serde_json::Value {
    inst.start_daemon(daemon, &[]);
    inst.start_plant(plant);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let out = inst.ctl(&["target", "0", "0", "0.1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    inst.wait_status("error below bound", Duration::from_secs(90), |s| {
        s["mode"] == "track" && num(s, "error") < BOUND
    })
}

#[test]
fn converges_on_a_static_object() {
    let mut inst = Instance::new("static");
    track(
        &mut inst,
        "[object]\ninitial_offset = [0.04, -0.03, 0.03]\n",
        "",
    );
    // Still converged a while later: not a crossing but a settled error.
    std::thread::sleep(Duration::from_secs(1));
    let s = inst.status().expect("status");
    assert_eq!(s["mode"], "track");
    assert!(num(&s, "error") < BOUND, "error {}", s["error"]);
    assert_eq!(s["regime"], 3, "settled in the PI regime");
}

#[test]
fn converges_with_a_60_hz_camera_under_a_1_khz_loop() {
    let mut inst = Instance::new("cam60");
    track(
        &mut inst,
        "[camera]\nrate_hz = 60.0\n[object]\ninitial_offset = [-0.03, 0.02, -0.02]\n",
        "",
    );
    // In a reporting interval wholly after convergence, the loop ran about 1000 / 60 = 17
    // cycles per frame: the feature-age histogram takes one value per frame the loop uses,
    // the cycle count one per cycle (a loop that waited for frames, or a 1 kHz camera, would
    // give about one).
    let end = |r: &serde_json::Value, k: &str| r["last_interval"][k].as_u64().unwrap_or(0);
    let first = inst.wait_report("a first interval", Duration::from_secs(30), |r| {
        end(r, "end_time_ns") > 0
    });
    let converged_by = end(&first, "end_time_ns");
    let r = inst.wait_report(
        "an interval after convergence",
        Duration::from_secs(30),
        |r| end(r, "start_time_ns") >= converged_by,
    );
    let cycles = end(&r, "cycles");
    let frames = r["last_interval"]["histograms"]["feature_age"]["count"]
        .as_u64()
        .unwrap();
    assert!(
        frames > 0 && cycles >= 8 * frames,
        "{cycles} cycles on {frames} frames: {r}"
    );
    let s = inst.status().expect("status");
    assert!(num(&s, "error") < BOUND, "error {}", s["error"]);
}

#[test]
fn tracks_an_object_at_constant_velocity() {
    let mut inst = Instance::new("cv");
    track(
        &mut inst,
        "[object]\nmotion = \"constant-velocity\"\nvelocity = [0.01, -0.008, 0.005]\ninitial_offset = [0.02, 0.0, 0.0]\n",
        "",
    );
    std::thread::sleep(Duration::from_secs(2));
    let s = inst.status().expect("status");
    assert!(
        num(&s, "error") < BOUND,
        "error while the object moves: {}",
        s["error"]
    );
}

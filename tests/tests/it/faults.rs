//! Faults of the vertical slice: the plant's feature stream stops, the plant dies, the daemon
//! dies. Each ends with the arm at rest or tracking again, never moving on stale data.

use handeye_contract::process::Signal;
use handeye_tests::{num, Instance};
use std::time::Duration;

const MOVING: &str = "[object]\ninitial_offset = [0.1, -0.08, 0.06]\n";

#[test]
fn plant_killed_daemon_rests_reports_it_and_picks_up_a_new_plant() {
    let mut inst = Instance::new("plantkill");
    inst.start_daemon("", &[]);
    let plant = inst.start_plant(MOVING);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    inst.wait_status("tracking", Duration::from_secs(30), |s| {
        s["mode"] == "track"
    });
    inst.signal(plant, Signal::KILL);
    inst.wait_exit(plant, Duration::from_secs(5));
    let s = inst.wait_status("rest after plant loss", Duration::from_secs(10), |s| {
        s["mode"] == "rest"
    });
    assert_eq!(s["rest_reason"], "feature-stale");
    assert_eq!(s["plant_connected"], false);
    assert_eq!(s["last_accel"], serde_json::json!([0.0, 0.0, 0.0]));
    // A fresh plant (its frame counter restarts at 1) is picked up without restarting the daemon.
    inst.start_plant(MOVING);
    inst.wait_status("tracking the new plant", Duration::from_secs(60), |s| {
        s["plant_connected"] == true && s["mode"] == "track" && num(s, "error") < 1e-4
    });
}

#[test]
fn arm_comes_to_rest_when_the_feature_stream_stops() {
    let mut inst = Instance::new("camstop");
    inst.start_daemon("", &[]);
    inst.start_plant(
        "[camera]\nstop_after_s = 3.0\n[object]\ninitial_offset = [0.15, -0.1, 0.08]\n",
    );
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    let obs = inst.observer();
    // While approaching, the arm moves.
    let mut moving = false;
    for _ in 0..200 {
        let g = obs.newest(Duration::from_secs(5));
        if handeye_contract::vec3::norm(g.hand_vel) > 0.01 {
            moving = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(moving, "the arm never moved toward the target");
    let s = inst.wait_status(
        "rest after the camera stops",
        Duration::from_secs(20),
        |s| s["mode"] == "rest",
    );
    assert_eq!(s["rest_reason"], "feature-stale");
    // Ground truth keeps flowing from the plant: the hand decelerates to a standstill.
    let start = std::time::Instant::now();
    loop {
        let g = obs.newest(Duration::from_secs(5));
        if handeye_contract::vec3::norm(g.hand_vel) == 0.0 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: arm still moving {:?}",
            g.hand_vel
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn daemon_killed_plant_watchdog_brings_arm_to_rest() {
    let mut inst = Instance::new("daemonkill");
    let daemon = inst.start_daemon("", &[]);
    inst.start_plant("[object]\ninitial_offset = [0.15, -0.1, 0.08]\n");
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    let obs = inst.observer();
    let start = std::time::Instant::now();
    loop {
        let g = obs.newest(Duration::from_secs(5));
        if handeye_contract::vec3::norm(g.hand_vel) > 0.02 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: arm never moved"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    inst.signal(daemon, Signal::KILL);
    inst.wait_exit(daemon, Duration::from_secs(5));
    let start = std::time::Instant::now();
    loop {
        let g = obs.newest(Duration::from_secs(5));
        if g.resting == 1 && handeye_contract::vec3::norm(g.hand_vel) == 0.0 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: arm still moving {:?}",
            g.hand_vel
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn sigterm_brings_the_arm_to_rest_and_exits_zero() {
    let mut inst = Instance::new("sigterm");
    let daemon = inst.start_daemon("", &[]);
    inst.start_plant(MOVING);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    inst.wait_status("tracking", Duration::from_secs(30), |s| {
        s["mode"] == "track"
    });
    inst.signal(daemon, Signal::TERM);
    assert_eq!(
        inst.wait_exit(daemon, Duration::from_secs(10)),
        Some(0),
        "{}",
        inst.log(daemon)
    );
    let obs = inst.observer();
    let g = obs.newest(Duration::from_secs(5));
    // Rest was commanded before exit, or the watchdog took over; either way the plant rests.
    let start = std::time::Instant::now();
    let mut g = g;
    while g.resting != 1 {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "plant not resting after daemon exit"
        );
        std::thread::sleep(Duration::from_millis(10));
        g = obs.newest(Duration::from_secs(5));
    }
}

//! The hand's measured state (contract 6): `sim-plant` publishes `hand_state`, the daemon uses it
//! for the hand velocity and says so in its status; a plant that publishes none (the old
//! contract) is dead-reckoned as before; a plant that stops publishing mid-run makes the daemon
//! fall back to dead reckoning without a jump in its commands.

use handeye_contract::ipc::{self, hand_source, qos, service, Command, IoxService, Status};
use handeye_tests::{num, Instance};
use std::time::{Duration, Instant};

/// The bound of `tracking.rs`, normalised image units.
const BOUND: f64 = 1e-5;

fn track_static(inst: &mut Instance, plant: &str) -> serde_json::Value {
    inst.start_daemon("", &[]);
    inst.start_plant(&format!(
        "[object]\ninitial_offset = [0.04, -0.03, 0.03]\n{plant}"
    ));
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
fn with_hand_state_the_daemon_tracks_on_the_measured_velocity() {
    let mut inst = Instance::new("hand-measured");
    track_static(&mut inst, "");
    let s = inst.status().expect("status");
    let h = &s["hand"];
    assert_eq!(h["source"], "measured", "{s}");
    let age = h["state_age_us"].as_u64().expect("an age");
    // Published every physics step (1 ms), within the default freshness of 20 ms.
    assert!(age < 20_000, "hand state {age} us old");
    assert!(h["states"].as_u64().unwrap() > 1000, "{h}");
    let rejected: u64 = h["rejected_by_reason"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(rejected, 0, "{h}");
    assert!(num(&s, "error") < BOUND);
    // The text form says it too.
    let out = inst.ctl(&["status"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("hand velocity    measured, hand state"),
        "{text}"
    );
}

#[test]
fn without_hand_state_the_old_path_tracks_on_dead_reckoning() {
    let mut inst = Instance::new("hand-off");
    track_static(&mut inst, "[hand_state]\npublish = false\n");
    let s = inst.status().expect("status");
    let h = &s["hand"];
    assert_eq!(h["source"], "dead-reckoning", "{s}");
    assert!(h["state_age_us"].is_null(), "{h}");
    assert_eq!(h["states"], 0);
    assert_eq!(
        s["contract_version"],
        handeye_contract::ipc::CONTRACT_VERSION
    );
    std::thread::sleep(Duration::from_secs(1));
    let s = inst.status().expect("status");
    assert!(num(&s, "error") < BOUND, "error {}", s["error"]);
}

/// The daemon's commands and status snapshots, read over iceoryx2 on a thread of its own.
fn record(inst: &Instance, for_: Duration) -> (Vec<Command>, Vec<Status>) {
    let settings = ipc::IpcSettings {
        service_prefix: inst.prefix.clone(),
        iceoryx2_root: inst.iox_root.display().to_string(),
        ..Default::default()
    };
    let node = settings
        .node(&format!("it_hand_rec_{}", std::process::id()))
        .expect("node");
    let sub = |suffix| {
        ipc::open_stream::<Command>(&node, &settings, suffix, qos::LATEST_BUFFER)
            .expect("commands")
            .subscriber_builder()
            .buffer_size(qos::OBSERVER_BUFFER)
            .create()
            .expect("subscriber")
    };
    let commands: iceoryx2::port::subscriber::Subscriber<IoxService, Command, ()> =
        sub(service::COMMANDS);
    let status = ipc::open_stream::<Status>(&node, &settings, service::STATUS, qos::LATEST_BUFFER)
        .expect("status")
        .subscriber_builder()
        .buffer_size(qos::OBSERVER_BUFFER)
        .create()
        .expect("subscriber");
    let (mut cs, mut ss) = (Vec::new(), Vec::new());
    let start = Instant::now();
    while start.elapsed() < for_ {
        while let Ok(Some(c)) = commands.receive() {
            cs.push(*c);
        }
        while let Ok(Some(s)) = status.receive() {
            ss.push(*s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    (cs, ss)
}

#[test]
fn a_plant_that_stops_publishing_causes_a_fallback_without_a_command_jump() {
    let mut inst = Instance::new("hand-stop");
    // The object moves, so the hand does: V is not zero when the source changes.
    let plant = "[hand_state]\nstop_after_s = 14.0\n[object]\nmotion = \"constant-velocity\"\n\
                 velocity = [0.01, -0.008, 0.005]\n";
    inst.start_daemon("", &[]);
    inst.start_plant(plant);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let t0 = Instant::now();
    assert!(inst.ctl(&["target", "0", "0", "0.1"]).status.success());
    inst.wait_status(
        "converged on the measured velocity",
        Duration::from_secs(12),
        |s| s["mode"] == "track" && num(s, "error") < BOUND && s["hand"]["source"] == "measured",
    );
    assert!(
        t0.elapsed() < Duration::from_secs(11),
        "converged too late for the switch at 14 s of plant time"
    );
    let (cmds, status) = record(&inst, Duration::from_secs(17) - t0.elapsed());
    // The switch: the first snapshot on dead reckoning after one on the measurement.
    let switch = status
        .windows(2)
        .find(|w| {
            w[0].hand_source == hand_source::MEASURED
                && w[1].hand_source == hand_source::DEAD_RECKONING
        })
        .map(|w| w[1].time_ns)
        .unwrap_or_else(|| panic!("no fallback seen in {} snapshots", status.len()));
    let last = status.last().unwrap();
    assert_eq!(last.hand_source, hand_source::DEAD_RECKONING);
    assert_eq!(last.mode, 1, "still tracking after the fallback: {last:?}");
    assert!(
        last.error < BOUND * 10.0,
        "error {} after the fallback",
        last.error
    );
    // The largest change of the command from one cycle to the next, around the switch (the
    // hand state goes stale max_age after the last one, within one status period before the
    // snapshot) and in the two seconds before.
    let step = |lo: u64, hi: u64| {
        cmds.windows(2)
            .filter(|w| {
                w[1].seq == w[0].seq + 1 && w[1].send_time_ns >= lo && w[1].send_time_ns < hi
            })
            .map(|w| {
                let d: f64 = (0..3)
                    .map(|i| (w[1].accel[i] - w[0].accel[i]).powi(2))
                    .sum();
                d.sqrt()
            })
            .fold(0.0f64, f64::max)
    };
    const MS: u64 = 1_000_000;
    let around = step(switch - 100 * MS, switch + 100 * MS);
    let before = step(switch - 2_100 * MS, switch - 100 * MS);
    assert!(
        cmds.iter().any(|c| c.send_time_ns > switch + 100 * MS),
        "commands recorded past the switch"
    );
    eprintln!("largest command step: {around:e} m/s² around the switch, {before:e} before");
    assert!(
        around <= 2.0 * before + 1e-6,
        "a jump at the fallback: {around:e} m/s² per cycle, {before:e} before"
    );
}

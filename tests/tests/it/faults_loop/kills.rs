//! The plant, the daemon and a client SIGKILLed again and again (issue 5, items 1-3).

use super::*;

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
        // ... and, within a few seconds, what iceoryx2's cleanup cannot see (issue 15).
        match baseline {
            None => baseline = Some(rig.iox_files().len()),
            Some(b) => rig.wait_files_at_most(b, &format!("loop {i}"), Duration::from_secs(15)),
        }
        // A snapshot taken after `lost` (on a loaded machine the servo thread may be starved
        // of a status period, and the control thread then publishes the same snapshot again).
        let later = rig.wait(
            "status while the plant is gone",
            Duration::from_secs(5),
            |s| s.time_ns > lost.time_ns,
        );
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
        match baseline {
            None => baseline = Some(rig.iox_files().len()),
            Some(b) => rig.wait_files_at_most(b, &format!("loop {i}"), Duration::from_secs(15)),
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
                .is_some_and(|g| g.resting == 1 && handeye_contract::vec3::norm(g.hand_vel) == 0.0)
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
        let child = Command::new(&exe)
            .args([
                "--ignored",
                "--exact",
                "faults_loop::kills::helper_request_hammer",
                "--nocapture",
            ])
            .env("HANDEYE_IT_HAMMER", &spec)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("helper client");
        let mut child = process::Child::new("helper client", child);
        // Let it send hundreds of requests, then kill it wherever it is.
        std::thread::sleep(Duration::from_millis(300 + 70 * i as u64));
        // The helper loops until killed: had it exited (say, its test name not found), this
        // test would kill nothing.
        assert!(
            child.try_wait().expect("helper status").is_none(),
            "the helper client exited before it was killed"
        );
        child.kill().expect("kill and reap the helper");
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

//! Across hosts (issue 16): two iceoryx2 instances, each with its own root and prefix as two
//! hosts would have, joined by two `handeye-bridge` processes over Zenoh on the loopback
//! interface (explicit endpoints, no multicast scouting, a free port per test). The plant is on
//! instance 1, the daemon on instance 2; `handeyectl` on instance 1 steers and watches the daemon
//! on instance 2 through the bridges.

use handeye_contract::process::Signal;
use handeye_tests::{bin_dir, num, Instance, Pid};
use std::time::{Duration, Instant};

mod arms;
mod tls;

/// The bound of `tracking.rs`: the default network on the default plant.
const BOUND: f64 = 1e-5;

/// A TCP port free on loopback right now (the bridge binds it a moment later).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

struct Pair {
    plant_host: Instance,
    daemon_host: Instance,
    port: u16,
    key_prefix: String,
}

impl Pair {
    fn new(name: &str) -> Self {
        let plant_host = Instance::new(&format!("{name}-1"));
        let daemon_host = Instance::new(&format!("{name}-2"));
        let key_prefix = format!("handeye-it/{name}-{}-{}", std::process::id(), free_port());
        Self {
            plant_host,
            daemon_host,
            port: free_port(),
            key_prefix,
        }
    }

    /// The plant host's bridge: listens; the plant's streams out, the daemon's in, and the
    /// daemon's services offered to the local `handeyectl`.
    fn start_plant_bridge(&mut self) -> Pid {
        let cfg = format!(
            "[zenoh]\nkey_prefix = \"{}\"\nlisten = [\"tcp/127.0.0.1:{}\"]\n\
             [bridge]\nname = \"plant-host\"\n\
             export_streams = [\"features\", \"hand_state\", \"ground_truth\", \"plant_latency\"]\n\
             import_streams = [\"commands\", \"status\"]\n\
             import_services = [\"control\", \"report\"]\n\
             status_file = \"{}\"\nstatus_interval_ms = 200\n",
            self.key_prefix,
            self.port,
            self.plant_host.dir.join("bridge-status.json").display()
        );
        let p = self.plant_host.write("bridge.toml", &cfg);
        self.plant_host.start_program(
            "handeye-bridge",
            bin_dir().join("handeye-bridge"),
            &["--config".into(), p.display().to_string()],
        )
    }

    /// The daemon host's bridge: connects to the plant host's.
    fn start_daemon_bridge(&mut self) -> Pid {
        let cfg = format!(
            "[zenoh]\nkey_prefix = \"{}\"\nconnect = [\"tcp/127.0.0.1:{}\"]\n\
             [bridge]\nname = \"daemon-host\"\n\
             export_streams = [\"commands\", \"status\"]\n\
             import_streams = [\"features\", \"hand_state\", \"ground_truth\", \"plant_latency\"]\n\
             export_services = [\"control\", \"report\"]\n\
             status_file = \"{}\"\nstatus_interval_ms = 200\n",
            self.key_prefix,
            self.port,
            self.daemon_host.dir.join("bridge-status.json").display()
        );
        let p = self.daemon_host.write("bridge.toml", &cfg);
        self.daemon_host.start_program(
            "handeye-bridge",
            bin_dir().join("handeye-bridge"),
            &["--config".into(), p.display().to_string()],
        )
    }

    fn bridge_status(inst: &Instance) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(inst.dir.join("bridge-status.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// Starts a bridge on `inst` from `[zenoh]` and `[bridge]` keys (TOML lines), with its status
/// written to `<dir>/<file>-status.json` every 200 ms; the config is `<dir>/<file>.toml`.
fn start_bridge(inst: &mut Instance, file: &str, zenoh: &str, bridge: &str) -> Pid {
    let cfg = format!(
        "[zenoh]\n{zenoh}\n[bridge]\n{bridge}\nstatus_file = \"{}\"\nstatus_interval_ms = 200\n",
        inst.dir.join(format!("{file}-status.json")).display()
    );
    let p = inst.write(&format!("{file}.toml"), &cfg);
    inst.start_program(
        "handeye-bridge",
        bin_dir().join("handeye-bridge"),
        &["--config".into(), p.display().to_string()],
    )
}

/// The status file of a bridge started by [`start_bridge`].
fn status_of(inst: &Instance, file: &str) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(inst.dir.join(format!("{file}-status.json"))).ok()?;
    serde_json::from_str(&text).ok()
}

/// Waits until the bridge's clock is synced with its peer; returns its status.
fn wait_synced(inst: &Instance, file: &str, guard: Duration) -> serde_json::Value {
    let start = Instant::now();
    loop {
        if let Some(s) = status_of(inst, file) {
            if s["clock"]["synced"] == true {
                return s;
            }
        }
        assert!(
            start.elapsed() < guard,
            "hang guard: bridge {file} not synced within {guard:?}: {:?}; logs in {}",
            status_of(inst, file),
            inst.dir.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until the plant host's ground truth shows the arm stopped by its watchdog.
fn wait_arm_rests(inst: &Instance) {
    let obs = inst.observer();
    let start = Instant::now();
    loop {
        let g = obs.newest(Duration::from_secs(5));
        if g.resting == 1 && handeye_contract::vec3::norm(g.hand_vel) == 0.0 {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "hang guard: arm still moving {:?}; logs in {}",
            g.hand_vel,
            inst.dir.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn the_demo_converges_across_two_instances_and_survives_a_bridge_restart() {
    let mut p = Pair::new("bridge");
    assert_ne!(p.plant_host.prefix, p.daemon_host.prefix);
    assert_ne!(p.plant_host.iox_root, p.daemon_host.iox_root);
    p.daemon_host.start_daemon("", &[]);
    p.plant_host
        .start_plant("[object]\ninitial_offset = [0.04, -0.03, 0.03]\n");
    let plant_bridge = p.start_plant_bridge();
    let daemon_bridge = p.start_daemon_bridge();

    // handeyectl on instance 1 reads the status of the daemon on instance 2.
    p.plant_host.wait_status(
        "plant connected, seen from instance 1",
        Duration::from_secs(60),
        |s| s["plant_connected"] == true,
    );
    let out = p.plant_host.ctl(&["target", "0", "0", "0.1"]);
    assert!(
        out.status.success(),
        "target through the bridge: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = p
        .plant_host
        .wait_status("error below bound", Duration::from_secs(90), |s| {
            s["mode"] == "track" && num(s, "error") < BOUND
        });
    assert_eq!(s["target"], serde_json::json!([0.0, 0.0, 0.1]));
    // The same daemon, asked on its own instance.
    let direct = p.daemon_host.status().expect("status on instance 2");
    assert_eq!(direct["mode"], "track");
    assert_eq!(direct["target"], serde_json::json!([0.0, 0.0, 0.1]));
    // The report service crosses too (17 KB responses).
    let r = p
        .plant_host
        .report(&[])
        .expect("handeyectl report through the bridge");
    assert!(r["since_start"]["cycles"].as_u64().unwrap_or(0) > 0, "{r}");
    // The link's added latency is its own histogram (contract 9): every feature used crossed
    // the bridge, and its share is below the features' whole age.
    let h = &r["since_start"]["histograms"];
    let (link, age) = (&h["link"], &h["feature_age"]);
    assert!(link["count"].as_u64().unwrap() > 100, "{r}");
    assert!(
        link["count"].as_u64().unwrap() <= age["count"].as_u64().unwrap(),
        "link {link}, feature_age {age}"
    );
    assert!(
        link["p50"].as_u64().unwrap() > 0
            && link["p50"].as_u64().unwrap() < age["p50"].as_u64().unwrap(),
        "link {link}, feature_age {age}"
    );
    // The plant's end-to-end histogram crosses too (`plant_latency`): the daemon's report has
    // `e2e` from the plant on the other instance, in the plant's clock (capture to command
    // receipt; the command's capture stamp mapped there and back).
    let e2e = &h["e2e"];
    assert!(e2e["count"].as_u64().unwrap() > 100, "{r}");
    assert!(
        e2e["p50"].as_u64().unwrap() > link["p50"].as_u64().unwrap(),
        "e2e {e2e}, link {link}"
    );
    let out = p.plant_host.ctl(&["report"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.lines().any(|l| l.trim_start().starts_with("link "))
            && !text.contains("no feature crossed"),
        "{text}"
    );

    // Both bridges measured each other's clock: on one host the true offset is 0, and the
    // estimate's error is at most half the round trip of the exchange it comes from.
    for inst in [&p.plant_host, &p.daemon_host] {
        let b = Pair::bridge_status(inst).expect("bridge status file");
        assert_eq!(b["clock"]["synced"], true, "{b}");
        let off = b["clock"]["offset_ns"].as_i64().unwrap();
        let rtt = b["clock"]["rtt_ns"].as_u64().unwrap();
        assert!(
            off.unsigned_abs() <= rtt / 2 + 1,
            "offset {off} ns, rtt {rtt} ns"
        );
        for (reason, n) in b["dropped"].as_object().unwrap() {
            assert_eq!(n, 0, "{reason}: {b}");
        }
    }
    let b = Pair::bridge_status(&p.daemon_host).unwrap();
    assert!(
        b["flows"]["features"]["forwarded"].as_u64().unwrap() > 100,
        "{b}"
    );
    assert!(b["link_latency"]["count"].as_u64().unwrap() > 100, "{b}");

    // Kill the daemon host's bridge: the daemon rests on stale features, the plant's watchdog
    // stops the arm.
    p.daemon_host.signal(daemon_bridge, Signal::KILL);
    p.daemon_host
        .wait_exit(daemon_bridge, Duration::from_secs(5));
    let s = p
        .daemon_host
        .wait_status("rest without features", Duration::from_secs(10), |s| {
            s["mode"] == "rest"
        });
    assert_eq!(s["rest_reason"], "feature-stale");
    wait_arm_rests(&p.plant_host);
    assert!(
        p.plant_host.running(plant_bridge),
        "the other bridge stays up"
    );

    // It returns: the loop resumes and converges again, steered from instance 1.
    p.start_daemon_bridge();
    p.plant_host
        .wait_status("tracking again", Duration::from_secs(90), |s| {
            s["plant_connected"] == true && s["mode"] == "track" && num(s, "error") < 1e-4
        });
}

//! Latency of the bridge against raw Zenoh, for `bench/bridge.sh` (docs/performance.md, "The
//! bridge across hosts"). Two modes, each printing one JSON line of round-trip percentiles:
//!
//! - `zenoh PORT N`: a raw Zenoh ping-pong between two sessions of this process over TCP on
//!   loopback, with payloads of a `FeatureSample` envelope's size: what Zenoh itself costs.
//! - `bridged PREFIX_A ROOT_A PREFIX_B ROOT_B N`: a `FeatureSample` published on instance A's
//!   `features`, carried by two running bridges to instance B, answered there by a `Command`
//!   with the same `seq` on B's `commands`, carried back to A. Both ends in this process on one
//!   thread, busy-polling, as the raw ping-pong waits.
//!
//! One ping every 5 ms, so the two modes see the same, unloaded link.

use handeye_bridge::envelope::envelope_len;
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{self, qos, Command, FeatureSample, IpcSettings};
use std::time::Duration;
use zenoh::Wait;

fn percentiles(what: &str, mut rtt: Vec<u64>, lost: usize) {
    rtt.sort_unstable();
    let q = |p: f64| {
        if rtt.is_empty() {
            0.0
        } else {
            rtt[((rtt.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
        }
    };
    println!(
        "{}",
        serde_json::json!({
            "what": what, "round_trips": rtt.len(), "lost": lost,
            "p50_us": q(0.5), "p90_us": q(0.9), "p99_us": q(0.99), "max_us": q(1.0),
        })
    );
}

fn zcfg(listen: Option<String>, connect: Option<String>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    if let Some(l) = listen {
        c.insert_json5("listen/endpoints", &format!("[\"{l}\"]"))
            .unwrap();
    }
    if let Some(e) = connect {
        c.insert_json5("connect/endpoints", &format!("[\"{e}\"]"))
            .unwrap();
    }
    c
}

fn raw(port: u16, n: usize) {
    let ep = format!("tcp/127.0.0.1:{port}");
    let s1 = zenoh::open(zcfg(Some(ep.clone()), None)).wait().unwrap();
    let s2 = zenoh::open(zcfg(None, Some(ep))).wait().unwrap();
    let pong = s2
        .declare_publisher("bench/pong")
        .express(true)
        .wait()
        .unwrap();
    let _echo = s2
        .declare_subscriber("bench/ping")
        .callback(move |s| {
            let _ = pong.put(s.payload().to_bytes().into_owned()).wait();
        })
        .wait()
        .unwrap();
    let sub = s1.declare_subscriber("bench/pong").wait().unwrap();
    let ping = s1
        .declare_publisher("bench/ping")
        .express(true)
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let payload = vec![0u8; envelope_len::<FeatureSample>()];
    let (mut rtt, mut lost) = (Vec::with_capacity(n), 0);
    for _ in 0..n {
        let t0 = monotonic_ns();
        ping.put(payload.clone()).wait().unwrap();
        match sub.recv_timeout(Duration::from_secs(1)) {
            Ok(Some(_)) => rtt.push(monotonic_ns() - t0),
            _ => lost += 1,
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    percentiles("raw-zenoh", rtt, lost);
}

fn settings(prefix: &str, root: &str) -> IpcSettings {
    IpcSettings {
        service_prefix: prefix.into(),
        iceoryx2_root: root.into(),
        ..Default::default()
    }
}

fn bridged(a: IpcSettings, b: IpcSettings, n: usize) {
    let na = a.node("bench-ping").unwrap();
    let nb = b.node("bench-pong").unwrap();
    let feat_a = ipc::open_stream::<FeatureSample>(&na, &a, "features", qos::LATEST_BUFFER)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let cmd_a = ipc::open_stream::<Command>(&na, &a, "commands", qos::OBSERVER_BUFFER)
        .unwrap()
        .subscriber_builder()
        .buffer_size(qos::OBSERVER_BUFFER)
        .create()
        .unwrap();
    let feat_b = ipc::open_stream::<FeatureSample>(&nb, &b, "features", qos::OBSERVER_BUFFER)
        .unwrap()
        .subscriber_builder()
        .buffer_size(qos::OBSERVER_BUFFER)
        .create()
        .unwrap();
    let cmd_b = ipc::open_stream::<Command>(&nb, &b, "commands", qos::LATEST_BUFFER)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    // Let the bridges connect and measure their clocks.
    std::thread::sleep(Duration::from_secs(2));
    let (mut rtt, mut lost) = (Vec::with_capacity(n), 0);
    for i in 1..=n as u64 {
        let t0 = monotonic_ns();
        let _ = feat_a.send_copy(FeatureSample {
            seq: i,
            capture_time_ns: t0,
            feature: [0.0, 0.0, 0.1],
            valid: 1,
            link_latency_ns: 0,
        });
        let mut got = false;
        while monotonic_ns() < t0 + 1_000_000_000 {
            while let Ok(Some(f)) = feat_b.receive() {
                let _ = cmd_b.send_copy(Command {
                    seq: f.seq,
                    feature_seq: f.seq,
                    feature_capture_time_ns: f.capture_time_ns,
                    send_time_ns: monotonic_ns(),
                    ..Default::default()
                });
            }
            while let Ok(Some(c)) = cmd_a.receive() {
                got |= c.seq == i;
            }
            if got {
                break;
            }
            std::thread::yield_now();
        }
        if got {
            rtt.push(monotonic_ns() - t0);
        } else {
            lost += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    percentiles("bridged", rtt, lost);
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    match a.get(1).map(String::as_str) {
        Some("zenoh") => raw(a[2].parse().unwrap(), a[3].parse().unwrap()),
        Some("bridged") => bridged(
            settings(&a[2], &a[3]),
            settings(&a[4], &a[5]),
            a[6].parse().unwrap(),
        ),
        _ => {
            eprintln!(
                "usage: bridge_pingpong zenoh PORT N | bridged PREFIX_A ROOT_A PREFIX_B ROOT_B N"
            );
            std::process::exit(2);
        }
    }
}

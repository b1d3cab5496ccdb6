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
//!
//! For the evaluation of iceoryx2's own Zenoh tunnel (`bench/tunnel.sh`, docs/operations.md
//! §9.1), the `bridged` mode runs unchanged through two `iox2-link-tunnel-zenoh` processes (one
//! per instance; the tunnel mirrors a service by its name, so both instances use the same
//! prefix), with `PINGPONG_NOTIFY=1` notifying `frame_event` after each send (for a tunnel woken
//! by `--listener`), and two more modes:
//!
//! - `events PREFIX ROOT_A ROOT_B N`: an event ping-pong (a notification on A's `ping_event`,
//!   answered on B's `pong_event`), iceoryx2's default event QoS.
//! - `rr PREFIX ROOT_A ROOT_B`: a `control` server on A; whether the service appears on B, and
//!   whether a client on B gets an answer within 2 s. Also lists B's services.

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
    // For a tunnel woken by `--listener <prefix>frame_event`: notify after each send.
    let notify = std::env::var("PINGPONG_NOTIFY").is_ok_and(|v| v == "1");
    let ev = |node: &iceoryx2::prelude::Node<ipc::IoxService>, st: &IpcSettings| {
        notify.then(|| {
            ipc::open_frame_event(node, st)
                .unwrap()
                .notifier_builder()
                .create()
                .unwrap()
        })
    };
    let (ev_a, ev_b) = (ev(&na, &a), ev(&nb, &b));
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
        if let Some(e) = &ev_a {
            let _ = e.notify();
        }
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
                if let Some(e) = &ev_b {
                    let _ = e.notify();
                }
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

/// An event service with iceoryx2's default QoS (what a tunnel's mirror gets).
fn event_service(
    node: &iceoryx2::prelude::Node<ipc::IoxService>,
    st: &IpcSettings,
    suffix: &str,
) -> iceoryx2::service::port_factory::event::PortFactory<ipc::IoxService> {
    node.service_builder(&st.iox_service_name(suffix).unwrap())
        .event()
        .open_or_create()
        .unwrap()
}

fn events(a: IpcSettings, b: IpcSettings, n: usize) {
    use iceoryx2::prelude::EventId;
    let na = a.node("bench-ev-ping").unwrap();
    let nb = b.node("bench-ev-pong").unwrap();
    let ping = event_service(&na, &a, "ping_event")
        .notifier_builder()
        .create()
        .unwrap();
    let pong_l = event_service(&na, &a, "pong_event")
        .listener_builder()
        .create()
        .unwrap();
    let ping_l = event_service(&nb, &b, "ping_event")
        .listener_builder()
        .create()
        .unwrap();
    let pong = event_service(&nb, &b, "pong_event")
        .notifier_builder()
        .create()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let (mut rtt, mut lost) = (Vec::with_capacity(n), 0);
    for i in 1..=n {
        let id = EventId::new(i % 200 + 1);
        let t0 = monotonic_ns();
        let _ = ping.notify_with_custom_event_id(id);
        let mut got = false;
        while monotonic_ns() < t0 + 1_000_000_000 {
            let _ = ping_l.try_wait(|e| {
                let _ = pong.notify_with_custom_event_id(e.id);
            });
            let _ = pong_l.try_wait(|e| got |= e.id == id);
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
    percentiles("events", rtt, lost);
}

fn request_response(a: IpcSettings, b: IpcSettings) {
    use handeye_contract::ipc::Request;
    use iceoryx2::service::Service as _;
    let na = a.node("bench-rr-server").unwrap();
    let server = ipc::open_control(&na, &a)
        .unwrap()
        .server_builder()
        .create()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let nb = b.node("bench-rr-client").unwrap();
    let name = b.iox_service_name("control").unwrap();
    let on_b = nb
        .service_builder(&name)
        .request_response::<Request, ipc::Response>()
        .open()
        .map(|_| ())
        .map_err(|e| format!("{e:?}"));
    // A client on B (creating the service if the tunnel did not): answered within 2 s?
    let client = ipc::open_control(&nb, &b)
        .unwrap()
        .client_builder()
        .create()
        .unwrap();
    let pending = client.send_copy(Request::default()).unwrap();
    let t0 = monotonic_ns();
    let mut answered = false;
    while monotonic_ns() < t0 + 2_000_000_000 && !answered {
        while let Ok(Some(active)) = server.receive() {
            let _ = active.send_copy(ipc::Response::default());
        }
        answered = matches!(pending.receive(), Ok(Some(_)));
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut services = Vec::new();
    let cfg = b.iceoryx2_config().unwrap();
    let _ = ipc::IoxService::list(&cfg, |s| {
        let pattern = format!("{:?}", s.static_details.messaging_pattern());
        let pattern = pattern.split('(').next().unwrap_or_default().to_string();
        services.push(format!("{} ({pattern})", s.static_details.name()));
        iceoryx2::prelude::CallbackProgression::Continue
    });
    services.sort();
    println!(
        "{}",
        serde_json::json!({
            "what": "request-response", "control_on_b_before_client": on_b.is_ok(),
            "open_error": on_b.err(), "answered_within_2s": answered, "services_on_b": services,
        })
    );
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
        Some("events") => events(
            settings(&a[2], &a[3]),
            settings(&a[2], &a[4]),
            a[5].parse().unwrap(),
        ),
        Some("rr") => request_response(settings(&a[2], &a[3]), settings(&a[2], &a[4])),
        _ => {
            eprintln!(
                "usage: bridge_pingpong zenoh PORT N | bridged PREFIX_A ROOT_A PREFIX_B ROOT_B N \
                 | events PREFIX ROOT_A ROOT_B N | rr PREFIX ROOT_A ROOT_B"
            );
            std::process::exit(2);
        }
    }
}

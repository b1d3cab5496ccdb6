//! Benchmark reference (not part of the product): a raw iceoryx2 ping-pong of the wire
//! contract's payloads, the floor under the frame-mode end-to-end latency (`bench/frame_e2e.sh`).
//!
//! Two threads, each with its own iceoryx2 node on `ipc::Service` (the same shared-memory
//! transport as between two processes), on the contract's own services and QoS
//! (`handeye_contract::ipc::open_stream`, `open_frame_event`), so payload sizes and settings track
//! the contract:
//!
//! - **ping** (the plant's role): every `--interval-us` at an absolute CLOCK_MONOTONIC deadline
//!   it stamps a [`FeatureSample`] with the current time, publishes it, notifies the frame
//!   event, then busy-polls the command subscriber until the [`Command`] answering that sample
//!   arrives, and records now − capture time (the round trip).
//! - **pong** (the servo loop's role, with nothing computed): waits for the sample the way
//!   `handeyed` does in frame mode — `event`: `ppoll` on the frame-event listener's descriptor,
//!   drain its notifications, take the newest sample; `poll`: spin on the subscriber — and
//!   answers with a Command carrying the sample's seq and capture time.
//!
//! Pong runs pinned to `--cpu` at SCHED_FIFO `--priority` (0: SCHED_OTHER), with memory locked
//! and `/dev/cpu_dma_latency` held at 0, as the daemon's servo thread does; ping is pinned to `--ping-cpu` (-1: unpinned) at
//! `--ping-priority` (0, SCHED_OTHER, by default), as the plant is run. Prints one JSON line (ns).
//!
//!   cargo run --release -p handeyed --example iox_pingpong -- --mode event --samples 20000

use handeye_contract::clock::{monotonic_ns, poll_readable, sleep_until_ns};
use handeye_contract::ipc::{
    self, qos, service, validity, Command, CommandMode, FeatureSample, IpcSettings,
};
use handeye_contract::latency::new_histogram;
use iceoryx2::prelude::*;
use std::os::fd::BorrowedFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::Duration;

#[derive(Clone)]
struct Opts {
    mode_event: bool,
    samples: u64,
    warmup: u64,
    interval_ns: u64,
    cpu: i64,
    ping_cpu: i64,
    ping_priority: i32,
    priority: i32,
    lock: bool,
    settings: IpcSettings,
}

fn parse() -> Opts {
    let mut o = Opts {
        mode_event: true,
        samples: 20_000,
        warmup: 200,
        interval_ns: 1_000_000,
        cpu: 1,
        ping_cpu: 0,
        ping_priority: 0,
        priority: 80,
        lock: true,
        settings: IpcSettings {
            service_prefix: format!("pingpong-{}/", std::process::id()),
            ..IpcSettings::default()
        },
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    let val = |i: usize| -> &str {
        args.get(i + 1)
            .map(String::as_str)
            .unwrap_or_else(|| panic!("{} needs a value", args[i]))
    };
    while i < args.len() {
        match args[i].as_str() {
            "--mode" => {
                o.mode_event = match val(i) {
                    "event" => true,
                    "poll" => false,
                    m => panic!("--mode {m}: event or poll"),
                }
            }
            "--samples" => o.samples = val(i).parse().expect("--samples"),
            "--warmup" => o.warmup = val(i).parse().expect("--warmup"),
            "--interval-us" => {
                o.interval_ns = (val(i).parse::<f64>().expect("--interval-us") * 1e3) as u64
            }
            "--cpu" => o.cpu = val(i).parse().expect("--cpu"),
            "--ping-cpu" => o.ping_cpu = val(i).parse().expect("--ping-cpu"),
            "--priority" => o.priority = val(i).parse().expect("--priority"),
            "--ping-priority" => o.ping_priority = val(i).parse().expect("--ping-priority"),
            "--no-lock" => {
                o.lock = false;
                i += 1;
                continue;
            }
            "--iox-root" => o.settings.iceoryx2_root = val(i).to_string(),
            a => panic!("unknown argument {a}"),
        }
        i += 2;
    }
    o
}

fn pin(cpu: i64) {
    if cpu < 0 {
        return;
    }
    let mut set = rustix::thread::CpuSet::new();
    set.set(cpu as usize);
    if let Err(e) = rustix::thread::sched_setaffinity(None, &set) {
        eprintln!("iox_pingpong: warning: cannot pin to CPU {cpu}: {e}");
    }
}

fn fifo(priority: i32) {
    if priority <= 0 {
        return;
    }
    // libc: rustix has no wrapper of pthread_setschedparam (scheduling policies).
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: a valid sched_param for the calling thread.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r != 0 {
        eprintln!("iox_pingpong: warning: SCHED_FIFO {priority} refused (error {r})");
    }
}

/// The servo loop's role: answer every sample.
fn pong(o: Opts, ready: Arc<Barrier>, stop: Arc<AtomicBool>) {
    pin(o.cpu);
    fifo(o.priority);
    let node = o.settings.node("pingpong_pong").expect("pong node");
    let features = ipc::open_stream::<FeatureSample>(
        &node,
        &o.settings,
        service::FEATURES,
        qos::LATEST_BUFFER,
    )
    .expect("features");
    let commands =
        ipc::open_stream::<Command>(&node, &o.settings, service::COMMANDS, qos::LATEST_BUFFER)
            .expect("commands");
    let sub = features
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .expect("subscriber");
    let publisher = commands.publisher_builder().create().expect("publisher");
    let listener = if o.mode_event {
        Some(
            ipc::open_frame_event(&node, &o.settings)
                .expect("frame event")
                .listener_builder()
                .create()
                .expect("listener"),
        )
    } else {
        None
    };
    // SAFETY: the descriptor stays valid while the listener lives (to the end of this function,
    // which the borrow does not outlive).
    let fd = listener
        .as_ref()
        .map(|l| unsafe { BorrowedFd::borrow_raw(l.file_descriptor().native_handle()) });
    ready.wait();
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let sample = match (&listener, fd) {
            (Some(l), Some(fd)) => {
                let mut got = ipc::take_newest(&sub);
                while got.is_none() && !stop.load(Ordering::Relaxed) {
                    if poll_readable(fd, 10_000_000).expect("ppoll on the listener") {
                        let _ = l.try_wait(|_| {});
                    }
                    got = ipc::take_newest(&sub);
                }
                got
            }
            _ => loop {
                if let Some(f) = ipc::take_newest(&sub) {
                    break Some(f);
                }
                if stop.load(Ordering::Relaxed) {
                    break None;
                }
                std::hint::spin_loop();
            },
        };
        let Some(f) = sample else { continue };
        seq += 1;
        let cmd = Command {
            seq,
            feature_seq: f.seq,
            feature_capture_time_ns: f.capture_time_ns,
            send_time_ns: monotonic_ns(),
            mode: CommandMode::Track as u32,
            ..Default::default()
        };
        let _ = publisher.send_copy(cmd);
    }
}

fn main() {
    let o = parse();
    // Like handeyed (rt.cpu_dma_latency): keep the CPUs out of deep idle states while running.
    let _dma = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| {
            use std::io::Write;
            f.write_all(&0i32.to_ne_bytes()).map(|()| f)
        })
        .map_err(|e| eprintln!("iox_pingpong: warning: /dev/cpu_dma_latency not held: {e}"))
        .ok();
    if o.lock {
        use rustix::mm::MlockAllFlags;
        if let Err(e) = rustix::mm::mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE) {
            eprintln!("iox_pingpong: warning: mlockall failed ({e}); memory not locked");
        }
    }
    let ready = Arc::new(Barrier::new(2));
    let stop = Arc::new(AtomicBool::new(false));
    let pong_thread = {
        let (o, ready, stop) = (o.clone(), ready.clone(), stop.clone());
        std::thread::Builder::new()
            .name("pong".into())
            .spawn(move || pong(o, ready, stop))
            .expect("spawning pong")
    };
    // The plant's role, on this thread.
    pin(o.ping_cpu);
    fifo(o.ping_priority);
    let node = o.settings.node("pingpong_ping").expect("ping node");
    let features = ipc::open_stream::<FeatureSample>(
        &node,
        &o.settings,
        service::FEATURES,
        qos::LATEST_BUFFER,
    )
    .expect("features");
    let commands =
        ipc::open_stream::<Command>(&node, &o.settings, service::COMMANDS, qos::LATEST_BUFFER)
            .expect("commands");
    let publisher = features.publisher_builder().create().expect("publisher");
    let sub = commands
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .expect("subscriber");
    let notifier = ipc::open_frame_event(&node, &o.settings)
        .expect("frame event")
        .notifier_builder()
        .create()
        .expect("notifier");
    ready.wait();
    std::thread::sleep(Duration::from_millis(100));
    let mut hist = new_histogram();
    let mut lost = 0u64;
    let mut next = monotonic_ns() + o.interval_ns;
    for seq in 1..=(o.warmup + o.samples) {
        sleep_until_ns(next).expect("clock_nanosleep");
        next += o.interval_ns;
        let t0 = monotonic_ns();
        let f = FeatureSample {
            seq,
            capture_time_ns: t0,
            feature: [0.0, 0.0, 0.1],
            valid: validity::VALID,
            ..Default::default()
        };
        let _ = publisher.send_copy(f);
        if o.mode_event {
            let _ = notifier.notify();
        }
        // Busy-poll for the answer (the plant takes commands without waiting).
        let give_up = t0 + 1_000_000_000;
        let answered = loop {
            if let Ok(Some(c)) = sub.receive() {
                if c.feature_seq == seq {
                    break Some(monotonic_ns());
                }
                continue;
            }
            if monotonic_ns() > give_up {
                break None;
            }
            std::hint::spin_loop();
        };
        match answered {
            Some(t1) if seq > o.warmup => hist.saturating_record(t1 - t0),
            Some(_) => {}
            None => lost += 1,
        }
        let now = monotonic_ns();
        if next < now {
            next = now + o.interval_ns;
        }
    }
    stop.store(true, Ordering::Relaxed);
    pong_thread.join().expect("pong thread");
    let q = |x: f64| hist.value_at_quantile(x);
    println!(
        "{}",
        serde_json::json!({
            "what": "iox_pingpong round trip, FeatureSample out, Command back",
            "mode": if o.mode_event { "event" } else { "poll" },
            "feature_sample_bytes": std::mem::size_of::<FeatureSample>(),
            "command_bytes": std::mem::size_of::<Command>(),
            "pong_cpu": o.cpu,
            "pong_priority": o.priority,
            "ping_cpu": o.ping_cpu,
            "ping_priority": o.ping_priority,
            "interval_ns": o.interval_ns,
            "count": hist.len(),
            "lost": lost,
            "p50": q(0.5),
            "p90": q(0.9),
            "p99": q(0.99),
            "p99_9": q(0.999),
            "p99_99": q(0.9999),
            "max": hist.max(),
            "unit": "ns",
        })
    );
}

//! `handeyed`: the servo daemon. Glue only: parse arguments, load and validate the config and the
//! network, apply the process-wide real-time measures, start the servo, reporting and
//! supervisor threads, run the control thread, wait for SIGTERM.
//!
//! Exit codes: 0 clean shutdown, 1 runtime failure, 2 bad configuration or weights.

mod control;
mod notify;
mod report;
mod rt;
mod servo;

use anyhow::Context;
use clap::Parser;
use handeye_config::daemon::{DaemonConfig, WeightsSource};
use handeye_config::IpcOverrides;
use handeye_control::mapping::Mapping;
use std::path::PathBuf;
use std::process::ExitCode;

/// The default network, trained by `handeyectl collect` + `handeyectl train` on the default plant.
const BUILTIN_WEIGHTS: &str = include_str!("../../config/weights/default.json");

#[derive(Debug, Parser)]
#[command(
    name = "handeyed",
    version,
    about = "handeye uncalibrated visual-servo daemon"
)]
struct Args {
    /// Config file (TOML); embedded defaults when omitted.
    #[arg(long, env = "HANDEYED_CONFIG")]
    config: Option<PathBuf>,
    /// Service-name prefix (overrides ipc.service_prefix).
    #[arg(long, env = "HANDEYE_PREFIX")]
    prefix: Option<String>,
    /// iceoryx2 root directory (overrides ipc.iceoryx2_root).
    #[arg(long, env = "HANDEYE_IOX_ROOT")]
    iox_root: Option<String>,
    /// Weights file (overrides mapping.weights; "builtin" or "none" also accepted).
    #[arg(long)]
    weights: Option<String>,
    /// Validate the config and weights, print a summary, and exit.
    #[arg(long)]
    check: bool,
}

/// The configured controller (`mapping.controller`): the network, or a baseline (issue 3).
fn load_network(cfg: &DaemonConfig) -> anyhow::Result<Option<Mapping>> {
    Ok(handeye_config::daemon::load_mapping(cfg, BUILTIN_WEIGHTS)?)
}

fn main() -> ExitCode {
    let args = Args::parse();
    let ov = IpcOverrides {
        service_prefix: args.prefix.clone(),
        iceoryx2_root: args.iox_root.clone(),
    };
    let mut cfg = match DaemonConfig::load(args.config.as_deref(), &ov) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("handeyed: error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(w) = &args.weights {
        cfg.weights = match WeightsSource::parse(w) {
            Ok(w) => w,
            Err(why) => {
                eprintln!("handeyed: error: --weights: {why}");
                return ExitCode::from(2);
            }
        };
    }
    let net = match load_network(&cfg) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("handeyed: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    if args.check {
        println!(
            "config {} ok: {} Hz, prefix {:?}, controller {}",
            cfg.source,
            1e9 / cfg.period_ns as f64,
            cfg.ipc.service_prefix,
            net.as_ref()
                .map(|n| n.describe())
                .unwrap_or_else(|| "none".into())
        );
        match &cfg.camera {
            None => println!(
                "camera not stated (features.camera_rate_hz = 0): no check against a camera"
            ),
            Some(cam) => {
                let warnings = cfg.camera_warnings(cam);
                for w in &warnings {
                    println!("{w}");
                }
                if warnings.is_empty() {
                    println!(
                        "camera {} Hz, {} ms latency: this config can track it",
                        cam.rate_hz, cam.latency_ms
                    );
                }
            }
        }
        return ExitCode::SUCCESS;
    }
    // A stated camera this config cannot serve was refused while loading; say the rest once.
    if let Some(cam) = &cfg.camera {
        for w in cfg.camera_warnings(cam) {
            eprintln!("handeyed: {w}");
        }
    }
    match run(cfg, net) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("handeyed: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cfg: DaemonConfig, net: Option<Mapping>) -> anyhow::Result<()> {
    if let Some(m) = &net {
        eprintln!("handeyed: controller {}", m.describe());
    }
    handeye_contract::shutdown::install().context("installing signal handlers")?;
    let notifier = match notify::Notifier::from_env() {
        None => None,
        Some(Ok(n)) => Some(std::sync::Arc::new(n)),
        Some(Err(e)) => {
            rt::warn(&format!("NOTIFY_SOCKET: {e}; not notifying systemd"));
            None
        }
    };
    // Process-wide measures first, so that every thread's memory is locked; then keep this
    // thread (and the threads it spawns, which inherit its mask) off the servo CPU.
    let process_rt = rt::setup_process(&cfg.rt);
    if process_rt.heap_retained {
        eprintln!("handeyed: heap retained: freed memory is never returned to the kernel");
    }
    rt::keep_off_servo_cpu(&cfg.rt);
    let has_net = net.is_some();
    let links = handeyed::links::Links::new();
    let servo_side = links.servo_side();
    let heartbeat = links.heartbeat.clone();
    // The histograms are allocated here, before the loop.
    let (recorder, report_peer) = handeye_contract::latency::LoopRecorder::new(
        cfg.report.interval_ns,
        handeye_contract::clock::monotonic_ns(),
    );
    let report_ready = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let cfg_report = cfg.clone();
    let ready_flag = report_ready.clone();
    let reporter = std::thread::Builder::new()
        .name("report".into())
        .stack_size(rt::REPORT_STACK)
        .spawn(move || report::run(&cfg_report, report_peer, ready_flag))
        .context("spawning the reporting thread")?;
    let cfg_servo = cfg.clone();
    let flags = process_rt.flags;
    let servo = std::thread::Builder::new()
        .name("servo".into())
        .stack_size(rt::servo_stack_size(&cfg.rt))
        .spawn(move || {
            let stop = handeye_contract::shutdown::flag();
            servo::run(cfg_servo, net, servo_side, recorder, flags, stop)
        })
        .context("spawning the servo thread")?;
    let servo_finished = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let supervisor = match &notifier {
        Some(n) => {
            let n = n.clone();
            let wd = notify::watchdog_interval();
            let finished = servo_finished.clone();
            Some(
                std::thread::Builder::new()
                    .name("supervisor".into())
                    .stack_size(rt::SUPERVISOR_STACK)
                    .spawn(move || {
                        notify::supervise(&n, wd, &heartbeat, || {
                            handeye_contract::shutdown::requested()
                                || finished.load(std::sync::atomic::Ordering::SeqCst)
                        })
                    })
                    .context("spawning the supervisor thread")?,
            )
        }
        None => None,
    };
    let sd = control::Systemd {
        notifier,
        report_ready,
    };
    let control_result = control::run(&cfg, links, has_net, &sd);
    let servo_result = servo
        .join()
        .map_err(|_| anyhow::anyhow!("servo thread panicked"));
    servo_finished.store(true, std::sync::atomic::Ordering::SeqCst);
    let servo_result = servo_result?;
    let report_result = reporter
        .join()
        .map_err(|_| anyhow::anyhow!("reporting thread panicked"))?;
    if let Some(s) = supervisor {
        let _ = s.join();
    }
    servo_result.context("servo loop")?;
    control_result.context("control thread")?;
    report_result.context("reporting thread")?;
    drop(process_rt);
    eprintln!("handeyed: stopped");
    Ok(())
}

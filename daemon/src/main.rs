//! `handeyed`: the fixed-rate servo daemon. Glue only: parse arguments, load and validate the
//! config and the network, start the control thread and the servo thread, wait for SIGTERM.
//!
//! Exit codes: 0 clean shutdown, 1 runtime failure, 2 bad configuration or weights.

mod control;
mod servo;

use anyhow::Context;
use clap::Parser;
use handeye_core::config::daemon::{DaemonConfig, WeightsSource};
use handeye_core::config::IpcOverrides;
use handeye_core::network::Mlp;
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

fn load_network(cfg: &DaemonConfig) -> anyhow::Result<Option<Mlp>> {
    Ok(match &cfg.weights {
        WeightsSource::None => None,
        WeightsSource::Builtin => Some(Mlp::from_json(BUILTIN_WEIGHTS, "<builtin weights>")?),
        WeightsSource::File(p) => Some(Mlp::load(p)?),
    })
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
        cfg.weights = match w.as_str() {
            "builtin" => WeightsSource::Builtin,
            "none" => WeightsSource::None,
            "" => {
                eprintln!("handeyed: error: --weights: empty; use \"builtin\", \"none\" or a path");
                return ExitCode::from(2);
            }
            p => WeightsSource::File(p.into()),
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
            "config {} ok: {} Hz, prefix {:?}, network {}",
            cfg.source,
            1e9 / cfg.period_ns as f64,
            cfg.ipc.service_prefix,
            net.as_ref()
                .map(|n| format!("9-{}-3", n.hidden()))
                .unwrap_or_else(|| "none".into())
        );
        return ExitCode::SUCCESS;
    }
    match run(cfg, net) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("handeyed: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cfg: DaemonConfig, net: Option<Mlp>) -> anyhow::Result<()> {
    handeye_core::shutdown::install().context("installing signal handlers")?;
    let has_net = net.is_some();
    let links = control::Links::new();
    let servo_side = links.servo_side();
    let cfg_servo = cfg.clone();
    let servo = std::thread::Builder::new()
        .name("servo".into())
        .spawn(move || servo::run(cfg_servo, net, servo_side))
        .context("spawning the servo thread")?;
    let control_result = control::run(&cfg, links, has_net);
    let servo_result = servo
        .join()
        .map_err(|_| anyhow::anyhow!("servo thread panicked"))?;
    servo_result.context("servo loop")?;
    control_result.context("control thread")?;
    eprintln!("handeyed: stopped");
    Ok(())
}

//! `handeye-bridge`: argument parsing, signal handling and exit codes; the work is in the
//! `handeye_bridge` library (`net::run`).

use anyhow::{Context, Result};
use clap::Parser;
use handeye_bridge::config::BridgeConfig;
use handeye_config::{ConfigError, IpcOverrides};
use handeye_contract::shutdown;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Bridges chosen handeye iceoryx2 services of this host to Zenoh and back on another host.
#[derive(Debug, Parser)]
#[command(name = "handeye-bridge", version, about)]
struct Args {
    /// Configuration file (TOML; config/README.md, "handeye-bridge").
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Override `ipc.service_prefix`.
    #[arg(long, value_name = "PREFIX", env = "HANDEYE_PREFIX")]
    prefix: Option<String>,
    /// Override `ipc.iceoryx2_root`.
    #[arg(long = "iox-root", value_name = "DIR", env = "HANDEYE_IOX_ROOT")]
    iox_root: Option<String>,
    /// Print the validated configuration as commented TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// Ask the running bridge named in the config (or any bridge under its key prefix with
    /// `--all`) for its status over Zenoh, print it as JSON and exit.
    #[arg(long)]
    status: bool,
    /// With --status: every bridge under the key prefix.
    #[arg(long, requires = "status")]
    all: bool,
}

fn real_main(args: Args) -> Result<()> {
    let overrides = IpcOverrides {
        service_prefix: args.prefix,
        iceoryx2_root: args.iox_root,
    };
    let cfg = BridgeConfig::from_file(&args.config, &overrides)?;
    if args.print_config {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    if args.status {
        return print_status(&cfg, args.all);
    }
    shutdown::install().context("installing signal handlers")?;
    handeye_bridge::net::run(&cfg, shutdown::flag())
}

fn print_status(cfg: &BridgeConfig, all: bool) -> Result<()> {
    use zenoh::Wait;
    let mut zc = handeye_bridge::net::zenoh_config(cfg)?;
    // A short-lived peer of the bridge: it must not listen on the bridge's own endpoints, and
    // it connects where the bridge connects or, for a bridge that only listens, to the bridge
    // itself (a wildcard address becomes loopback).
    zc.insert_json5("listen/endpoints", "[]")
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    if cfg.zenoh.connect.is_empty() && !cfg.zenoh.listen.is_empty() {
        let to: Vec<String> = cfg
            .zenoh
            .listen
            .iter()
            .map(|e| e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]"))
            .collect();
        zc.insert_json5("connect/endpoints", &serde_json::to_string(&to)?)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let session = zenoh::open(zc)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the Zenoh session: {e}"))?;
    let name = if all { "*" } else { cfg.name.as_str() };
    let key = format!("{}/bridge/{name}/status", cfg.zenoh.key_prefix);
    let mut found = 0;
    for _ in 0..20 {
        let replies = session
            .get(key.as_str())
            // Every matching bridge answers (the default target asks only the best match).
            .target(zenoh::query::QueryTarget::All)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| anyhow::anyhow!("querying {key}: {e}"))?;
        while let Ok(r) = replies.recv() {
            if let Ok(s) = r.result() {
                println!("{}", String::from_utf8_lossy(&s.payload().to_bytes()));
                found += 1;
            }
        }
        if found > 0 {
            break;
        }
        // Just connected: routes may not be known yet.
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = session.close().wait();
    if found == 0 {
        anyhow::bail!("no bridge answered on {key}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match real_main(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("handeye-bridge: {e:#}");
            if e.downcast_ref::<ConfigError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

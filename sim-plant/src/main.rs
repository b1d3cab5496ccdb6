//! `sim-plant`: a simulated eye-in-hand plant for the handeye visual servo.
//!
//! It stands in for the paper's robot and camera (§2, §5): a translating arm with a camera
//! mounted at an attitude the controller does not know, watching a stick that moves in pure
//! translation. It publishes camera features and ground truth over iceoryx2 and obeys the
//! daemon's acceleration commands. This file only parses arguments, installs signal handlers
//! and maps errors to exit codes; the work is in the `sim_plant` library.

use anyhow::{Context, Result};
use clap::Parser;
use handeye_config::plant::PlantConfig;
use handeye_config::{ConfigError, IpcOverrides};
use handeye_contract::shutdown;
use sim_plant::run;
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulated eye-in-hand plant: a translating arm, a mounted camera and a moving stick.
#[derive(Debug, Parser)]
#[command(name = "sim-plant", version, about, allow_negative_numbers = true)]
struct Args {
    /// Configuration file (TOML); omitted = embedded defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override `ipc.service_prefix`.
    #[arg(long, value_name = "PREFIX", env = "HANDEYE_PREFIX", global = true)]
    prefix: Option<String>,
    /// Override `ipc.iceoryx2_root`.
    #[arg(
        long = "iox-root",
        value_name = "DIR",
        env = "HANDEYE_IOX_ROOT",
        global = true
    )]
    iox_root: Option<String>,
    /// Stop after this many seconds of wall-clock time (default: run until SIGTERM/SIGINT).
    #[arg(long, value_name = "SECONDS", value_parser = parse_duration)]
    duration: Option<f64>,
    /// Lockstep: advance one physics step only when the daemon's command for it has arrived
    /// (daemon with `servo.trigger = "lockstep"`), on a simulated clock, paced by a driver such
    /// as `handeyectl scenario run --lockstep` (see --free). `--duration` is then simulated time.
    #[arg(long)]
    lockstep: bool,
    /// Lockstep: ask for a command every N physics steps (physics rate / daemon rate).
    #[arg(long, value_name = "N", default_value_t = 1, requires = "lockstep")]
    lockstep_every: u64,
    /// Lockstep without a driver: every step is permitted, as fast as the daemon answers.
    #[arg(long, requires = "lockstep")]
    free: bool,
    /// Benchmarks only (bench/frame_e2e.sh): after publishing each frame, spin for the command
    /// answering it (at most one camera period) and print the publication -> command latency
    /// at exit. Holds the loop while it waits; never for a real run.
    #[arg(long, conflicts_with = "lockstep")]
    answer_probe: bool,
    /// Print the validated configuration (the defaults unless --config is given) as TOML and
    /// exit.
    #[arg(long)]
    print_config: bool,
    #[command(subcommand)]
    command: Option<Sub>,
}

/// Subcommands: without one, `sim-plant` simulates.
#[derive(Debug, clap::Subcommand)]
enum Sub {
    /// Replay a recording made by `handeyectl record` instead of simulating (docs/plant.md):
    /// publish its features at their original pace, time stamps shifted to now; or, with
    /// --lockstep, drive a lockstep daemon through the recorded session and check that it
    /// reproduces every recorded command exactly (exit 1 if any differs).
    Replay {
        /// The recording.
        file: PathBuf,
        /// Lockstep replay against a daemon with `servo.trigger = "lockstep"`.
        #[arg(long)]
        lockstep: bool,
    },
}

fn parse_duration(s: &str) -> Result<f64, String> {
    let d: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if d.is_finite() && d > 0.0 && d <= 1e9 {
        Ok(d)
    } else {
        Err(format!("{s} must be a positive number of seconds"))
    }
}

fn real_main(args: Args) -> Result<()> {
    let overrides = IpcOverrides {
        service_prefix: args.prefix,
        iceoryx2_root: args.iox_root,
    };
    let cfg = PlantConfig::from_file(args.config.as_deref(), &overrides)?;
    if args.print_config {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    shutdown::install().context("installing signal handlers")?;
    if let Some(Sub::Replay { file, lockstep }) = &args.command {
        return replay_main(&cfg, file, *lockstep);
    }
    let stats = if args.lockstep {
        let opts = sim_plant::lockstep::Options {
            every: args.lockstep_every,
            free: args.free,
            max_steps: args
                .duration
                .map(|d| (d * cfg.physics.rate_hz).round() as u64),
        };
        sim_plant::lockstep::run(&cfg, shutdown::flag(), opts)?
    } else {
        let probe = args
            .answer_probe
            .then(|| (1e9 / cfg.camera.rate_hz).round() as u64);
        run::run(
            &cfg,
            shutdown::flag(),
            args.duration.map(|d| (d * 1e9) as u64),
            probe,
        )?
    };
    eprintln!(
        "sim-plant: stopped after {} steps ({:.3} s simulated), {} frames, {} late steps caught up, \
         {} deadline misses, {} malformed commands, {} frames dropped{}",
        stats.steps,
        stats.steps as f64 * cfg.physics.dt(),
        stats.frames,
        stats.late_steps,
        stats.deadline_misses,
        stats.rejected_commands,
        stats.dropped_frames,
        if stats.lost_frames > 0 {
            format!(", {} frames lost by the camera model", stats.lost_frames)
        } else {
            String::new()
        }
    );
    if let Some(p) = stats.answer_probe {
        eprintln!("sim-plant: {}", p.line());
    }
    Ok(())
}

/// `sim-plant replay`: prints the outcome on stdout; a lockstep difference is an error (exit 1).
fn replay_main(cfg: &PlantConfig, file: &std::path::Path, lockstep: bool) -> Result<()> {
    use sim_plant::replay;
    if lockstep {
        let o = replay::run_lockstep(&cfg.ipc, file, shutdown::flag())?;
        println!("{}", o.line());
        if o.identical != o.replayed {
            anyhow::bail!(
                "{} of {} replayed commands differ from the recording",
                o.replayed - o.identical,
                o.replayed
            );
        }
    } else {
        let o = replay::run_realtime(&cfg.ipc, file, shutdown::flag())?;
        println!(
            "replayed {} features and {} ground-truth samples over {:.3} s",
            o.features,
            o.ground_truth,
            o.span_ns as f64 * 1e-9
        );
    }
    Ok(())
}

/// The error and its causes joined with ": ", skipping a cause whose text the message already
/// contains (some errors repeat their source in their own message).
fn chain_message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

fn main() -> ExitCode {
    let args = Args::parse();
    match real_main(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-plant: error: {}", chain_message(&e));
            if e.chain().any(|c| c.is::<ConfigError>()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

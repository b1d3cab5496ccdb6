//! `handeyectl`: the client CLI of handeye. Sets the target, reads status, collects samples,
//! trains the network, and runs the demo. Glue only; exit codes: 0 ok, 1 failure or rejected
//! request, 2 usage error (clap).

mod adapt_cmd;
mod collect_cmd;
mod conn;
mod demo;
mod log_cmd;
mod metrics;
mod noise_cmd;
mod plot;
mod procs;
mod record_cmd;
mod report_cmd;
mod samples_cmd;
mod scenario;
mod status_cmd;
mod train_cmd;

use anyhow::bail;
use clap::{Parser, Subcommand};
use conn::{result_message, Conn, ConnArgs};
use handeye_contract::ipc::{result, Request, RequestKind};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "handeyectl",
    version,
    about = "client for the handeye visual-servo daemon"
)]
struct Cli {
    #[command(flatten)]
    conn: ConnArgs,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Set the desired feature s* = [x, y, z] (normalised image units) and track it.
    Target {
        /// x*.
        #[arg(allow_hyphen_values = true)]
        x: f64,
        /// y*.
        #[arg(allow_hyphen_values = true)]
        y: f64,
        /// z*.
        #[arg(allow_hyphen_values = true)]
        z: f64,
    },
    /// Print the daemon's status.
    Status {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Clear the target and bring the arm to rest.
    Stop,
    /// Move the arm randomly through the training space and record samples to CSV (and the
    /// run's raw stream beside it, OUT.raw).
    Collect(collect_cmd::CollectArgs),
    /// Work on sample files: `relabel` recomputes the labels from a raw recording.
    #[command(subcommand)]
    Samples(samples_cmd::SamplesCmd),
    /// Measure a camera on a static scene: feature noise per axis, frame interval and jitter,
    /// lost frames, and the estimator settings they suggest.
    Noise(noise_cmd::NoiseArgs),
    /// Train the network offline on a sample file.
    Train(train_cmd::TrainArgs),
    /// Run the Fig. 5(a) demo: start sim-plant and handeyed, track, summarise.
    Demo(demo::DemoArgs),
    /// Run scenario files (docs/scenarios.md) and compare controllers.
    #[command(subcommand)]
    Scenario(scenario::ScenarioCmd),
    /// Latency report: percentiles of every histogram, an HdrHistogram log, a plot, or a reset.
    Report(report_cmd::ReportArgs),
    /// Record the features, commands, status (and ground truth, lockstep ticks) streams to a
    /// recording log file.
    Record(record_cmd::RecordArgs),
    /// Summarise or plot a recording made by `record`.
    #[command(subcommand)]
    Log(log_cmd::LogCmd),
    /// The `network-adaptive` mapping's online correction: show, reset, or save the refined
    /// network as a weights file.
    #[command(subcommand)]
    Adapt(adapt_cmd::AdaptCmd),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match &cli.cmd {
        Cmd::Target { x, y, z } => {
            let t = [*x, *y, *z];
            if t.iter().any(|v| !v.is_finite()) {
                bail!("target rejected: every component must be finite, got {t:?}");
            }
            let conn = Conn::open(&cli.conn)?;
            let r = conn.request(Request {
                kind: RequestKind::SetTarget as u32,
                target: t,
                ..Default::default()
            })?;
            if r.result != result::OK {
                bail!("{} (target {t:?})", result_message(r.result));
            }
            println!("target set to [{}, {}, {}]", t[0], t[1], t[2]);
        }
        Cmd::Status { json } => {
            let conn = Conn::open(&cli.conn)?;
            let r = conn.request(Request::default())?;
            if *json {
                println!("{}", status_cmd::to_json(&r.status));
            } else {
                print!("{}", status_cmd::to_text(&r.status));
            }
        }
        Cmd::Stop => {
            let conn = Conn::open(&cli.conn)?;
            let r = conn.request(Request {
                kind: RequestKind::Stop as u32,
                ..Default::default()
            })?;
            if r.result != result::OK {
                bail!("{}", result_message(r.result));
            }
            println!("stopped: the arm is being brought to rest");
        }
        Cmd::Collect(a) => collect_cmd::run(&cli.conn, a)?,
        Cmd::Samples(c) => samples_cmd::run(c)?,
        Cmd::Noise(a) => noise_cmd::run(&cli.conn, a)?,
        Cmd::Train(a) => train_cmd::run(a)?,
        Cmd::Demo(a) => return demo::run(&cli.conn, a),
        Cmd::Scenario(c) => scenario::run(&cli.conn, c)?,
        Cmd::Report(a) => report_cmd::run(&cli.conn, a)?,
        Cmd::Record(a) => record_cmd::run(&cli.conn, a)?,
        Cmd::Log(c) => log_cmd::run(c)?,
        Cmd::Adapt(c) => adapt_cmd::run(&cli.conn, c)?,
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("handeyectl: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

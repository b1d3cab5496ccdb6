//! `handeyectl collect`: asks the daemon to explore and streams the samples into a CSV file.
//!
//! The file is created with its header before the first sample and each row is appended with one
//! `write`, so an interrupted run (Ctrl-C, SIGTERM, SIGKILL) leaves the header plus whole rows.
//! On Ctrl-C or SIGTERM the client also tells the daemon to stop, which brings the arm to rest.

use crate::conn::{result_message, Conn, ConnArgs};
use anyhow::{anyhow, bail, Context};
use handeye_contract::ipc::{self, qos, result, Request, RequestKind};
use handeye_train::samples::SampleWriter;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// Number of samples.
    #[arg(long)]
    pub samples: u64,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Exploration seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Give up when no sample arrives for this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub stall_timeout_s: f64,
}

/// Runs the command.
pub fn run(conn_args: &ConnArgs, args: &CollectArgs) -> anyhow::Result<()> {
    if args.samples == 0 {
        bail!("--samples must be at least 1");
    }
    handeye_contract::shutdown::install().context("installing signal handlers")?;
    let conn = Conn::open(conn_args)?;
    let svc = ipc::open_sample_stream(&conn.node, &conn.settings)?;
    let sub = svc
        .subscriber_builder()
        .buffer_size(qos::SAMPLE_BUFFER)
        .create()
        .context("sample subscriber")?;
    let mut writer = SampleWriter::create(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let resp = conn.request(Request {
        kind: RequestKind::Collect as u32,
        count: args.samples,
        seed: args.seed,
        ..Default::default()
    })?;
    if resp.result != result::OK {
        bail!("{}", result_message(resp.result));
    }
    let start = Instant::now();
    let mut last_sample = Instant::now();
    let mut last_report = Instant::now();
    let stop = |why: &str| -> anyhow::Error {
        let _ = conn.request(Request {
            kind: RequestKind::Stop as u32,
            ..Default::default()
        });
        anyhow!("{why}")
    };
    while (writer.rows() as u64) < args.samples {
        let mut got = false;
        while let Ok(Some(s)) = sub.receive() {
            writer
                .append(&s)
                .with_context(|| format!("writing {}", args.out.display()))?;
            got = true;
            if writer.rows() as u64 >= args.samples {
                break;
            }
        }
        if got {
            last_sample = Instant::now();
        }
        if handeye_contract::shutdown::requested() {
            let _ = writer.sync();
            return Err(stop(&format!(
                "interrupted: {} complete rows kept in {}",
                writer.rows(),
                args.out.display()
            )));
        }
        if last_sample.elapsed().as_secs_f64() > args.stall_timeout_s {
            let _ = writer.sync();
            let st = conn.request(Request::default()).ok();
            let why = st
                .map(|r| handeye_contract::ipc::rest_reason::name(r.status.rest_reason))
                .unwrap_or("daemon not answering");
            return Err(stop(&format!(
                "no sample for {:.1} s (daemon reports: {why}); {} complete rows kept in {}",
                args.stall_timeout_s,
                writer.rows(),
                args.out.display()
            )));
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            eprintln!(
                "collect: {}/{} samples, {:.0} s",
                writer.rows(),
                args.samples,
                start.elapsed().as_secs_f64()
            );
            last_report = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    writer.sync()?;
    println!(
        "collected {} samples in {:.1} s into {}",
        writer.rows(),
        start.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

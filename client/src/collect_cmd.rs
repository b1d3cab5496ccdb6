//! `handeyectl collect`: asks the daemon to explore, records the raw stream of the run, and
//! writes the training samples.
//!
//! Two files: `--out F`, the sample CSV, and `F.raw` (or `--raw`), a recording log (the format
//! of `handeyectl record`, `docs/ipc.md`) of the run's `features`, `commands` and
//! `ground_truth` streams, so that the labels can be recomputed without collecting again
//! (`handeyectl samples relabel F.raw --out G`).
//!
//! Labels (`--labels`, docs/method.md "Training labels"): `smoothed` (the default) labels the
//! daemon's sample instants offline, from the whole recorded run, with the smoother of
//! `handeye_train::relabel`; the daemon is asked for a few more samples than `--samples` so that
//! the instants within a window of the run's start and end, which get no label, are made up
//! for, and the first `--samples` labelled ones are written once the run is over (or
//! interrupted). `causal` writes the daemon's own samples (frame differences) as they arrive.
//!
//! The CSV is created with its header before the first sample. In causal mode each row is
//! appended with one `write`, so an interrupted run (Ctrl-C, SIGTERM, SIGKILL) leaves the header
//! plus whole rows. On Ctrl-C or SIGTERM the client also tells the daemon to stop, which brings
//! the arm to rest; in smoothed mode it then labels what was recorded (none of a run shorter
//! than twice the window) and writes those rows. A SIGKILLed smoothed run leaves the header
//! only, and the raw recording, whose whole records read back (`samples relabel`).

use crate::conn::{result_message, Conn, ConnArgs};
use crate::record_cmd::subscriber;
use crate::samples_cmd::{self, SmootherArgs};
use anyhow::{anyhow, bail, Context};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, qos, result, service, Command, FeatureSample, GroundTruth, Request, RequestKind,
};
use handeye_contract::reclog::{self, Header, Item, LogWriter, Record};
use handeye_train::relabel::{self, RawCommand, RawFrame};
use handeye_train::samples::SampleWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How the samples are labelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Labels {
    /// Offline, from the whole recorded run, by a local polynomial fit that looks ahead.
    Smoothed,
    /// The daemon's own causal frame differences, as they arrive.
    Causal,
}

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
    /// How the labels (V, ΔV, ΔT_h) are computed.
    #[arg(long, value_enum, default_value_t = Labels::Smoothed)]
    pub labels: Labels,
    /// The raw recording of the run [default: OUT.raw].
    #[arg(long)]
    pub raw: Option<PathBuf>,
    /// The smoother (with `--labels smoothed`).
    #[command(flatten)]
    pub smoother: SmootherArgs,
}

/// Extra daemon samples asked for in smoothed mode: the instants within one half window of the
/// run's start and end get no label; at most one per 5 ms there, plus 5 % for windows lost to
/// gaps in the run (a client held up for longer than its 64-sample command buffer loses
/// commands, and the instants within a half window of them).
fn margin(samples: u64, half_window_s: f64) -> u64 {
    2 * (half_window_s / 0.005).ceil() as u64 + samples.div_ceil(20)
}

/// The path of the raw recording: `--raw`, or OUT with `.raw` appended.
pub fn raw_path(out: &Path, raw: Option<&Path>) -> PathBuf {
    raw.map(Path::to_path_buf).unwrap_or_else(|| {
        let mut s = out.as_os_str().to_owned();
        s.push(".raw");
        PathBuf::from(s)
    })
}

/// What the recording side of a run holds.
struct Raw {
    out: reclog::RecordSender,
    frames: Vec<RawFrame>,
    commands: Vec<RawCommand>,
    counts: [u64; 3],
}

impl Raw {
    fn take(&mut self, item: Item) -> anyhow::Result<()> {
        match &item {
            Item::Features(f) => {
                self.frames.push(samples_cmd::raw_frame(f));
                self.counts[0] += 1;
            }
            Item::Command(c) => {
                self.commands.push(samples_cmd::raw_command(c));
                self.counts[1] += 1;
            }
            Item::GroundTruth(_) => self.counts[2] += 1,
            _ => {}
        }
        let rec = Record {
            recv_time_ns: monotonic_ns(),
            item,
        };
        if !self.out.offer(rec) {
            bail!("the recording writer stopped");
        }
        Ok(())
    }
}

type Sub<T> = iceoryx2::port::subscriber::Subscriber<ipc::IoxService, T, ()>;

/// The raw streams' subscribers.
struct RawSubs {
    features: Sub<FeatureSample>,
    commands: Sub<Command>,
    truth: Sub<GroundTruth>,
}

impl RawSubs {
    /// Takes in everything queued.
    fn drain(&self, raw: &mut Raw) -> anyhow::Result<()> {
        // Bounded per call so that one stream cannot starve the others.
        for _ in 0..4 * qos::OBSERVER_BUFFER {
            match self.commands.receive() {
                Ok(Some(c)) => raw.take(Item::Command(*c))?,
                Ok(None) => break,
                Err(e) => return Err(anyhow::Error::new(e).context("receiving commands failed")),
            }
        }
        for _ in 0..4 * qos::OBSERVER_BUFFER {
            match self.features.receive() {
                Ok(Some(f)) => raw.take(Item::Features(*f))?,
                Ok(None) => break,
                Err(e) => return Err(anyhow::Error::new(e).context("receiving features failed")),
            }
        }
        for _ in 0..4 * qos::OBSERVER_BUFFER {
            match self.truth.receive() {
                Ok(Some(g)) => raw.take(Item::GroundTruth(*g))?,
                Ok(None) => break,
                Err(e) => {
                    return Err(anyhow::Error::new(e).context("receiving ground truth failed"))
                }
            }
        }
        Ok(())
    }
}

/// Runs the command.
pub fn run(conn_args: &ConnArgs, args: &CollectArgs) -> anyhow::Result<()> {
    if args.samples == 0 {
        bail!("--samples must be at least 1");
    }
    let params = args.smoother.params()?;
    let smoothed = args.labels == Labels::Smoothed;
    let raw_file = raw_path(&args.out, args.raw.as_deref());
    if raw_file == args.out {
        bail!("--raw must differ from --out");
    }
    handeye_contract::shutdown::install().context("installing signal handlers")?;
    let conn = Conn::open(conn_args)?;
    let svc = ipc::open_sample_stream(&conn.node, &conn.settings)?;
    let sub = svc
        .subscriber_builder()
        .buffer_size(qos::SAMPLE_BUFFER)
        .create()
        .context("sample subscriber")?;
    let subs = RawSubs {
        features: subscriber(&conn.node, &conn.settings, service::FEATURES)?,
        commands: subscriber(&conn.node, &conn.settings, service::COMMANDS)?,
        truth: subscriber(&conn.node, &conn.settings, service::GROUND_TRUTH)?,
    };
    let writer = LogWriter::create(
        &raw_file,
        &Header::new(&conn.settings.service_prefix, monotonic_ns()),
    )?;
    let mut raw = Raw {
        out: reclog::spawn_writer(
            writer,
            crate::record_cmd::QUEUE,
            crate::record_cmd::FLUSH_EVERY,
        )
        .context("starting the recording writer")?,
        frames: Vec::new(),
        commands: Vec::new(),
        counts: [0; 3],
    };
    // Causal: rows stream into the file as they arrive. Smoothed: the file is written at the end
    // (created with its header now, so that a killed run never leaves an older file's rows).
    let created = SampleWriter::create(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut writer = if smoothed { None } else { Some(created) };
    let mut requested = if smoothed {
        args.samples + margin(args.samples, params.half_window_s)
    } else {
        args.samples
    };
    let mut resp = conn.request(Request {
        kind: RequestKind::Collect as u32,
        count: requested,
        seed: args.seed,
        ..Default::default()
    })?;
    if resp.result == result::BAD_COUNT && requested > args.samples {
        eprintln!(
            "collect: the daemon refused {requested} samples (its collect.max_samples); asking for \
             {} (the smoothed file will be a few rows short)",
            args.samples
        );
        requested = args.samples;
        resp = conn.request(Request {
            kind: RequestKind::Collect as u32,
            count: requested,
            seed: args.seed,
            ..Default::default()
        })?;
    }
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
    // The daemon's sample instants (smoothed mode labels these).
    let mut instants: Vec<u64> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    while (instants.len() as u64) < requested {
        subs.drain(&mut raw)?;
        let mut got = false;
        while let Ok(Some(s)) = sub.receive() {
            instants.push(s.time_ns);
            if let Some(w) = writer.as_mut() {
                w.append(&s)
                    .with_context(|| format!("writing {}", args.out.display()))?;
            }
            got = true;
            if instants.len() as u64 >= requested {
                break;
            }
        }
        if got {
            last_sample = Instant::now();
        }
        if handeye_contract::shutdown::requested() {
            failure = Some(stop(&format!(
                "interrupted after {} of {requested} daemon samples",
                instants.len()
            )));
            break;
        }
        if last_sample.elapsed().as_secs_f64() > args.stall_timeout_s {
            let st = conn.request(Request::default()).ok();
            let why = st
                .map(|r| handeye_contract::ipc::rest_reason::name(r.status.rest_reason))
                .unwrap_or("daemon not answering");
            failure = Some(stop(&format!(
                "no sample for {:.1} s (daemon reports: {why}) after {} of {requested} daemon samples",
                args.stall_timeout_s,
                instants.len()
            )));
            break;
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            // The daemon ends a run by itself when the features show that dead reckoning
            // drifts (rest reason `drift`, docs/method.md "Drift without hand state"): end here
            // too, at once, with the reason, instead of waiting for the stall timeout.
            if last_sample.elapsed() >= Duration::from_millis(500) {
                if let Ok(r) = conn.request(Request::default()) {
                    if r.status.rest_reason == handeye_contract::ipc::rest_reason::DRIFT {
                        failure = Some(anyhow!(
                            "the daemon stopped the collect run after {} of {requested} samples: \
                             without a hand state, the features show that its dead reckoning \
                             drifts ({:.1} mm/s, above hand_state.drift_limit); publish the \
                             hand state, or see docs/plant.md on following the commands",
                            instants.len(),
                            r.status.feature_drift * 1e3
                        ));
                        break;
                    }
                }
            }
            eprintln!(
                "collect: {}/{} samples, {:.0} s",
                instants.len(),
                requested,
                start.elapsed().as_secs_f64()
            );
            last_report = Instant::now();
        }
        std::thread::sleep(crate::record_cmd::POLL_EVERY);
    }
    // The frames and commands just after the last sample instant (its window and the
    // camera's latency), then the recording is closed.
    let tail = Instant::now();
    while tail.elapsed() < Duration::from_millis(200) {
        subs.drain(&mut raw)?;
        std::thread::sleep(crate::record_cmd::POLL_EVERY);
    }
    let dropped = raw.out.dropped();
    let stats = raw.out.finish()?;
    let recorded = format!(
        "raw stream in {} (features {}, commands {}, ground_truth {}; {} missing commands, {} \
         records dropped by the writer; {} bytes)",
        raw_file.display(),
        raw.counts[0],
        raw.counts[1],
        raw.counts[2],
        samples_cmd::missing_commands(&raw.commands),
        dropped,
        stats.bytes
    );
    if let Some(mut w) = writer {
        w.sync()?;
        if let Some(e) = failure {
            return Err(e.context(format!(
                "{} complete rows kept in {}; {recorded}",
                w.rows(),
                args.out.display()
            )));
        }
        println!(
            "collected {} samples (causal labels) in {:.1} s into {}; {recorded}",
            w.rows(),
            start.elapsed().as_secs_f64(),
            args.out.display()
        );
        return Ok(());
    }
    samples_cmd::sort_streams(&mut raw.frames, &mut raw.commands);
    let out = relabel::relabel(&raw.frames, &raw.commands, &instants, &params);
    let rows = samples_cmd::write_samples(&args.out, &out, args.samples as usize)?;
    let summary = format!(
        "{rows} samples ({} labels; {} of {} daemon instants without a full window) into {}; \
         {recorded}",
        args.smoother.describe(),
        out.skipped.total(),
        instants.len(),
        args.out.display()
    );
    if let Some(e) = failure {
        return Err(e.context(format!("labelled what was recorded: {summary}")));
    }
    if (rows as u64) < args.samples {
        eprintln!(
            "collect: warning: {} of the {} requested samples could be labelled (the run's \
             edges and gaps have no full window); relabel with a shorter --window-ms, or \
             collect more",
            rows, args.samples
        );
    }
    println!(
        "collected {summary} in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_raw_file_sits_beside_the_samples_unless_named() {
        assert_eq!(
            raw_path(Path::new("a/s.csv"), None),
            PathBuf::from("a/s.csv.raw")
        );
        assert_eq!(
            raw_path(Path::new("s.csv"), Some(Path::new("r.hel"))),
            PathBuf::from("r.hel")
        );
    }

    #[test]
    fn the_margin_covers_both_edges_of_the_run() {
        // ±0.3 s at one sample per 20 ms loses about 15 instants at each end.
        assert!(margin(3061, 0.3) >= 30 + 3061 / 20);
        assert!(margin(10, 0.3) >= 30);
    }
}

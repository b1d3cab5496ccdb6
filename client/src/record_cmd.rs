//! `handeyectl record`: records the `features`, `commands`, `status`, `ground_truth`,
//! `lockstep_tick` and `hand_state` streams of one prefix, with their receipt times, into a recording log
//! (`handeye_contract::reclog`, format in `docs/ipc.md`).
//!
//! Two threads: this one owns the iceoryx2 ports and polls every subscriber about every
//! millisecond, stamping each sample with CLOCK_MONOTONIC at receipt; a writer thread takes the
//! records through a bounded channel and appends them in whole-record batches every 100 ms. The
//! receiving thread never waits on the disk: a record offered to a full channel is dropped and
//! counted (reported at the end and in the file's end record). SIGTERM/SIGINT (or the end of
//! `--duration`) stop it cleanly: what was received is written, then the end record, and the
//! file is synced; exit 0. A SIGKILL loses at most the last flush interval.
//!
//! It needs no daemon: the streams are opened (or created) with the contract's QoS, so the
//! recorder may start first and catch a daemon session from its first command.

use anyhow::{anyhow, bail, Context};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, qos, service, Command, FeatureSample, GroundTruth, HandState, IoxService, Status, Tick,
};
use handeye_contract::reclog::{self, Header, Item, LogWriter, Record};
use iceoryx2::port::subscriber::Subscriber;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::conn::ConnArgs;

/// Capacity of the channel to the writer thread, records (about 8 s of a 1 kHz session).
pub const QUEUE: usize = 8192;
/// How often the writer appends its batch to the file.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);
/// How often the subscribers are polled.
pub const POLL_EVERY: Duration = Duration::from_millis(1);

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// Output file (created or truncated).
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// A subscriber to `suffix` with the observer's buffer (the stream is opened, or created).
pub fn subscriber<T: core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static>(
    node: &iceoryx2::prelude::Node<IoxService>,
    settings: &ipc::IpcSettings,
    suffix: &str,
) -> anyhow::Result<Subscriber<IoxService, T, ()>> {
    let svc = ipc::open_stream::<T>(node, settings, suffix, qos::OBSERVER_BUFFER)?;
    svc.subscriber_builder()
        .buffer_size(qos::OBSERVER_BUFFER)
        .create()
        .with_context(|| format!("cannot subscribe to {}", settings.service_name(suffix)))
}

/// Drains `sub`, handing each sample to `out` stamped with its receipt time; returns how many.
fn drain<T: core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy>(
    sub: &Subscriber<IoxService, T, ()>,
    wrap: fn(T) -> Item,
    out: &mut reclog::RecordSender,
    counts: &mut u64,
) -> anyhow::Result<()> {
    // Bounded, so one flooding stream cannot starve the others.
    for _ in 0..4 * qos::OBSERVER_BUFFER {
        match sub.receive() {
            Ok(Some(s)) => {
                let rec = Record {
                    recv_time_ns: monotonic_ns(),
                    item: wrap(*s),
                };
                if !out.offer(rec) {
                    bail!("the writer thread stopped");
                }
                *counts += 1;
            }
            Ok(None) => break,
            Err(e) => return Err(anyhow::Error::new(e).context("receiving failed")),
        }
    }
    Ok(())
}

/// Runs the command.
pub fn run(conn: &ConnArgs, args: &RecordArgs) -> anyhow::Result<()> {
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration must be a positive number of seconds, got {d}");
        }
    }
    handeye_contract::shutdown::install().context("installing signal handlers")?;
    let settings = conn.settings()?;
    let node = settings.node(&format!("handeyectl_record_{}", std::process::id()))?;
    let features = subscriber::<FeatureSample>(&node, &settings, service::FEATURES)?;
    let commands = subscriber::<Command>(&node, &settings, service::COMMANDS)?;
    let status = subscriber::<Status>(&node, &settings, service::STATUS)?;
    let truth = subscriber::<GroundTruth>(&node, &settings, service::GROUND_TRUTH)?;
    let ticks = subscriber::<Tick>(&node, &settings, service::LOCKSTEP_TICK)?;
    let hands = subscriber::<HandState>(&node, &settings, service::HAND_STATE)?;

    let start_ns = monotonic_ns();
    let writer = LogWriter::create(&args.out, &Header::new(&settings.service_prefix, start_ns))?;
    let mut out =
        reclog::spawn_writer(writer, QUEUE, FLUSH_EVERY).context("starting the writer thread")?;
    eprintln!(
        "record: recording prefix {} into {} (SIGTERM or Ctrl-C stops)",
        settings.service_prefix,
        args.out.display()
    );
    let start = Instant::now();
    let end = args.duration.map(Duration::from_secs_f64);
    let mut counts = [0u64; 6];
    let mut last_report = Instant::now();
    let mut failure = None;
    while !handeye_contract::shutdown::requested() && end.is_none_or(|e| start.elapsed() < e) {
        let r = drain(&features, Item::Features, &mut out, &mut counts[0])
            .and_then(|_| drain(&commands, Item::Command, &mut out, &mut counts[1]))
            .and_then(|_| drain(&status, Item::Status, &mut out, &mut counts[2]))
            .and_then(|_| drain(&truth, Item::GroundTruth, &mut out, &mut counts[3]))
            .and_then(|_| drain(&ticks, Item::Tick, &mut out, &mut counts[4]))
            .and_then(|_| drain(&hands, Item::HandState, &mut out, &mut counts[5]));
        if let Err(e) = r {
            failure = Some(e);
            break;
        }
        if last_report.elapsed() >= Duration::from_secs(5) {
            eprintln!(
                "record: {:.0} s: features {}, commands {}, status {}, dropped {}",
                start.elapsed().as_secs_f64(),
                counts[0],
                counts[1],
                counts[2],
                out.dropped()
            );
            last_report = Instant::now();
        }
        std::thread::sleep(POLL_EVERY);
    }
    let dropped = out.dropped();
    let stats = out.finish();
    if let Some(e) = failure {
        return Err(match stats {
            Err(w) => anyhow!(w).context(e.to_string()),
            Ok(_) => e,
        });
    }
    let stats = stats?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "recorded {:.1} s into {}: features {}, commands {}, status {}, ground_truth {}, \
         lockstep_tick {}, hand_state {}; {} records dropped by the recorder; {} bytes",
        secs,
        args.out.display(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        counts[4],
        counts[5],
        dropped,
        stats.bytes
    );
    if dropped > 0 {
        eprintln!("record: warning: {dropped} records were dropped (the writer could not keep up)");
    }
    Ok(())
}

//! `handeyectl samples relabel`: recomputes the training labels of a collect run from its raw
//! recording (`F.raw`, written by `handeyectl collect --out F`), with the offline smoother of
//! `handeye_train::relabel`, without collecting again. Also the smoother's command-line options
//! and the conversion of recorded streams, shared with `collect`.

use anyhow::{bail, Context};
use handeye_contract::ipc::{validity, Command, CommandMode, FeatureSample};
use handeye_contract::reclog::{self, Item};
use handeye_train::relabel::{self, RawCommand, RawFrame, Relabelled, SmootherParams};
use handeye_train::samples::SampleWriter;
use std::path::{Path, PathBuf};

/// The smoother's options (`docs/method.md`, "Training labels").
#[derive(Debug, Clone, clap::Args)]
pub struct SmootherArgs {
    /// Half-width of the smoothing window, ms: each label is a local polynomial fit to the
    /// frames within ± this of the sample instant.
    #[arg(long, default_value_t = relabel::DEFAULT_HALF_WINDOW_S * 1e3)]
    pub window_ms: f64,
    /// Degree of the local polynomial (2: Savitzky–Golay's quadratic; 2 ..= 4).
    #[arg(long, default_value_t = relabel::DEFAULT_ORDER)]
    pub order: usize,
    /// Fewest valid frames before and after a sample instant.
    #[arg(long, default_value_t = 3)]
    pub min_frames_per_side: usize,
    /// Longest gap between two frames inside a window, ms (a longer one: no label there).
    #[arg(long, default_value_t = relabel::DEFAULT_MAX_GAP_S * 1e3)]
    pub max_gap_ms: f64,
}

impl SmootherArgs {
    /// The validated parameters.
    pub fn params(&self) -> anyhow::Result<SmootherParams> {
        let p = SmootherParams {
            half_window_s: self.window_ms / 1e3,
            order: self.order,
            min_frames_per_side: self.min_frames_per_side,
            max_gap_s: self.max_gap_ms / 1e3,
        };
        p.validate()?;
        Ok(p)
    }

    /// One line describing them.
    pub fn describe(&self) -> String {
        format!(
            "local degree-{} fit over ±{} ms",
            self.order, self.window_ms
        )
    }
}

/// A recorded frame as the smoother takes it.
pub fn raw_frame(f: &FeatureSample) -> RawFrame {
    RawFrame {
        time_ns: f.capture_time_ns,
        s: f.feature,
        valid: f.valid == validity::VALID,
    }
}

/// A recorded command as the smoother takes it.
pub fn raw_command(c: &Command) -> RawCommand {
    RawCommand {
        seq: c.seq,
        time_ns: c.send_time_ns,
        accel: c.accel,
        collect: c.mode == CommandMode::Collect as u32,
    }
}

/// Frames in capture order and commands in seq order (a recording holds them in receipt
/// order, which is the same for one publisher; sorting makes sure).
pub fn sort_streams(frames: &mut [RawFrame], commands: &mut [RawCommand]) {
    frames.sort_by_key(|f| f.time_ns);
    commands.sort_by_key(|c| c.seq);
}

/// Commands missing from a recording (jumps in `Command::seq`).
pub fn missing_commands(commands: &[RawCommand]) -> u64 {
    commands
        .windows(2)
        .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
        .sum()
}

/// Writes `samples` (with their labels) as a sample CSV.
pub fn write_samples(path: &Path, samples: &Relabelled, limit: usize) -> anyhow::Result<usize> {
    let mut w =
        SampleWriter::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    for s in samples.samples.iter().take(limit) {
        w.append(s)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.sync()?;
    Ok(w.rows())
}

/// `samples` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SamplesCmd {
    /// Recompute the labels of a collect run from its raw recording (`collect --out F` writes
    /// F.raw) with the offline smoother, into a new sample file.
    Relabel(RelabelArgs),
    /// Record the box of network inputs of a sample file in a weights file as its training range
    /// (`docs/method.md` §4, "Beyond the training range"), for weights trained before
    /// `handeyectl train` recorded it. The weights file is rewritten in place, atomically.
    Range(RangeArgs),
}

/// `samples range` arguments.
#[derive(Debug, clap::Args)]
pub struct RangeArgs {
    /// The sample file the network was trained on.
    pub samples: PathBuf,
    /// The weights file to record it in.
    #[arg(long)]
    pub weights: PathBuf,
}

/// `samples relabel` arguments.
#[derive(Debug, clap::Args)]
pub struct RelabelArgs {
    /// The raw recording (`F.raw` of `collect --out F`, or any `handeyectl record` file of a
    /// collect run).
    pub raw: PathBuf,
    /// Output sample CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// One sample instant per this interval, ms: the first frame under a collect command, then
    /// each next frame at least this much later (the daemon's `collect.sample_interval_ms`
    /// rule; 0: every frame).
    #[arg(long, default_value_t = 20.0)]
    pub interval_ms: f64,
    /// The smoother.
    #[command(flatten)]
    pub smoother: SmootherArgs,
}

/// Runs a `samples` subcommand.
pub fn run(cmd: &SamplesCmd) -> anyhow::Result<()> {
    match cmd {
        SamplesCmd::Relabel(a) => relabel_file(a),
        SamplesCmd::Range(a) => record_range(a),
    }
}

fn record_range(a: &RangeArgs) -> anyhow::Result<()> {
    let samples = handeye_train::samples::load(&a.samples)?;
    let range = handeye_control::network::TrainingRange::of(samples.iter().map(|s| &s.input))
        .with_context(|| format!("{}: no finite sample", a.samples.display()))?;
    let mut mlp = handeye_control::network::Mlp::load(&a.weights)?;
    mlp.range = Some(range);
    mlp.save(&a.weights)
        .with_context(|| format!("cannot write {}", a.weights.display()))?;
    const NAMES: [&str; 9] = ["x", "y", "z", "u", "v", "w", "du", "dv", "dw"];
    println!(
        "recorded the training range of {} ({} samples) in {}:",
        a.samples.display(),
        samples.len(),
        a.weights.display()
    );
    for (i, name) in NAMES.iter().enumerate() {
        println!("  {name:>2}: [{:.6e}, {:.6e}]", range.min[i], range.max[i]);
    }
    Ok(())
}

fn relabel_file(a: &RelabelArgs) -> anyhow::Result<()> {
    if !(a.interval_ms.is_finite() && a.interval_ms >= 0.0 && a.interval_ms <= 60_000.0) {
        bail!("--interval-ms must be in [0, 60000], got {}", a.interval_ms);
    }
    let p = a.smoother.params()?;
    let rec = reclog::read_all(&a.raw)?;
    let (mut frames, mut commands) = (Vec::new(), Vec::new());
    for r in &rec.records {
        match &r.item {
            Item::Features(f) => frames.push(raw_frame(f)),
            Item::Command(c) => commands.push(raw_command(c)),
            _ => {}
        }
    }
    sort_streams(&mut frames, &mut commands);
    let collect = commands.iter().filter(|c| c.collect).count();
    if collect == 0 {
        bail!(
            "{}: no collect commands in the recording ({} features, {} commands): not a collect run",
            a.raw.display(),
            frames.len(),
            commands.len()
        );
    }
    let times = relabel::pick_times(&frames, &commands, a.interval_ms / 1e3);
    let out = relabel::relabel(&frames, &commands, &times, &p);
    if out.samples.is_empty() {
        bail!(
            "{}: none of the {} sample instants has a full window ({:?})",
            a.raw.display(),
            times.len(),
            out.skipped
        );
    }
    let rows = write_samples(&a.out, &out, usize::MAX)?;
    println!(
        "relabelled {rows} samples into {} ({}; {} instants without a label: {} too few frames, \
         {} frame gaps, {} outside collect or with missing commands); recording: {} features, \
         {} commands ({} collect, {} missing), ended {}",
        a.out.display(),
        a.smoother.describe(),
        out.skipped.total(),
        out.skipped.frames,
        out.skipped.gap,
        out.skipped.commands,
        frames.len(),
        commands.len(),
        collect,
        missing_commands(&commands),
        rec.ending.describe()
    );
    Ok(())
}

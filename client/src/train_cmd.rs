//! `handeyectl train`: fits the inverse visual mapping offline and writes the weights file.
//!
//! This is the thin command-line shell around [`handeye_train::train`]: it reads the
//! sample CSV written by `handeyectl collect`, shows progress on stderr, records where the
//! weights came from, writes them with
//! [`Mlp::save`](handeye_control::network::Mlp::save) and prints a summary on stdout. All the
//! numerics live (and are tested) in the core crate.

use anyhow::{bail, Context};
use handeye_train::samples;
use handeye_train::{self as train, Progress, TrainOptions, TrainReport};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `handeyectl train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Sample CSV file written by `handeyectl collect`.
    #[arg(long)]
    pub samples: PathBuf,
    /// Output weights file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Hidden tanh units H.
    #[arg(long, default_value_t = 40)]
    pub hidden: usize,
    /// Maximum L-BFGS iterations (training may stop earlier once converged).
    #[arg(long, default_value_t = 20000)]
    pub iterations: usize,
    /// Seed of the train/validation split and the weight initialisation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fraction of the samples held out for validation, in (0, 0.9).
    #[arg(long, default_value_t = 0.15)]
    pub validation_fraction: f64,
    /// L2 weight decay λ in [0, 1]: the fit minimises the training MSE plus (λ/2)·Σw² over the
    /// weights (normalised units); 0 is the paper's unregularised fit. See docs/method.md.
    #[arg(long, default_value_t = train::DEFAULT_WEIGHT_DECAY)]
    pub weight_decay: f64,
    /// Threads (0: one per core; at most 16, the shard count). The weights are the same for
    /// every value.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `handeyectl train`: load samples, train, save the weights, print a summary.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    check_output_dir(&args.out)?;
    let data = samples::load(&args.samples)
        .with_context(|| format!("cannot load training samples {}", args.samples.display()))?;
    let opts = TrainOptions {
        hidden: args.hidden,
        iterations: args.iterations,
        seed: args.seed,
        validation_fraction: args.validation_fraction,
        weight_decay: args.weight_decay,
        threads: args.threads,
    };

    let mut bar = ProgressBar::new(!args.quiet);
    let result = train::train(&data, &opts, &mut |p| bar.update(&p));
    bar.finish();
    let (mut mlp, report) =
        result.with_context(|| format!("training on {} failed", args.samples.display()))?;

    mlp.training.source = args.samples.display().to_string();
    mlp.save(&args.out)
        .with_context(|| format!("cannot write weights file {}", args.out.display()))?;

    print_summary(args, data.len(), &report, bar.elapsed_secs());
    Ok(())
}

/// Fails before a long training run if the weights could not be written afterwards.
fn check_output_dir(out: &Path) -> anyhow::Result<()> {
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "cannot write weights file {}: directory {} does not exist",
            out.display(),
            dir.display()
        );
    }
    if out.is_dir() {
        bail!(
            "cannot write weights file {}: it is a directory",
            out.display()
        );
    }
    Ok(())
}

fn print_summary(args: &TrainArgs, total: usize, r: &TrainReport, secs: f64) {
    println!("samples:        {total} from {}", args.samples.display());
    println!(
        "                {} training, {} validation (fraction {}, seed {})",
        r.train_samples, r.validation_samples, args.validation_fraction, args.seed
    );
    let early = if r.iterations_run < args.iterations {
        " (converged early)"
    } else {
        ""
    };
    println!(
        "iterations:     {} of {}{early}, {}, H = {}, weight decay {}, {secs:.1} s",
        r.iterations_run, args.iterations, r.optimizer, args.hidden, args.weight_decay
    );
    println!(
        "passes:         {} loss-and-gradient evaluations of {:.2} MFLOP each, {} path",
        r.evaluations,
        r.flops_per_evaluation as f64 * 1e-6,
        r.simd
    );
    println!(
        "final MSE:      train {:.4e}, validation {:.4e} (normalised units)",
        r.train_mse, r.validation_mse
    );
    let [ax, ay, az] = r.validation_rms;
    println!("validation RMS: ax {ax:.4e}, ay {ay:.4e}, az {az:.4e} m/s^2");
    println!("weights:        {}", args.out.display());
}

/// Training progress on stderr: one redrawn line on a terminal, a plain line every 10 %
/// otherwise, nothing when disabled.
struct ProgressBar {
    enabled: bool,
    tty: bool,
    /// Last 10 % step printed in plain mode.
    decile: usize,
    /// The latest report and whether plain mode printed it.
    last: Option<(Progress, bool)>,
    drawn: bool,
    start: Instant,
}

impl ProgressBar {
    const WIDTH: usize = 16;

    fn new(enabled: bool) -> Self {
        Self {
            enabled,
            tty: std::io::stderr().is_terminal(),
            decile: 0,
            last: None,
            drawn: false,
            start: Instant::now(),
        }
    }

    fn elapsed_secs(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn update(&mut self, p: &Progress) {
        if !self.enabled {
            return;
        }
        let frac = if p.total == 0 {
            1.0
        } else {
            (p.iteration as f64 / p.total as f64).min(1.0)
        };
        let secs = self.elapsed_secs();
        let mut err = std::io::stderr().lock();
        // Progress output is best effort: a closed stderr must not abort training.
        let mut printed = true;
        if self.tty {
            let filled = ((frac * Self::WIDTH as f64).round() as usize).min(Self::WIDTH);
            let _ = write!(
                err,
                "\r[{}{}] {:5.1}%  it {}/{}  train {:.3e}  val {:.3e}  {:.0} s\x1b[K",
                "#".repeat(filled),
                "-".repeat(Self::WIDTH - filled),
                100.0 * frac,
                p.iteration,
                p.total,
                p.train_mse,
                p.validation_mse,
                secs
            );
            let _ = err.flush();
            self.drawn = true;
        } else {
            let decile = (frac * 10.0).floor() as usize;
            printed = decile > self.decile;
            if printed {
                self.decile = decile;
                Self::plain_line(&mut err, p, frac, secs);
            }
        }
        self.last = Some((*p, printed));
    }

    fn plain_line(err: &mut impl Write, p: &Progress, frac: f64, secs: f64) {
        let _ = writeln!(
            err,
            "train: {:3.0}%  iteration {}/{}  train MSE {:.3e}  validation MSE {:.3e}  {:.0} s",
            100.0 * frac,
            p.iteration,
            p.total,
            p.train_mse,
            p.validation_mse,
            secs
        );
    }

    /// Ends the redrawn line (terminal) or prints the final report if an early stop left it
    /// between two 10 % steps (plain mode).
    fn finish(&mut self) {
        if self.drawn {
            eprintln!();
            self.drawn = false;
        }
        if let Some((p, false)) = self.last.take() {
            if self.enabled && !self.tty {
                let frac = p.iteration as f64 / p.total.max(1) as f64;
                Self::plain_line(&mut std::io::stderr().lock(), &p, frac, self.elapsed_secs());
            }
        }
    }
}

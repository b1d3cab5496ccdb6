//! Offline trainer for the learned inverse visual mapping ([`handeye_control::network::Mlp`]).
//!
//! The controller needs a network that maps planned feature motion (s, V, ΔV) to the
//! end-effector acceleration ΔT_h. Its weights are fitted once, offline, to the samples
//! collected by random exploration (`handeyectl collect`), and this module is that fit. It
//! exists in the core crate, not in the client, so that the fit is a pure, tested, seeded
//! function of its inputs: the same sample set and [`TrainOptions`] always give bit-identical
//! weights with the same build, whatever the thread count, and on every code path with fused
//! multiply-adds (AVX-512, AVX2 + FMA, NEON; the portable path differs).
//!
//! # Method
//!
//! * The samples are shuffled with a `ChaCha8Rng` seeded from [`TrainOptions::seed`] and split
//!   into a training and a validation part ([`TrainOptions::validation_fraction`]).
//! * Inputs and outputs are standardised with the per-column mean and (population) standard
//!   deviation of the **training** part; a constant column gets scale 1. These statistics
//!   become the network's input/output normalisation, so the network works in physical units.
//! * The loss is the mean squared error of the normalised outputs, averaged over samples and
//!   the three outputs, plus an L2 weight decay (λ/2)·Σw² over the weights, not the biases
//!   ([`TrainOptions::weight_decay`], default [`DEFAULT_WEIGHT_DECAY`]; 0 is the plain MSE).
//! * The hidden layer is initialised with Nguyen–Widrow, the output layer with Xavier/Glorot
//!   uniform weights and zero bias, from the same seeded generator.
//! * The optimiser is full-batch L-BFGS (history [`LBFGS_HISTORY`], two-loop recursion) with a
//!   strong-Wolfe line search (bracketing and zoom with safeguarded cubic interpolation,
//!   Nocedal & Wright, algorithms 3.5/3.6). The history is dropped whenever the L-BFGS
//!   direction is not a descent direction or the line search fails.
//!
//! Levenberg–Marquardt (MATLAB's `trainlm`) was the reference; at the paper's scale its JᵀJ
//! costs ~2.5 GFLOP per iteration, whereas an L-BFGS iteration is a few MFLOP, so many more
//! iterations are affordable and reach at least the same loss in practice.
//!
//! The forward and backward passes are hand-written loops vectorised across the samples of a
//! shard (stored sample-minor), compiled for AVX-512, AVX2 + FMA, NEON and the baseline and
//! chosen at run time ([`Simd::selected`]; 8 logical lanes and one order of operations on every
//! path), into work buffers that are allocated once before the loop. The
//! training set is cut into [`TRAIN_SHARDS`] contiguous shards, evaluated on up to
//! [`TrainOptions::threads`] threads and combined in shard order, so that the result does not
//! depend on the thread count; small shards also keep each pass's buffers in cache.
//!
//! Modules: `batch` (parameter layout, passes, shards, the objective with its weight decay),
//! `twice` (two vectors as one) and `lbfgs` (the optimiser and its line search).

use crate::samples::{Sample, HEADER};
use batch::{layer1_len, layers, parameter_count, Batch, Sharded};
pub use batch::{pass_flops, TANH_FLOPS};
use handeye_control::network::{
    Mlp, Simd, SimdError, TrainingInfo, TrainingRange, INPUTS, MAX_HIDDEN, OUTPUTS,
};
use lbfgs::minimise;
use nalgebra::{DMatrixViewMut, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fewest samples [`train`] accepts.
pub const MIN_SAMPLES: usize = 10;
/// Exclusive upper bound of [`TrainOptions::validation_fraction`].
pub const MAX_VALIDATION_FRACTION: f64 = 0.9;
/// Default [`TrainOptions::weight_decay`]. The paper fits without regularisation. With a few
/// hundred samples and 16 hidden units, fits made without it (λ = 0) never converged in closed
/// loop for 2 of 4 sample sets collected from the Python plant and overshot by 41-71 % on the
/// other two; with 1e-3 all four converged, and on the paper-scale default set (3061 samples,
/// H = 40) the lockstep RMS errors of Fig. 5 moved by −5 to +10 % (`bench/weight_decay.sh`;
/// docs/method.md §6, "Weight decay").
pub const DEFAULT_WEIGHT_DECAY: f64 = 1e-3;
/// Largest [`TrainOptions::weight_decay`] accepted (beyond it the penalty, not the data,
/// shapes the network).
pub const MAX_WEIGHT_DECAY: f64 = 1.0;
/// The training set is evaluated in this many contiguous shards (fewer with fewer samples), on
/// up to as many threads ([`TrainOptions::threads`]). The shard count, not the thread count,
/// fixes the order of the floating-point sums, so the weights do not depend on the threads.
pub const TRAIN_SHARDS: usize = 16;
/// Number of (s, y) pairs kept by L-BFGS.
pub const LBFGS_HISTORY: usize = 10;
/// Training stops when the gradient norm (normalised loss) falls below this.
pub const GRADIENT_TOLERANCE: f64 = 1e-12;
/// Training stops when the loss has not decreased by more than [`STALL_RELATIVE`] (relative)
/// during this many consecutive iterations.
pub const STALL_WINDOW: usize = 200;
/// Relative loss decrease that counts as progress for [`STALL_WINDOW`].
pub const STALL_RELATIVE: f64 = 1e-12;
/// Name recorded as [`TrainReport::optimizer`] and [`TrainingInfo::optimizer`].
pub const OPTIMIZER_NAME: &str = "lbfgs";

/// Smallest column standard deviation used as a scale; below it the scale is 1.
const SCALE_FLOOR: f64 = 1e-12;

/// Settings of [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Hidden tanh units H, 1..=[`MAX_HIDDEN`].
    pub hidden: usize,
    /// Maximum number of L-BFGS iterations (one iteration = one line-searched step), ≥ 1.
    pub iterations: usize,
    /// Seed of the train/validation split and of the weight initialisation.
    pub seed: u64,
    /// Fraction of the samples held out for validation, in the open interval (0, 0.9).
    pub validation_fraction: f64,
    /// L2 weight decay λ ≥ 0: the optimised objective is the training MSE plus
    /// (λ/2)·Σw² over the weights (not the biases) of both layers, in normalised units.
    /// 0 fits the data alone.
    pub weight_decay: f64,
    /// Threads evaluating the training shards, 1..=[`TRAIN_SHARDS`] used (0: one per available
    /// core). The result is the same for every value.
    pub threads: usize,
}

impl Default for TrainOptions {
    /// H = 40, 20000 iterations, seed 1, 15 % validation (the paper's set-up), and weight decay
    /// [`DEFAULT_WEIGHT_DECAY`] (not in the paper; see its doc).
    fn default() -> Self {
        Self {
            hidden: 40,
            iterations: 20000,
            seed: 1,
            validation_fraction: 0.15,
            weight_decay: DEFAULT_WEIGHT_DECAY,
            threads: 0,
        }
    }
}

/// Outcome of [`train`]. MSEs are in normalised output units (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// L-BFGS iterations actually run (fewer than requested if training converged early).
    pub iterations_run: usize,
    /// Final training MSE, normalised units.
    pub train_mse: f64,
    /// Final validation MSE, normalised units.
    pub validation_mse: f64,
    /// Final validation RMS error per output (ax, ay, az), physical units m/s².
    pub validation_rms: [f64; 3],
    /// Samples in the training part.
    pub train_samples: usize,
    /// Samples in the validation part.
    pub validation_samples: usize,
    /// Optimiser name, [`OPTIMIZER_NAME`].
    pub optimizer: String,
    /// Loss-and-gradient evaluations of the training set (every L-BFGS iteration makes one or
    /// more, in its line search).
    pub evaluations: usize,
    /// Floating-point operations of one such evaluation, as the passes execute them
    /// ([`pass_flops`]).
    pub flops_per_evaluation: u64,
    /// The code path of the passes ([`Simd::selected`]).
    pub simd: Simd,
}

/// A progress report, delivered about every 1 % of the requested iterations and once for the
/// last iteration run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Iterations completed so far.
    pub iteration: usize,
    /// Iterations requested ([`TrainOptions::iterations`]).
    pub total: usize,
    /// Current training MSE, normalised units.
    pub train_mse: f64,
    /// Current validation MSE, normalised units.
    pub validation_mse: f64,
}

/// Why [`train`] refused or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// Not enough samples to train at all.
    #[error("too few samples: found {found}, need at least {needed}")]
    TooFewSamples {
        /// Samples given.
        found: usize,
        /// Samples required.
        needed: usize,
    },
    /// The validation fraction rounds to zero validation samples.
    #[error(
        "validation fraction {fraction} of {samples} samples leaves no validation sample; \
         collect more samples or raise the validation fraction"
    )]
    NoValidationSamples {
        /// Samples given.
        samples: usize,
        /// The requested fraction.
        fraction: f64,
    },
    /// [`TrainOptions::hidden`] is outside 1..=[`MAX_HIDDEN`].
    #[error("hidden units must be in 1..={max}, found {found}")]
    HiddenOutOfRange {
        /// Requested hidden units.
        found: usize,
        /// Largest accepted value.
        max: usize,
    },
    /// [`TrainOptions::iterations`] is zero.
    #[error("iterations must be at least 1, found 0")]
    ZeroIterations,
    /// [`TrainOptions::validation_fraction`] is not in (0, 0.9).
    #[error("validation fraction must be in the open interval (0, {max}), found {found}")]
    BadValidationFraction {
        /// Requested fraction.
        found: f64,
        /// Exclusive upper bound.
        max: f64,
    },
    /// [`TrainOptions::weight_decay`] is not in [0, [`MAX_WEIGHT_DECAY`]].
    #[error("weight decay must be in [0, {max}], found {found}")]
    BadWeightDecay {
        /// Requested weight decay.
        found: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// A sample contains NaN or infinity.
    #[error("sample {index} (0-based) has a non-finite {part} value")]
    NonFiniteSample {
        /// 0-based sample index.
        index: usize,
        /// "input" or "output".
        part: &'static str,
    },
    /// The environment asks for a code path this CPU cannot run
    /// ([`handeye_control::network::SIMD_ENV`]).
    #[error("{0}")]
    Simd(#[from] SimdError),
    /// A column's mean or standard deviation overflows (values of absurd magnitude).
    #[error("sample column {column}: mean or standard deviation is not finite (values too large)")]
    NonFiniteStatistics {
        /// Column name from the sample-file header (x … az).
        column: &'static str,
    },
    /// The loss became NaN or infinite (divergence or overflow).
    #[error(
        "training diverged: the loss became non-finite at iteration {iteration} \
         (are the sample values of a sane magnitude?)"
    )]
    NonFiniteLoss {
        /// Iteration at which it happened (0 = the initial weights).
        iteration: usize,
    },
}

/// Fits an [`Mlp`] with `opts.hidden` hidden units to `samples`.
///
/// `progress` is called about every 1 % of `opts.iterations` and once for the last iteration
/// run. The returned network holds the **final** weights of the optimisation, not the weights
/// of the best validation MSE: with full-batch L-BFGS on a small network the validation error
/// is monitored and reported, not used for early stopping. Its [`Mlp::training`] is filled in
/// except for `source`, which the caller sets.
///
/// The passes run on the path [`Simd::selected`] (the widest this CPU runs, or the one
/// `HANDEYE_SIMD` names); [`train_on`] takes it as an argument.
///
/// Deterministic: the same samples and options give bit-identical weights, whatever the thread
/// count, and on every path with fused multiply-adds (`avx512`, `avx2`, `neon`: the passes keep
/// eight logical lanes and one order of operations on all of them), so a workstation and a
/// robot PC of either architecture train the same network. The `portable` path rounds each
/// product before its add and gives different (equally accurate) weights.
pub fn train(
    samples: &[Sample],
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Mlp, TrainReport), TrainError> {
    let simd = Simd::selected()?;
    train_on(samples, opts, simd, progress)
}

/// [`train`] on a given code path of the passes; an error if this CPU cannot run it.
pub fn train_on(
    samples: &[Sample],
    opts: &TrainOptions,
    simd: Simd,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Mlp, TrainReport), TrainError> {
    if let Some(missing) = simd.missing() {
        return Err(TrainError::Simd(SimdError::Unsupported {
            value: simd.name().into(),
            path: simd.name(),
            missing,
        }));
    }
    let n_val = check(samples, opts)?;
    let h = opts.hidden;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);

    // Seeded split.
    let mut order: Vec<usize> = (0..samples.len()).collect();
    shuffle(&mut order, &mut rng);
    let (val_idx, train_idx) = order.split_at(n_val);
    let train_set: Vec<&Sample> = train_idx.iter().map(|&i| &samples[i]).collect();
    let val_set: Vec<&Sample> = val_idx.iter().map(|&i| &samples[i]).collect();
    let norm = Normalisation::of(&train_set);
    norm.check()?;

    let threads = match opts.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        t => t,
    };
    let mut train_batch = Sharded::new(&train_set, &norm, h, TRAIN_SHARDS, threads, simd);
    let mut val_batch = Batch::new(&val_set, &norm, h, simd);

    let mut theta = DVector::from_vec(initial_parameters(h, &mut rng));
    let (iterations_run, train_mse) =
        minimise(&mut train_batch, &mut val_batch, &mut theta, opts, progress)?;

    let validation_mse = val_batch.forward(theta.as_slice());
    let rms_norm = val_batch.residual_rms();
    let mut validation_rms = [0.0; OUTPUTS];
    for (k, rms) in validation_rms.iter_mut().enumerate() {
        *rms = rms_norm[k] * norm.out_scale[k];
    }

    let mut mlp = network_from(theta.as_slice(), h, &norm);
    mlp.training = TrainingInfo {
        samples: samples.len(),
        iterations: iterations_run,
        seed: opts.seed,
        optimizer: OPTIMIZER_NAME.into(),
        weight_decay: opts.weight_decay,
        train_mse,
        validation_mse,
        validation_rms,
        source: String::new(),
    };
    // The box of every sample given (the split only decides which ones are held out for
    // validation; both are from the runs the network is meant for).
    mlp.range = TrainingRange::of(samples.iter().map(|s| &s.input));
    let report = TrainReport {
        iterations_run,
        train_mse,
        validation_mse,
        validation_rms,
        train_samples: train_set.len(),
        validation_samples: val_set.len(),
        optimizer: OPTIMIZER_NAME.into(),
        evaluations: train_batch.evaluations,
        flops_per_evaluation: pass_flops(train_set.len(), h),
        simd,
    };
    Ok((mlp, report))
}

/// Validates options and samples; returns the number of validation samples.
fn check(samples: &[Sample], opts: &TrainOptions) -> Result<usize, TrainError> {
    if opts.hidden == 0 || opts.hidden > MAX_HIDDEN {
        return Err(TrainError::HiddenOutOfRange {
            found: opts.hidden,
            max: MAX_HIDDEN,
        });
    }
    if opts.iterations == 0 {
        return Err(TrainError::ZeroIterations);
    }
    let f = opts.validation_fraction;
    if !(f > 0.0 && f < MAX_VALIDATION_FRACTION) {
        return Err(TrainError::BadValidationFraction {
            found: f,
            max: MAX_VALIDATION_FRACTION,
        });
    }
    let wd = opts.weight_decay;
    if !(0.0..=MAX_WEIGHT_DECAY).contains(&wd) {
        return Err(TrainError::BadWeightDecay {
            found: wd,
            max: MAX_WEIGHT_DECAY,
        });
    }
    if samples.len() < MIN_SAMPLES {
        return Err(TrainError::TooFewSamples {
            found: samples.len(),
            needed: MIN_SAMPLES,
        });
    }
    // f < 0.9 and n ≥ 10 leave at least one training sample.
    let n_val = (f * samples.len() as f64).round() as usize;
    if n_val == 0 {
        return Err(TrainError::NoValidationSamples {
            samples: samples.len(),
            fraction: f,
        });
    }
    for (index, s) in samples.iter().enumerate() {
        if s.input.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::NonFiniteSample {
                index,
                part: "input",
            });
        }
        if s.output.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::NonFiniteSample {
                index,
                part: "output",
            });
        }
    }
    Ok(n_val)
}

/// Uniform integer in 0..n (n ≥ 1), unbiased by rejection. Written out (instead of using
/// `rand`'s distributions) so the split depends only on the ChaCha8 stream.
fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    let zone = (u64::MAX / n) * n;
    loop {
        let v = rng.next_u64();
        if v < zone {
            return (v % n) as usize;
        }
    }
}

/// Uniform f64 in [-1, 1) from the top 53 bits of one draw.
fn uniform_pm1(rng: &mut ChaCha8Rng) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    2.0 * u - 1.0
}

/// Fisher–Yates shuffle.
fn shuffle(v: &mut [usize], rng: &mut ChaCha8Rng) {
    for i in (1..v.len()).rev() {
        let j = below(rng, i + 1);
        v.swap(i, j);
    }
}

/// Per-column statistics of the training part, used as the network's normalisation.
struct Normalisation {
    in_mean: [f64; INPUTS],
    in_scale: [f64; INPUTS],
    out_mean: [f64; OUTPUTS],
    out_scale: [f64; OUTPUTS],
}

impl Normalisation {
    fn of(set: &[&Sample]) -> Self {
        fn column(set: &[&Sample], get: impl Fn(&Sample) -> f64) -> (f64, f64) {
            let n = set.len() as f64;
            let mean = set.iter().map(|s| get(s)).sum::<f64>() / n;
            let var = set.iter().map(|s| (get(s) - mean).powi(2)).sum::<f64>() / n;
            let sd = var.sqrt();
            (mean, if sd > SCALE_FLOOR { sd } else { 1.0 })
        }
        let mut out = Self {
            in_mean: [0.0; INPUTS],
            in_scale: [1.0; INPUTS],
            out_mean: [0.0; OUTPUTS],
            out_scale: [1.0; OUTPUTS],
        };
        for i in 0..INPUTS {
            (out.in_mean[i], out.in_scale[i]) = column(set, |s| s.input[i]);
        }
        for k in 0..OUTPUTS {
            (out.out_mean[k], out.out_scale[k]) = column(set, |s| s.output[k]);
        }
        out
    }

    /// Rejects statistics that overflowed.
    fn check(&self) -> Result<(), TrainError> {
        let columns = self.in_mean.iter().zip(&self.in_scale);
        let columns = columns.chain(self.out_mean.iter().zip(&self.out_scale));
        for ((mean, scale), column) in columns.zip(HEADER.split(',')) {
            if !(mean.is_finite() && scale.is_finite()) {
                return Err(TrainError::NonFiniteStatistics { column });
            }
        }
        Ok(())
    }
}

/// Nguyen–Widrow hidden layer, Xavier/Glorot uniform output layer, zero output bias.
fn initial_parameters(h: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut theta = vec![0.0; parameter_count(h)];
    let (p1, p2) = theta.split_at_mut(layer1_len(h));
    let mut w1 = DMatrixViewMut::from_slice(p1, h, INPUTS + 1);
    let beta = 0.7 * (h as f64).powf(1.0 / INPUTS as f64);
    for i in 0..h {
        let mut norm2 = 0.0;
        for c in 0..INPUTS {
            let w = uniform_pm1(rng);
            w1[(i, c)] = w;
            norm2 += w * w;
        }
        let norm = norm2.sqrt();
        if norm > 0.0 {
            for c in 0..INPUTS {
                w1[(i, c)] *= beta / norm;
            }
        }
        w1[(i, INPUTS)] = beta * uniform_pm1(rng);
    }
    let mut w2t = DMatrixViewMut::from_slice(p2, h + 1, OUTPUTS);
    let limit = (6.0 / (h + OUTPUTS) as f64).sqrt();
    for k in 0..OUTPUTS {
        for i in 0..h {
            w2t[(i, k)] = limit * uniform_pm1(rng);
        }
        w2t[(h, k)] = 0.0;
    }
    theta
}

/// The inference network for a parameter vector.
fn network_from(theta: &[f64], h: usize, norm: &Normalisation) -> Mlp {
    let (w1a, w2at) = layers(theta, h);
    let w1 = w1a.columns(0, INPUTS).into_owned();
    let b1 = w1a.column(INPUTS).into_owned();
    let w2 = w2at.rows(0, h).transpose();
    let b2 = w2at.row(h).transpose();
    Mlp::from_parts(
        DVector::from_column_slice(&norm.in_mean),
        DVector::from_column_slice(&norm.in_scale),
        DVector::from_column_slice(&norm.out_mean),
        DVector::from_column_slice(&norm.out_scale),
        w1,
        b1,
        w2,
        b2,
    )
}

mod batch;
mod lbfgs;
pub mod relabel;
pub mod samples;
mod twice;

#[cfg(test)]
mod tests;

//! Offline trainer for the learned inverse visual mapping ([`crate::network::Mlp`]).
//!
//! The controller needs a network that maps planned feature motion (s, V, ΔV) to the
//! end-effector acceleration ΔT_h. Its weights are fitted once, offline, to the samples
//! collected by random exploration (`handeyectl collect`), and this module is that fit. It
//! exists in the core crate, not in the client, so that the fit is a pure, tested, seeded
//! function of its inputs: the same sample set and [`TrainOptions`] always give bit-identical
//! weights on the same machine and build.
//!
//! # Method
//!
//! * The samples are shuffled with a `ChaCha8Rng` seeded from [`TrainOptions::seed`] and split
//!   into a training and a validation part ([`TrainOptions::validation_fraction`]).
//! * Inputs and outputs are standardised with the per-column mean and (population) standard
//!   deviation of the **training** part; a constant column gets scale 1. These statistics
//!   become the network's input/output normalisation, so the network works in physical units.
//! * The loss is the mean squared error of the normalised outputs, averaged over samples and
//!   the three outputs.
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
//! The batch forward and backward passes are nalgebra matrix products over all samples at once
//! (samples are columns), into work buffers that are allocated once before the loop.

use crate::network::fast_tanh as tanh;
use crate::network::{Mlp, TrainingInfo, INPUTS, MAX_HIDDEN, OUTPUTS};
use crate::samples::{Sample, HEADER};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fewest samples [`train`] accepts.
pub const MIN_SAMPLES: usize = 10;
/// Exclusive upper bound of [`TrainOptions::validation_fraction`].
pub const MAX_VALIDATION_FRACTION: f64 = 0.9;
/// Default [`TrainOptions::weight_decay`]. The paper fits without regularisation. With a few
/// hundred samples and 16 hidden units, fits made without it (λ = 0) diverged in closed loop on
/// 3 of 4 sample sets collected from the Python plant (spurious dependence of the output on the
/// feature and its velocity); with 1e-3 all four converged, and on the paper-scale default set
/// (3061 samples, H = 40) the Fig. 5 RMS errors moved by 2-7 %. docs/method.md §Training.
pub const DEFAULT_WEIGHT_DECAY: f64 = 1e-3;
/// Largest [`TrainOptions::weight_decay`] accepted (beyond it the penalty, not the data,
/// shapes the network).
pub const MAX_WEIGHT_DECAY: f64 = 1.0;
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
/// Armijo (sufficient decrease) constant.
const WOLFE_C1: f64 = 1e-4;
/// Curvature constant (0.9 is the usual choice for quasi-Newton methods).
const WOLFE_C2: f64 = 0.9;
/// Most function evaluations in one line search.
const MAX_LINE_EVALS: usize = 30;
/// Step growth factor while bracketing.
const EXPAND: f64 = 4.0;
/// Largest step tried while bracketing.
const MAX_STEP: f64 = 1e20;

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
/// Deterministic: the same samples and options give bit-identical weights (on the same machine
/// and build; kernels may differ between CPUs).
pub fn train(
    samples: &[Sample],
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Mlp, TrainReport), TrainError> {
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

    let mut train_batch = Batch::new(&train_set, &norm, h);
    let mut val_batch = Batch::new(&val_set, &norm, h);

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
    let report = TrainReport {
        iterations_run,
        train_mse,
        validation_mse,
        validation_rms,
        train_samples: train_set.len(),
        validation_samples: val_set.len(),
        optimizer: OPTIMIZER_NAME.into(),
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

/// Parameter vector layout: `[W1a | W2aᵀ]`, both column-major, where
/// `W1a = [W1 b1]` is H × (9 + 1) and `W2aᵀ = [W2 b2]ᵀ` is (H + 1) × 3. With a row of ones
/// appended to the inputs and to the hidden activations, the biases are ordinary weights and
/// their gradients fall out of the same matrix products.
fn layer1_len(h: usize) -> usize {
    h * (INPUTS + 1)
}

/// Total number of parameters, 13·H + 3.
fn parameter_count(h: usize) -> usize {
    layer1_len(h) + (h + 1) * OUTPUTS
}

/// Views of the two layers inside a parameter vector.
fn layers(theta: &[f64], h: usize) -> (DMatrixView<'_, f64>, DMatrixView<'_, f64>) {
    let (p1, p2) = theta.split_at(layer1_len(h));
    (
        DMatrixView::from_slice(p1, h, INPUTS + 1),
        DMatrixView::from_slice(p2, h + 1, OUTPUTS),
    )
}

/// Indices of the weights (not the biases) in a parameter vector: layer 1 is H × (9 + 1)
/// column-major with the biases last; layer 2 is (H + 1) × 3 column-major with the biases in
/// the last row.
fn weight_indices(h: usize) -> impl Iterator<Item = usize> {
    let l1 = layer1_len(h);
    (0..h * INPUTS).chain((0..OUTPUTS).flat_map(move |k| (0..h).map(move |i| l1 + k * (h + 1) + i)))
}

/// The L2 weight-decay term of [`TrainOptions::weight_decay`], (λ/2)·Σw² over the weights.
fn weight_penalty(theta: &[f64], h: usize, lambda: f64) -> f64 {
    if lambda == 0.0 {
        return 0.0;
    }
    0.5 * lambda * weight_indices(h).map(|i| theta[i] * theta[i]).sum::<f64>()
}

/// The optimised objective at `theta`: the training MSE plus [`weight_penalty`], with its
/// gradient in `grad`. λ = 0 is the MSE alone, bit for bit.
fn objective(batch: &mut Batch, theta: &[f64], grad: &mut [f64], lambda: f64) -> f64 {
    let f = batch.value_grad(theta, grad);
    if lambda == 0.0 || !f.is_finite() {
        return f;
    }
    for i in weight_indices(batch.hidden) {
        grad[i] += lambda * theta[i];
    }
    f + weight_penalty(theta, batch.hidden, lambda)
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

/// One normalised data set (samples are columns) with every work buffer of the passes.
struct Batch {
    hidden: usize,
    /// (9 + 1) × N normalised inputs, last row ones.
    x: DMatrix<f64>,
    /// N × (9 + 1), the transpose of `x` (for the first-layer gradient).
    xt: DMatrix<f64>,
    /// N × 3 normalised targets.
    t: DMatrix<f64>,
    /// (H + 1) × N hidden activations, last row ones.
    a: DMatrix<f64>,
    /// N × 3 residuals (prediction − target); scaled to ∂loss/∂y by `backward`.
    r: DMatrix<f64>,
    /// H × N back-propagated pre-activation gradient.
    dz: DMatrix<f64>,
}

impl Batch {
    fn new(set: &[&Sample], norm: &Normalisation, h: usize) -> Self {
        let n = set.len();
        let mut x = DMatrix::from_element(INPUTS + 1, n, 1.0);
        let mut t = DMatrix::zeros(n, OUTPUTS);
        for (j, s) in set.iter().enumerate() {
            for i in 0..INPUTS {
                x[(i, j)] = (s.input[i] - norm.in_mean[i]) / norm.in_scale[i];
            }
            for k in 0..OUTPUTS {
                t[(j, k)] = (s.output[k] - norm.out_mean[k]) / norm.out_scale[k];
            }
        }
        Self {
            hidden: h,
            xt: x.transpose(),
            x,
            t,
            a: DMatrix::from_element(h + 1, n, 1.0),
            r: DMatrix::zeros(n, OUTPUTS),
            dz: DMatrix::zeros(h, n),
        }
    }

    /// Forward pass over the whole batch; leaves activations and residuals, returns the MSE.
    fn forward(&mut self, theta: &[f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.forward_avx2(theta) };
        }
        self.forward_body(theta)
    }

    /// [`Batch::forward`] compiled for AVX2 (see [`Batch::value_grad_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_avx2(&mut self, theta: &[f64]) -> f64 {
        self.forward_body(theta)
    }

    #[inline(always)]
    fn forward_body(&mut self, theta: &[f64]) -> f64 {
        let h = self.hidden;
        let (w1a, w2at) = layers(theta, h);
        // Z = W1a · Xa into the first H rows of A (the ones row stays untouched).
        self.a.rows_mut(0, h).gemm(1.0, &w1a, &self.x, 0.0);
        for col in self.a.as_mut_slice().chunks_exact_mut(h + 1) {
            for v in &mut col[..h] {
                *v = tanh(*v);
            }
        }
        // Yᵀ = Aaᵀ · W2aᵀ, then the residual.
        self.r.gemm_tr(1.0, &self.a, &w2at, 0.0);
        self.r -= &self.t;
        self.r.norm_squared() / self.r.len() as f64
    }

    /// Gradient of the MSE of the last [`Batch::forward`] at the same `theta`, into `grad`.
    #[inline(always)]
    fn backward(&mut self, theta: &[f64], grad: &mut [f64]) {
        let h = self.hidden;
        let n = self.r.nrows();
        self.r *= 2.0 / self.r.len() as f64;
        let (g1, g2) = grad.split_at_mut(layer1_len(h));
        // ∂/∂W2aᵀ = Aa · G.
        DMatrixViewMut::from_slice(g2, h + 1, OUTPUTS).gemm(1.0, &self.a, &self.r, 0.0);
        // dZ = (W2ᵀ · Gᵀ) ⊙ (1 − A²), fused per sample.
        let w2 = &theta[layer1_len(h)..];
        let (w2x, rest) = w2.split_at(h + 1);
        let (w2y, w2z) = rest.split_at(h + 1);
        let (w2x, w2y, w2z) = (&w2x[..h], &w2y[..h], &w2z[..h]);
        let r = self.r.as_slice();
        let (rx, rest) = r.split_at(n);
        let (ry, rz) = rest.split_at(n);
        let cols = self
            .dz
            .as_mut_slice()
            .chunks_exact_mut(h)
            .zip(self.a.as_slice().chunks_exact(h + 1));
        for (j, (dz, a)) in cols.enumerate() {
            let (gx, gy, gz) = (rx[j], ry[j], rz[j]);
            let terms = dz.iter_mut().zip(&a[..h]).zip(w2x).zip(w2y).zip(w2z);
            for ((((d, &a), &wx), &wy), &wz) in terms {
                *d = (wx * gx + wy * gy + wz * gz) * (1.0 - a * a);
            }
        }
        // ∂/∂W1a = dZ · Xaᵀ.
        DMatrixViewMut::from_slice(g1, h, INPUTS + 1).gemm(1.0, &self.dz, &self.xt, 0.0);
    }

    /// Loss and gradient at `theta`.
    fn value_grad(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.value_grad_avx2(theta, grad) };
        }
        self.value_grad_body(theta, grad)
    }

    /// [`Batch::value_grad`] compiled for AVX2, chosen at run time. Two thirds of the training
    /// time were the hidden layer's `tanh` and the element-wise loops around the matrix
    /// products, which the x86-64 baseline build runs two lanes wide (SSE2); the products
    /// themselves already dispatch at run time (matrixmultiply). The arithmetic is the same
    /// IEEE operations in the same order (Rust never contracts `a * b + c` into an FMA), so the
    /// results are bit-identical to the baseline build's; only the vector width differs.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn value_grad_avx2(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        self.value_grad_body(theta, grad)
    }

    #[inline(always)]
    fn value_grad_body(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        let f = self.forward_body(theta);
        if f.is_finite() {
            self.backward(theta, grad);
        }
        f
    }

    /// Per-output RMS of the residuals of the last [`Batch::forward`], normalised units.
    fn residual_rms(&self) -> [f64; OUTPUTS] {
        let n = self.r.nrows() as f64;
        let mut out = [0.0; OUTPUTS];
        for (k, o) in out.iter_mut().enumerate() {
            *o = (self.r.column(k).norm_squared() / n).sqrt();
        }
        out
    }
}

/// L-BFGS curvature history: a ring of (s, y, ρ) pairs.
struct Lbfgs {
    s: Vec<DVector<f64>>,
    y: Vec<DVector<f64>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    /// Slot of the next pair.
    head: usize,
    len: usize,
}

impl Lbfgs {
    fn new(p: usize, m: usize) -> Self {
        Self {
            s: vec![DVector::zeros(p); m],
            y: vec![DVector::zeros(p); m],
            rho: vec![0.0; m],
            alpha: vec![0.0; m],
            head: 0,
            len: 0,
        }
    }

    fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Slot `k` steps back from the newest pair (k = 0 is the newest).
    fn slot(&self, k: usize) -> usize {
        let m = self.s.len();
        (self.head + m - 1 - k) % m
    }

    /// d = −H·g by the two-loop recursion (d = −g with an empty history).
    fn direction(&mut self, g: &DVector<f64>, d: &mut DVector<f64>) {
        d.copy_from(g);
        for k in 0..self.len {
            let i = self.slot(k);
            let a = self.rho[i] * self.s[i].dot(d);
            self.alpha[i] = a;
            d.axpy(-a, &self.y[i], 1.0);
        }
        if self.len > 0 {
            let i = self.slot(0);
            let gamma = 1.0 / (self.rho[i] * self.y[i].norm_squared());
            *d *= gamma;
        }
        for k in (0..self.len).rev() {
            let i = self.slot(k);
            let b = self.rho[i] * self.y[i].dot(d);
            d.axpy(self.alpha[i] - b, &self.s[i], 1.0);
        }
        d.neg_mut();
    }

    /// Records s = x₁ − x₀, y = g₁ − g₀ if the curvature sᵀy is safely positive.
    fn push(&mut self, x1: &DVector<f64>, x0: &DVector<f64>, g1: &DVector<f64>, g0: &DVector<f64>) {
        let i = self.head;
        self.s[i].copy_from(x1);
        self.s[i].axpy(-1.0, x0, 1.0);
        self.y[i].copy_from(g1);
        self.y[i].axpy(-1.0, g0, 1.0);
        let sy = self.s[i].dot(&self.y[i]);
        let scale = (self.s[i].norm_squared() * self.y[i].norm_squared()).sqrt();
        if sy > f64::EPSILON * scale && sy.is_finite() {
            self.rho[i] = 1.0 / sy;
            self.head = (self.head + 1) % self.s.len();
            self.len = (self.len + 1).min(self.s.len());
        }
    }
}

/// A point of the line function φ(α) = loss(θ + α·d).
#[derive(Debug, Clone, Copy)]
struct Point {
    alpha: f64,
    f: f64,
    /// φ'(α) = ∇loss(θ + α·d) · d.
    dphi: f64,
}

/// One strong-Wolfe line search along `d` from `theta`. Every evaluation writes its point and
/// gradient into `trial`/`grad`; on success they hold the accepted point.
struct LineSearch<'a> {
    batch: &'a mut Batch,
    theta: &'a DVector<f64>,
    d: &'a DVector<f64>,
    trial: &'a mut DVector<f64>,
    grad: &'a mut DVector<f64>,
    /// [`TrainOptions::weight_decay`].
    lambda: f64,
    f0: f64,
    dphi0: f64,
    evals: usize,
    /// α of the point currently in `trial`.
    last: f64,
}

impl LineSearch<'_> {
    fn eval(&mut self, alpha: f64) -> Point {
        self.trial.copy_from(self.theta);
        self.trial.axpy(alpha, self.d, 1.0);
        let f = objective(
            self.batch,
            self.trial.as_slice(),
            self.grad.as_mut_slice(),
            self.lambda,
        );
        self.evals += 1;
        self.last = alpha;
        let dphi = if f.is_finite() {
            self.grad.dot(self.d)
        } else {
            f64::NAN
        };
        Point { alpha, f, dphi }
    }

    fn armijo(&self, p: &Point) -> bool {
        p.f.is_finite() && p.f <= self.f0 + WOLFE_C1 * p.alpha * self.dphi0
    }

    fn curvature(&self, p: &Point) -> bool {
        p.dphi.abs() <= -WOLFE_C2 * self.dphi0
    }

    /// Makes `trial`/`grad` hold point `p` (re-evaluating if needed) and returns it.
    fn settle(&mut self, p: Point) -> Option<Point> {
        if self.last == p.alpha {
            Some(p)
        } else {
            let q = self.eval(p.alpha);
            q.f.is_finite().then_some(q)
        }
    }

    /// Nocedal & Wright algorithm 3.5. Returns the accepted point, or `None` if no step with
    /// sufficient decrease was found.
    fn run(&mut self, alpha0: f64) -> Option<Point> {
        let mut prev = Point {
            alpha: 0.0,
            f: self.f0,
            dphi: self.dphi0,
        };
        let mut alpha = alpha0;
        while self.evals < MAX_LINE_EVALS {
            let cur = self.eval(alpha);
            if !self.armijo(&cur) || (prev.alpha > 0.0 && cur.f >= prev.f) {
                return self.zoom(prev, cur);
            }
            if self.curvature(&cur) {
                return Some(cur);
            }
            if cur.dphi >= 0.0 {
                return self.zoom(cur, prev);
            }
            prev = cur;
            alpha = (alpha * EXPAND).min(MAX_STEP);
            if prev.alpha >= MAX_STEP {
                break;
            }
        }
        // Out of evaluations while still descending: take the last sufficient-decrease point.
        if prev.alpha > 0.0 {
            self.settle(prev)
        } else {
            None
        }
    }

    /// Nocedal & Wright algorithm 3.6: `lo` satisfies sufficient decrease and has the lowest
    /// loss seen; the bracket [lo, hi] contains a strong-Wolfe point.
    fn zoom(&mut self, mut lo: Point, mut hi: Point) -> Option<Point> {
        while self.evals < MAX_LINE_EVALS {
            let width = hi.alpha - lo.alpha;
            if width.abs() <= f64::EPSILON * lo.alpha.abs().max(hi.alpha.abs()) {
                break;
            }
            let alpha = lo.alpha + width * interpolate(&lo, &hi);
            let cur = self.eval(alpha);
            if !self.armijo(&cur) || cur.f >= lo.f {
                hi = cur;
            } else {
                if self.curvature(&cur) {
                    return Some(cur);
                }
                if cur.dphi * (hi.alpha - lo.alpha) >= 0.0 {
                    hi = lo;
                }
                lo = cur;
            }
        }
        if lo.alpha > 0.0 {
            self.settle(lo)
        } else {
            None
        }
    }
}

/// Position in [0.1, 0.9] (as a fraction of hi − lo, from lo) of the minimiser of the cubic
/// Hermite interpolant of φ on the bracket; bisection-like fallbacks when it is undefined.
fn interpolate(lo: &Point, hi: &Point) -> f64 {
    if !(hi.f.is_finite() && hi.dphi.is_finite()) {
        // The far end overflowed: shrink hard towards lo.
        return 0.1;
    }
    let (a0, a1) = (lo.alpha, hi.alpha);
    let d1 = lo.dphi + hi.dphi - 3.0 * (lo.f - hi.f) / (a0 - a1);
    let disc = d1 * d1 - lo.dphi * hi.dphi;
    let t = if disc >= 0.0 {
        let d2 = (a1 - a0).signum() * disc.sqrt();
        let a = a1 - (a1 - a0) * (hi.dphi + d2 - d1) / (hi.dphi - lo.dphi + 2.0 * d2);
        (a - a0) / (a1 - a0)
    } else {
        0.5
    };
    if t.is_finite() {
        t.clamp(0.1, 0.9)
    } else {
        0.5
    }
}

/// Runs L-BFGS on `train` from `theta` (updated in place). Returns the iterations run and the
/// final training MSE.
fn minimise(
    train: &mut Batch,
    validation: &mut Batch,
    theta: &mut DVector<f64>,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(usize, f64), TrainError> {
    let p = theta.len();
    let total = opts.iterations;
    let every = (total / 100).max(1);
    let mut g = DVector::zeros(p);
    let mut d = DVector::zeros(p);
    let mut trial = DVector::zeros(p);
    let mut trial_g = DVector::zeros(p);
    let mut history = Lbfgs::new(p, LBFGS_HISTORY);

    let lambda = opts.weight_decay;
    let h = train.hidden;
    // `f` is the objective (MSE + weight penalty); the training MSE is f minus the penalty.
    let mut f = objective(train, theta.as_slice(), g.as_mut_slice(), lambda);
    if !f.is_finite() {
        return Err(TrainError::NonFiniteLoss { iteration: 0 });
    }
    let mse = |f: f64, theta: &DVector<f64>| f - weight_penalty(theta.as_slice(), h, lambda);
    let mut report = |it: usize, f: f64, theta: &DVector<f64>, validation: &mut Batch| {
        progress(Progress {
            iteration: it,
            total,
            train_mse: mse(f, theta),
            validation_mse: validation.forward(theta.as_slice()),
        });
    };

    let mut run = 0;
    let mut last_report = None;
    let (mut stall_f, mut stall_it) = (f, 0);
    for it in 1..=total {
        if g.norm() < GRADIENT_TOLERANCE {
            break;
        }
        let mut accepted = None;
        // First with the L-BFGS direction, then (if that fails) plain steepest descent.
        for _attempt in 0..2 {
            history.direction(&g, &mut d);
            let mut dphi0 = g.dot(&d);
            if !(dphi0 < 0.0 && dphi0.is_finite()) {
                history.reset();
                history.direction(&g, &mut d);
                dphi0 = g.dot(&d);
            }
            let alpha0 = if history.is_empty() {
                (1.0 / d.norm()).min(1.0)
            } else {
                1.0
            };
            let mut search = LineSearch {
                batch: train,
                theta,
                d: &d,
                trial: &mut trial,
                grad: &mut trial_g,
                lambda,
                f0: f,
                dphi0,
                evals: 0,
                last: f64::NAN,
            };
            accepted = search.run(alpha0);
            if accepted.is_some() || history.is_empty() {
                break;
            }
            history.reset();
        }
        let Some(point) = accepted else {
            // Not even steepest descent decreases the loss: converged to rounding level.
            break;
        };
        if !point.f.is_finite() {
            return Err(TrainError::NonFiniteLoss { iteration: it });
        }
        std::mem::swap(theta, &mut trial);
        std::mem::swap(&mut g, &mut trial_g);
        history.push(theta, &trial, &g, &trial_g);
        f = point.f;
        run = it;

        if it % every == 0 || it == total {
            report(it, f, theta, validation);
            last_report = Some(it);
        }
        if stall_f - f > STALL_RELATIVE * stall_f {
            (stall_f, stall_it) = (f, it);
        } else if it - stall_it >= STALL_WINDOW {
            break;
        }
    }
    if last_report != Some(run) {
        report(run, f, theta, validation);
    }
    Ok((run, mse(f, theta)))
}

#[cfg(test)]
mod tests;

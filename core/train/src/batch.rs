//! The loss and its gradient: the parameter layout, one normalised data set with the work
//! buffers of its forward and backward passes ([`Batch`]), the training set split into a fixed
//! number of shards evaluated on up to as many threads ([`Sharded`]), and the weight-decay term
//! ([`objective`]).

use super::Normalisation;
use crate::samples::Sample;
use handeye_control::network::fast_tanh as tanh;
use handeye_control::network::{INPUTS, OUTPUTS};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};

/// Parameter vector layout: `[W1a | W2aᵀ]`, both column-major, where
/// `W1a = [W1 b1]` is H × (9 + 1) and `W2aᵀ = [W2 b2]ᵀ` is (H + 1) × 3. With a row of ones
/// appended to the inputs and to the hidden activations, the biases are ordinary weights and
/// their gradients fall out of the same matrix products.
pub(super) fn layer1_len(h: usize) -> usize {
    h * (INPUTS + 1)
}

/// Total number of parameters, 13·H + 3.
pub(super) fn parameter_count(h: usize) -> usize {
    layer1_len(h) + (h + 1) * OUTPUTS
}

/// Views of the two layers inside a parameter vector.
pub(super) fn layers(theta: &[f64], h: usize) -> (DMatrixView<'_, f64>, DMatrixView<'_, f64>) {
    let (p1, p2) = theta.split_at(layer1_len(h));
    (
        DMatrixView::from_slice(p1, h, INPUTS + 1),
        DMatrixView::from_slice(p2, h + 1, OUTPUTS),
    )
}

/// Indices of the weights (not the biases) in a parameter vector: layer 1 is H × (9 + 1)
/// column-major with the biases last; layer 2 is (H + 1) × 3 column-major with the biases in
/// the last row.
pub(super) fn weight_indices(h: usize) -> impl Iterator<Item = usize> {
    let l1 = layer1_len(h);
    (0..h * INPUTS).chain((0..OUTPUTS).flat_map(move |k| (0..h).map(move |i| l1 + k * (h + 1) + i)))
}

/// The L2 weight-decay term of [`TrainOptions::weight_decay`], (λ/2)·Σw² over the weights.
pub(super) fn weight_penalty(theta: &[f64], h: usize, lambda: f64) -> f64 {
    if lambda == 0.0 {
        return 0.0;
    }
    0.5 * lambda * weight_indices(h).map(|i| theta[i] * theta[i]).sum::<f64>()
}

/// One normalised data set (samples are columns) with every work buffer of the passes.
pub(super) struct Batch {
    pub(super) hidden: usize,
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
    pub(super) fn new(set: &[&Sample], norm: &Normalisation, h: usize) -> Self {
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
    pub(super) fn forward(&mut self, theta: &[f64]) -> f64 {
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
    pub(super) fn value_grad(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        // Run-time dispatch exists only on x86-64; other targets (aarch64) run the body as
        // compiled for their baseline (NEON is part of the aarch64 baseline).
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F (checked just above).
                return unsafe { self.value_grad_avx512(theta, grad) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.value_grad_avx2(theta, grad) };
            }
        }
        self.value_grad_body(theta, grad)
    }

    /// [`Batch::value_grad`] compiled for AVX-512F: eight lanes for the `tanh` and the
    /// element-wise loops (the division stays as costly per lane); same operations in the same
    /// order, so bit-identical results (checked with `cmp` on the weights file: 14 % faster on
    /// the development VM, 2.51 s against 2.91 s for 5000 iterations at the paper's scale).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn value_grad_avx512(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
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
    pub(super) fn residual_rms(&self) -> [f64; OUTPUTS] {
        let n = self.r.nrows() as f64;
        let mut out = [0.0; OUTPUTS];
        for (k, o) in out.iter_mut().enumerate() {
            *o = (self.r.column(k).norm_squared() / n).sqrt();
        }
        out
    }
}

/// The training set as [`TRAIN_SHARDS`](super::TRAIN_SHARDS) contiguous shards (fewer when
/// there are fewer samples), each a [`Batch`] with its own buffers and gradient. The loss is the
/// sample-weighted mean of the shards' MSEs and the gradient likewise, combined in shard order,
/// so the result depends on the shard count (fixed) and never on the number of threads: the
/// same samples and options give bit-identical weights with 1 thread or many.
pub(super) struct Sharded {
    pub(super) hidden: usize,
    shards: Vec<Batch>,
    /// Per shard: its share of the samples, n_i / N.
    share: Vec<f64>,
    /// Per shard: its MSE and gradient of the last evaluation.
    value: Vec<f64>,
    grads: Vec<Vec<f64>>,
    /// Threads evaluating the shards; None: the caller's thread only.
    pool: Option<rayon::ThreadPool>,
}

impl Sharded {
    /// Splits `set` into `shards` (≥ 1) contiguous parts evaluated on up to `threads` (≥ 1)
    /// threads.
    pub(super) fn new(
        set: &[&Sample],
        norm: &Normalisation,
        h: usize,
        shards: usize,
        threads: usize,
    ) -> Self {
        let n = set.len();
        let k = shards.clamp(1, n.max(1));
        let shards: Vec<Batch> = (0..k)
            .map(|i| Batch::new(&set[i * n / k..(i + 1) * n / k], norm, h))
            .collect();
        let share = shards
            .iter()
            .map(|b| b.r.nrows() as f64 / n as f64)
            .collect();
        let p = parameter_count(h);
        Self {
            hidden: h,
            grads: vec![vec![0.0; p]; k],
            value: vec![0.0; k],
            share,
            // Without a pool (one thread, or a pool that cannot start) the shards run in turn
            // on the caller's thread, with the same result.
            pool: (threads.clamp(1, k) > 1)
                .then(|| {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(threads.clamp(1, k))
                        .thread_name(|i| format!("train-{i}"))
                        .build()
                        .ok()
                })
                .flatten(),
            shards,
        }
    }

    /// Training MSE and its gradient at `theta`.
    pub(super) fn value_grad(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        let run = |((b, g), v): ((&mut Batch, &mut Vec<f64>), &mut f64)| {
            *v = b.value_grad(theta, g);
        };
        let Self {
            shards,
            grads,
            value,
            pool,
            ..
        } = self;
        match pool {
            None => shards
                .iter_mut()
                .zip(grads.iter_mut())
                .zip(value.iter_mut())
                .for_each(run),
            Some(pool) => pool.install(|| {
                use rayon::prelude::*;
                shards
                    .par_iter_mut()
                    .zip(grads.par_iter_mut())
                    .zip(value.par_iter_mut())
                    .for_each(run)
            }),
        }
        let mut f = 0.0;
        grad.fill(0.0);
        for ((v, g), w) in self.value.iter().zip(&self.grads).zip(&self.share) {
            f += w * v;
            for (a, b) in grad.iter_mut().zip(g) {
                *a += w * b;
            }
        }
        f
    }
}

/// The optimised objective at `theta`: the training MSE plus [`weight_penalty`], with its
/// gradient in `grad`. λ = 0 is the MSE alone, bit for bit.
pub(super) fn objective(batch: &mut Sharded, theta: &[f64], grad: &mut [f64], lambda: f64) -> f64 {
    let f = batch.value_grad(theta, grad);
    if lambda == 0.0 || !f.is_finite() {
        return f;
    }
    for i in weight_indices(batch.hidden) {
        grad[i] += lambda * theta[i];
    }
    f + weight_penalty(theta, batch.hidden, lambda)
}

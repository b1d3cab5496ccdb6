//! The loss and its gradient: the parameter layout, one normalised data set with the work
//! buffers of its forward and backward passes ([`Batch`]), the training set split into a fixed
//! number of shards evaluated on up to as many threads ([`Sharded`]), and the weight-decay term
//! ([`objective`]).

use super::Normalisation;
use crate::samples::Sample;
use crate::twice::Twice;
use handeye_control::network::lanes::{tanh, Lanes, Pair};
#[cfg(target_arch = "x86_64")]
use handeye_control::network::lanes::{Avx2, Avx512};
use handeye_control::network::{Simd, INPUTS, OUTPUTS};
use nalgebra::DMatrixView;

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

/// Logical lanes of every path: each sum over samples (the loss, every gradient entry) is
/// accumulated in this many lanes, lane l taking the samples l, l + 8, l + 16, … in order, and
/// the lanes are then summed in one fixed tree ([`sum_lanes`]). A path with fewer physical
/// lanes (AVX2: 4, NEON and portable: 2) runs each block of 8 samples as 2 or 4 sub-blocks with
/// their own accumulators, so every sample and every lane sees the same operations in the same
/// order on every path: the FMA paths (avx512, avx2, neon) give bit-identical results. The
/// samples are padded to a multiple of this.
const LANES: usize = 8;

/// The sum of the [`LANES`] logical lanes held in `S` vectors of `V::N` lanes (`v[j]` holds
/// lanes j·N … j·N + N − 1), in the tree of the 8-lane path: halves added lane-wise until one
/// vector is left, then its pairwise [`Lanes::sum`], i.e. ((l0+l4) + (l2+l6)) + ((l1+l5) +
/// (l3+l7)).
///
/// # Safety
/// The CPU runs `V`'s features.
#[inline(always)]
unsafe fn sum_lanes<V: Lanes, const S: usize>(mut v: [V; S]) -> f64 {
    assert!(S * V::N == LANES);
    let mut n = S;
    unsafe {
        while n > 1 {
            n /= 2;
            for i in 0..n {
                v[i] = v[i].add(v[i + n]);
            }
        }
        v[0].sum()
    }
}

/// One normalised data set, stored sample-minor (for each input, output and hidden unit, its
/// values over the samples are contiguous), with every work buffer of the passes.
///
/// Both passes are vectorised across samples, [`Lanes::N`] at a time, so every operation runs
/// full width whatever H is: the forward pass computes, per block of samples, every hidden
/// unit's pre-activation (9 multiply-adds with broadcast weights), its `tanh` and its share of
/// the three outputs, with the block's inputs and outputs held in registers; the backward pass
/// walks the hidden units and, for each, sweeps the samples with the unit's 13 gradient entries
/// in register accumulators. Padding samples have zero inputs and a zero mask, so they add
/// nothing to the loss or the gradient.
pub(super) struct Batch {
    pub(super) hidden: usize,
    /// Real samples.
    n: usize,
    /// Samples including padding, a multiple of [`LANES`].
    np: usize,
    /// 9 × np normalised inputs.
    x: Vec<f64>,
    /// 3 × np normalised targets.
    t: Vec<f64>,
    /// np: 1 for a real sample, 0 for padding.
    mask: Vec<f64>,
    /// H × np hidden activations of the last forward pass.
    a: Vec<f64>,
    /// 3 × np residuals (prediction − target, 0 for padding) of the last forward pass.
    r: Vec<f64>,
    /// The code path ([`Simd::selected`] when built).
    simd: Simd,
}

impl Batch {
    pub(super) fn new(set: &[&Sample], norm: &Normalisation, h: usize, simd: Simd) -> Self {
        let n = set.len();
        let np = n.div_ceil(LANES).max(1) * LANES;
        let mut x = vec![0.0; INPUTS * np];
        let mut t = vec![0.0; OUTPUTS * np];
        let mut mask = vec![0.0; np];
        for (j, s) in set.iter().enumerate() {
            for i in 0..INPUTS {
                x[i * np + j] = (s.input[i] - norm.in_mean[i]) / norm.in_scale[i];
            }
            for k in 0..OUTPUTS {
                t[k * np + j] = (s.output[k] - norm.out_mean[k]) / norm.out_scale[k];
            }
            mask[j] = 1.0;
        }
        Self {
            hidden: h,
            n,
            np,
            x,
            t,
            mask,
            a: vec![0.0; h * np],
            r: vec![0.0; OUTPUTS * np],
            simd: if simd.supported() {
                simd
            } else {
                Simd::Portable
            },
        }
    }

    /// Real samples in this batch.
    pub(super) fn len(&self) -> usize {
        self.n
    }

    /// Forward pass over the whole batch; leaves activations and residuals, returns the MSE.
    pub(super) fn forward(&mut self, theta: &[f64]) -> f64 {
        match self.simd {
            // SAFETY: `simd` is a path this CPU supports (checked in `new`).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => unsafe { self.forward_avx512(theta) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2Fma => unsafe { self.forward_avx2(theta) },
            // SAFETY: the aarch64 baseline has NEON and FMA; `Pair` needs nothing more.
            #[cfg(target_arch = "aarch64")]
            Simd::Neon => unsafe { self.forward_body::<Twice<Pair<true>>, 2>(theta) },
            // SAFETY: `Pair<false>` needs no CPU feature.
            _ => unsafe { self.forward_body::<Twice<Pair<false>>, 2>(theta) },
        }
    }

    /// Loss and gradient at `theta`.
    ///
    /// The forward pass runs the paths of fewer than 8 physical lanes two vectors at a time
    /// ([`Twice`]: more independent work per `tanh`; 7 % faster on the AVX2 path and 8-11 % on the
    /// portable one than one vector, measured on M1; NEON does the same, unmeasured), the
    /// backward pass one vector at a time (two vectors need 26 accumulators, more than AVX2's 16
    /// registers: about 12 % slower).
    pub(super) fn value_grad(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        match self.simd {
            // SAFETY: `simd` is a path this CPU supports (checked in `new`).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => unsafe { self.value_grad_avx512(theta, grad) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2Fma => unsafe { self.value_grad_avx2(theta, grad) },
            // SAFETY: the aarch64 baseline has NEON and FMA; `Pair` needs nothing more.
            #[cfg(target_arch = "aarch64")]
            Simd::Neon => unsafe {
                self.value_grad_body::<Twice<Pair<true>>, 2, Pair<true>, 4>(theta, grad)
            },
            // SAFETY: `Pair<false>` needs no CPU feature.
            _ => unsafe {
                self.value_grad_body::<Twice<Pair<false>>, 2, Pair<false>, 4>(theta, grad)
            },
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn forward_avx512(&mut self, theta: &[f64]) -> f64 {
        unsafe { self.forward_body::<Avx512, 1>(theta) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&mut self, theta: &[f64]) -> f64 {
        unsafe { self.forward_body::<Twice<Avx2>, 1>(theta) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn value_grad_avx512(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        unsafe { self.value_grad_body::<Avx512, 1, Avx512, 1>(theta, grad) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn value_grad_avx2(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        unsafe { self.value_grad_body::<Twice<Avx2>, 1, Avx2, 2>(theta, grad) }
    }

    /// The forward pass on `F` in `FS` sub-blocks per block of [`LANES`] samples, the backward
    /// pass on `B` in `BS` (the same path's lanes, one or two vectors at a time: the results do
    /// not depend on the choice).
    ///
    /// # Safety
    /// The CPU runs `F`'s and `B`'s features.
    #[inline(always)]
    unsafe fn value_grad_body<F: Lanes, const FS: usize, B: Lanes, const BS: usize>(
        &mut self,
        theta: &[f64],
        grad: &mut [f64],
    ) -> f64 {
        let f = unsafe { self.forward_body::<F, FS>(theta) };
        if f.is_finite() {
            unsafe { self.backward_body::<B, BS>(theta, grad) };
        }
        f
    }

    /// # Safety
    /// The CPU runs `V`'s features.
    #[inline(always)]
    unsafe fn forward_body<V: Lanes, const S: usize>(&mut self, theta: &[f64]) -> f64 {
        let (h, np) = (self.hidden, self.np);
        assert!(S * V::N == LANES);
        assert!(theta.len() == parameter_count(h) && np.is_multiple_of(LANES));
        assert!(self.x.len() == INPUTS * np && self.a.len() == h * np);
        assert!(self.t.len() == OUTPUTS * np && self.r.len() == OUTPUTS * np);
        let (w1, w2) = theta.split_at(layer1_len(h));
        let (x, t, m) = (self.x.as_ptr(), self.t.as_ptr(), self.mask.as_ptr());
        let (a, r) = (self.a.as_mut_ptr(), self.r.as_mut_ptr());
        // SAFETY (all pointer arithmetic below): b + V::N ≤ np, k < h, i < 9, o < 3, and the
        // buffers hold 9, h and 3 rows of np values (asserted above); theta's indices are
        // within its layout (`layers`).
        unsafe {
            let s = V::splat;
            // Sub-block j of every block of LANES samples accumulates into loss[j].
            let mut loss = [s(0.0); S];
            let mut b8 = 0;
            while b8 < np {
                for (j, lj) in loss.iter_mut().enumerate() {
                    let b = b8 + j * V::N;
                    let mut xs = [s(0.0); INPUTS];
                    for (i, xi) in xs.iter_mut().enumerate() {
                        *xi = V::load(x.add(i * np + b));
                    }
                    let mut y: [V; OUTPUTS] = std::array::from_fn(|o| s(w2[o * (h + 1) + h]));
                    for k in 0..h {
                        let mut z = s(w1[INPUTS * h + k]);
                        for (i, &xi) in xs.iter().enumerate() {
                            z = s(w1[i * h + k]).madd(xi, z);
                        }
                        let ak = tanh(z);
                        ak.store(a.add(k * np + b));
                        for (o, yo) in y.iter_mut().enumerate() {
                            *yo = s(w2[o * (h + 1) + k]).madd(ak, *yo);
                        }
                    }
                    let mb = V::load(m.add(b));
                    for (o, yo) in y.iter().enumerate() {
                        let d = yo.sub(V::load(t.add(o * np + b))).mul(mb);
                        d.store(r.add(o * np + b));
                        *lj = d.madd(d, *lj);
                    }
                }
                b8 += LANES;
            }
            sum_lanes(loss) / (self.n * OUTPUTS) as f64
        }
    }

    /// Gradient of the MSE of the last forward pass at the same `theta`, into `grad`.
    ///
    /// # Safety
    /// The CPU runs `V`'s features.
    #[inline(always)]
    unsafe fn backward_body<V: Lanes, const S: usize>(&mut self, theta: &[f64], grad: &mut [f64]) {
        let (h, np) = (self.hidden, self.np);
        let l1 = layer1_len(h);
        assert!(theta.len() == parameter_count(h) && grad.len() == theta.len());
        assert!(np.is_multiple_of(LANES) && self.a.len() == h * np && self.r.len() == OUTPUTS * np);
        let w2 = &theta[l1..];
        let scale = 2.0 / (self.n * OUTPUTS) as f64;
        assert!(S * V::N == LANES);
        let (x, a, r) = (self.x.as_ptr(), self.a.as_ptr(), self.r.as_ptr());
        // SAFETY (all pointer arithmetic below): as in `forward_body`.
        unsafe {
            let s = V::splat;
            // Output biases: the summed residuals. Each sum is LANES logical lanes: sub-block
            // j of every block of LANES samples is swept into its own accumulators.
            for o in 0..OUTPUTS {
                let mut acc = [s(0.0); S];
                for (j, aj) in acc.iter_mut().enumerate() {
                    let mut b = j * V::N;
                    while b < np {
                        *aj = aj.add(V::load(r.add(o * np + b)));
                        b += LANES;
                    }
                }
                grad[l1 + o * (h + 1) + h] = scale * sum_lanes(acc);
            }
            for k in 0..h {
                let w: [V; OUTPUTS] = std::array::from_fn(|o| s(w2[o * (h + 1) + k]));
                let mut g1s = [[s(0.0); INPUTS + 1]; S];
                let mut g2s = [[s(0.0); OUTPUTS]; S];
                for j in 0..S {
                    // One sweep per sub-block keeps only 13 accumulators live (AVX2 has 16
                    // registers); a unit's rows are in L1 for the next sweep.
                    let mut g1 = [s(0.0); INPUTS + 1];
                    let mut g2 = [s(0.0); OUTPUTS];
                    let mut b = j * V::N;
                    while b < np {
                        let ak = V::load(a.add(k * np + b));
                        let g: [V; OUTPUTS] = std::array::from_fn(|o| V::load(r.add(o * np + b)));
                        for (g2o, go) in g2.iter_mut().zip(&g) {
                            *g2o = go.madd(ak, *g2o);
                        }
                        // dz = (W2ᵀ · g) ⊙ (1 − a²)
                        let back = w[2].madd(g[2], w[1].madd(g[1], w[0].mul(g[0])));
                        let dz = back.mul(s(1.0).sub(ak.mul(ak)));
                        for (i, g1i) in g1[..INPUTS].iter_mut().enumerate() {
                            *g1i = dz.madd(V::load(x.add(i * np + b)), *g1i);
                        }
                        g1[INPUTS] = g1[INPUTS].add(dz);
                        b += LANES;
                    }
                    g1s[j] = g1;
                    g2s[j] = g2;
                }
                for i in 0..=INPUTS {
                    grad[i * h + k] = scale * sum_lanes::<V, S>(std::array::from_fn(|j| g1s[j][i]));
                }
                for o in 0..OUTPUTS {
                    let g = sum_lanes::<V, S>(std::array::from_fn(|j| g2s[j][o]));
                    grad[l1 + o * (h + 1) + k] = scale * g;
                }
            }
        }
    }

    /// Per-output RMS of the residuals of the last [`Batch::forward`], normalised units.
    pub(super) fn residual_rms(&self) -> [f64; OUTPUTS] {
        let n = self.n as f64;
        std::array::from_fn(|o| {
            let r = &self.r[o * self.np..(o + 1) * self.np];
            (r.iter().map(|v| v * v).sum::<f64>() / n).sqrt()
        })
    }
}

/// Floating-point operations of one loss-and-gradient evaluation of [`Batch::value_grad`] over
/// `n` samples with `h` hidden units, as the passes above execute them (a fused multiply-add
/// counts 2; the comparisons, sign and exponent bit operations of the `tanh` count 0):
/// per sample and hidden unit 24 in the forward products, [`TANH_FLOPS`] in the `tanh` and 33
/// in the backward pass; per sample and output 4 in the residual and loss and 1 in the output
/// bias gradient.
pub fn pass_flops(n: usize, h: usize) -> u64 {
    let (n, h) = (n as u64, h as u64);
    n * h * (24 + TANH_FLOPS + 33) + n * OUTPUTS as u64 * 5
}

/// Floating-point operations of one `tanh` of [`tanh`] (see [`pass_flops`]): 1 multiply, 12
/// fused multiply-adds, 3 multiplies, 4 adds or subtracts, 1 multiply by 2^k, 2 adds and a
/// division.
pub const TANH_FLOPS: u64 = 1 + 2 + 1 + 1 + 4 + 3 + 1 + 12 + 10 + 1 + 3;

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
    /// Evaluations so far ([`Sharded::value_grad`] calls).
    pub(super) evaluations: usize,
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
        simd: Simd,
    ) -> Self {
        let n = set.len();
        let k = shards.clamp(1, n.max(1));
        let shards: Vec<Batch> = (0..k)
            .map(|i| Batch::new(&set[i * n / k..(i + 1) * n / k], norm, h, simd))
            .collect();
        let share = shards.iter().map(|b| b.len() as f64 / n as f64).collect();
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
            evaluations: 0,
        }
    }

    /// Training MSE and its gradient at `theta`.
    pub(super) fn value_grad(&mut self, theta: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluations += 1;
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

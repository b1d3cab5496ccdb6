//! The inference kernel: the network's weights in the layout the forward pass wants, prepared
//! once at load time, and the forward pass compiled once per [`Simd`] path.
//!
//! Layout: the hidden units are padded to a multiple of [`LANES`] (padding weights and biases
//! are zero, so a padding unit computes tanh(0) = 0 and adds 0 · 0 to every output). The first
//! layer is stored input-major (column `i` of W1, H weights, contiguous), the second output-major
//! (row `o` of W2). The pass walks the hidden units [`LANES`] at a time: 9 multiply-adds of a
//! weight column slice with a broadcast input, the `tanh`, and 3 multiply-adds into per-lane
//! output accumulators, all in registers; nothing is written to memory but the three outputs.
//!
//! The paths differ in the vector width (so in the order of the output layer's sums) and in
//! fusing multiply-adds (all but the portable path); each agrees with a scalar reference within
//! the tolerance that `network/tests.rs` checks and docs/performance.md states.

use super::lanes::{tanh, Lanes, Pair};
#[cfg(target_arch = "x86_64")]
use super::lanes::{Avx2, Avx512};
use super::simd::Simd;
use super::{madd, INPUTS, OUTPUTS};
use nalgebra::{DMatrix, DVector};

/// The hidden units are padded to a multiple of this (the widest path's lanes).
pub(super) const LANES: usize = 8;

/// The network prepared for one code path.
#[derive(Debug, Clone)]
pub(super) struct Kernel {
    path: Simd,
    /// Hidden units rounded up to a multiple of [`LANES`].
    padded: usize,
    in_mean: [f64; INPUTS],
    in_scale: [f64; INPUTS],
    /// INPUTS × padded, input-major.
    w1: Vec<f64>,
    /// padded.
    b1: Vec<f64>,
    /// OUTPUTS × padded, output-major.
    w2: Vec<f64>,
    b2: [f64; OUTPUTS],
    out_scale: [f64; OUTPUTS],
    out_mean: [f64; OUTPUTS],
}

impl Kernel {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        path: Simd,
        in_mean: &DVector<f64>,
        in_scale: &DVector<f64>,
        out_mean: &DVector<f64>,
        out_scale: &DVector<f64>,
        w1: &DMatrix<f64>,
        b1: &DVector<f64>,
        w2: &DMatrix<f64>,
        b2: &DVector<f64>,
    ) -> Self {
        let hidden = w1.nrows();
        let padded = hidden.div_ceil(LANES) * LANES;
        let mut pw1 = vec![0.0; INPUTS * padded];
        let mut pb1 = vec![0.0; padded];
        let mut pw2 = vec![0.0; OUTPUTS * padded];
        for k in 0..hidden {
            for i in 0..INPUTS {
                pw1[i * padded + k] = w1[(k, i)];
            }
            pb1[k] = b1[k];
            for o in 0..OUTPUTS {
                pw2[o * padded + k] = w2[(o, k)];
            }
        }
        let arr = |v: &DVector<f64>| -> [f64; OUTPUTS] { std::array::from_fn(|i| v[i]) };
        let path = if path.supported() {
            path
        } else {
            Simd::Portable
        };
        Self {
            path,
            padded,
            in_mean: std::array::from_fn(|i| in_mean[i]),
            in_scale: std::array::from_fn(|i| in_scale[i]),
            w1: pw1,
            b1: pb1,
            w2: pw2,
            b2: arr(b2),
            out_scale: arr(out_scale),
            out_mean: arr(out_mean),
        }
    }

    pub(super) fn path(&self) -> Simd {
        self.path
    }

    /// Caller checked `path.supported()`.
    pub(super) fn set_path(&mut self, path: Simd) {
        debug_assert!(path.supported());
        self.path = path;
    }

    /// The forward pass on the selected path, raw inputs to physical outputs.
    #[inline]
    pub(super) fn run(&self, x: &[f64; INPUTS]) -> [f64; OUTPUTS] {
        match self.path {
            // SAFETY: `path` is only ever a path this CPU supports (checked in `new` and by
            // `Mlp::set_simd`).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => unsafe { self.run_avx512(x) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2Fma => unsafe { self.run_avx2(x) },
            // SAFETY: NEON and FMA are the aarch64 baseline; `Pair` needs no CPU feature.
            #[cfg(target_arch = "aarch64")]
            Simd::Neon => unsafe { self.body::<Pair<true>>(x) },
            // SAFETY: `Pair<false>` needs no CPU feature.
            _ => unsafe { self.body::<Pair<false>>(x) },
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn run_avx512(&self, x: &[f64; INPUTS]) -> [f64; OUTPUTS] {
        unsafe { self.body::<Avx512>(x) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(&self, x: &[f64; INPUTS]) -> [f64; OUTPUTS] {
        unsafe { self.body::<Avx2>(x) }
    }

    /// The pass, `V::N` hidden units per step, everything in registers.
    ///
    /// # Safety
    /// The CPU runs `V`'s features (see [`Lanes`]).
    #[inline(always)]
    unsafe fn body<V: Lanes>(&self, input: &[f64; INPUTS]) -> [f64; OUTPUTS] {
        let p = self.padded;
        debug_assert!(
            p.is_multiple_of(V::N) && self.w1.len() == INPUTS * p && self.w2.len() == OUTPUTS * p
        );
        let mut xs = [unsafe { V::splat(0.0) }; INPUTS];
        for (i, x) in xs.iter_mut().enumerate() {
            *x = unsafe { V::splat((input[i] - self.in_mean[i]) / self.in_scale[i]) };
        }
        let (w1, b1, w2) = (self.w1.as_ptr(), self.b1.as_ptr(), self.w2.as_ptr());
        let mut acc = [unsafe { V::splat(0.0) }; OUTPUTS];
        let mut c = 0;
        while c < p {
            // SAFETY: c + V::N ≤ p, and every row of w1, w2 and b1 holds p values.
            unsafe {
                let mut z = V::load(b1.add(c));
                for (i, &x) in xs.iter().enumerate() {
                    z = V::load(w1.add(i * p + c)).madd(x, z);
                }
                let a = tanh(z);
                for (o, acc) in acc.iter_mut().enumerate() {
                    *acc = V::load(w2.add(o * p + c)).madd(a, *acc);
                }
            }
            c += V::N;
        }
        std::array::from_fn(|o| {
            // SAFETY: as for the loop.
            let s = unsafe { acc[o].sum() };
            madd::<false>(s + self.b2[o], self.out_scale[o], self.out_mean[o])
        })
    }
}

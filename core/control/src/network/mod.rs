//! The learned inverse visual mapping of eq. (5): an MLP with 9 inputs (s, V, ΔV), `H` tanh hidden
//! units and 3 linear outputs (ΔT_h), with input and output normalisation.
//!
//! Inference is allocation-free: [`Mlp::from_parts`] copies the weights into the layout the
//! kernel wants (`kernel.rs`: per input a column of H weights padded to a multiple of eight,
//! so the hidden layer, its `tanh` and the output layer run fused, eight hidden units at a
//! time, in vector registers), and [`Mlp::forward`] only reads them. The kernel is compiled
//! for AVX-512, for AVX2 + FMA and for the baseline, and chosen at run time ([`Simd`]); see
//! docs/performance.md for the accuracy each path keeps. The weights file format is JSON,
//! versioned, and validated on load; see `docs/method.md` ("Weights file").

//!
//! This file is the real-time part (the network and its forward pass); [`weights`] is the
//! offline part (the weights file: format, validation, loading and saving).

use nalgebra::{DMatrix, DVector};

mod kernel;
#[doc(hidden)]
pub mod lanes;
mod range;
mod simd;
mod weights;
use kernel::Kernel;
pub use range::{Extrapolation, PlanReach, TrainingRange, RANGE_UNKNOWN};
pub use simd::{Simd, SimdError, SIMD_ENV};
pub use weights::{TrainingInfo, WeightsError, WeightsFile};

/// Network input width: s (3), V (3), ΔV (3).
pub const INPUTS: usize = 9;
/// Network output width: ΔT_h (3).
pub const OUTPUTS: usize = 3;
/// The `format` string of a weights file.
pub const WEIGHTS_FORMAT: &str = "handeye-mlp";
/// The weights-file version this build reads and writes.
pub const WEIGHTS_VERSION: u32 = 1;
/// Upper bound on hidden units accepted from a file (keeps inference bounded).
pub const MAX_HIDDEN: usize = 1024;

/// tanh(x) to within a few 1e-16 (absolute) of `f64::tanh`, written so that the compiler
/// vectorises it: with libm's scalar tanh the activation loop is ~80 % of the training time and
/// most of an inference. Shared by training and inference so that both compute the same function.
///
/// tanh|x| = (1 − e) / (1 + e) with e = exp(−2|x|); exp by Cody–Waite reduction
/// (−2|x| = k·ln 2 + r, |r| ≤ ln 2 / 2), a degree-13 Taylor polynomial for exp(r) and 2^k built
/// from the exponent bits. For |x| ≥ 20, tanh rounds to ±1 in f64, so the argument is clamped
/// there. NaN propagates; the sign (including −0) is restored with `copysign`.
#[inline(always)]
pub fn fast_tanh(x: f64) -> f64 {
    tanh_impl::<false>(x)
}

/// [`fast_tanh`] with fused multiply-adds (one rounding per `a · b + c`): the same
/// approximation, within the same few 1e-16 of `f64::tanh`, but not bit-identical to
/// [`fast_tanh`]. Fast only where the target has FMA (compiled for AVX2 + FMA, AVX-512 or
/// aarch64); elsewhere `f64::mul_add` is a slow library call.
#[inline(always)]
pub fn fast_tanh_fma(x: f64) -> f64 {
    tanh_impl::<true>(x)
}

/// `a · b + c`, fused (one rounding) if `FMA`, else a multiply and an add (Rust never fuses
/// these by itself, so the two are distinct, reproducible functions).
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn tanh_impl<const FMA: bool>(x: f64) -> f64 {
    /// 1.5 · 2⁵²: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    /// ln 2 split so that k · LN2_HI is exact for |k| < 2¹¹ (fdlibm's constants).
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000); // 6.931471803691238e-1
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76); // 1.9082149292705877e-10
    let y = -2.0 * x.abs();
    let y = if y < -40.0 { -40.0 } else { y };
    let kd = madd::<FMA>(y, LOG2_E, SHIFT);
    let bits = kd.to_bits();
    let k = kd - SHIFT;
    // y − k·ln2_hi − k·ln2_lo (the first product is exact, so fusing changes only the second).
    let r = madd::<FMA>(-k, LN2_LO, madd::<FMA>(-k, LN2_HI, y));
    // exp(r) = Σ cₙ rⁿ with cₙ = 1/n!, n ≤ 13 (truncation error < 5e-18 for |r| ≤ 0.35),
    // evaluated by Estrin's scheme: a short dependency chain keeps the vector units busy.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = 1.0 + r;
    let q1 = madd::<FMA>(r, 1.0 / 6.0, 1.0 / 2.0);
    let q2 = madd::<FMA>(r, 1.0 / 120.0, 1.0 / 24.0);
    let q3 = madd::<FMA>(r, 1.0 / 5_040.0, 1.0 / 720.0);
    let q4 = madd::<FMA>(r, 1.0 / 362_880.0, 1.0 / 40_320.0);
    let q5 = madd::<FMA>(r, 1.0 / 39_916_800.0, 1.0 / 3_628_800.0);
    let q6 = madd::<FMA>(r, 1.0 / 6_227_020_800.0, 1.0 / 479_001_600.0);
    let t0 = madd::<FMA>(madd::<FMA>(q3, r2, q2), r4, madd::<FMA>(q1, r2, q0));
    let t1 = madd::<FMA>(q6, r4, madd::<FMA>(q5, r2, q4));
    let p = madd::<FMA>(t1, r8, t0);
    // 2^k: the low 12 bits of `bits` are k (two's complement), −58 ≤ k ≤ 0.
    let scale = f64::from_bits(bits.wrapping_add(1023) << 52);
    let e = p * scale;
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// An MLP ready for allocation-free inference.
///
/// The public fields are the network as trained and written to the weights file. Inference
/// does not read them: [`Mlp::from_parts`] copies them once into the layout the kernel wants
/// (`kernel.rs`), so changing a field afterwards does not change [`Mlp::forward`]; build a new
/// network instead.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// Input mean.
    pub in_mean: DVector<f64>,
    /// Input scale.
    pub in_scale: DVector<f64>,
    /// Output mean.
    pub out_mean: DVector<f64>,
    /// Output scale.
    pub out_scale: DVector<f64>,
    /// H x 9.
    pub w1: DMatrix<f64>,
    /// H.
    pub b1: DVector<f64>,
    /// 3 x H.
    pub w2: DMatrix<f64>,
    /// 3.
    pub b2: DVector<f64>,
    /// Provenance.
    pub training: TrainingInfo,
    /// The box of inputs trained on (`None` for weights written before it was recorded).
    pub range: Option<TrainingRange>,
    /// What [`Mlp::evaluate`] does outside [`Mlp::range`].
    extrapolation: Extrapolation,
    /// What becomes of a plan beyond the box of trained accelerations.
    plan_reach: PlanReach,
    /// Inputs of the last [`Mlp::evaluate`] outside the range ([`Mlp::outside`]).
    outside: u32,
    kernel: Kernel,
}

impl Mlp {
    /// A network with the given parameters. Every buffer inference needs is allocated here,
    /// never in `forward`. The code path is [`Simd::selected`] (the [`SIMD_ENV`] override or
    /// the widest this CPU runs); if that variable is unusable this falls back to
    /// [`Simd::best`] ([`Mlp::from_document`], which every weights file goes through, reports
    /// it as an error instead).
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        in_mean: DVector<f64>,
        in_scale: DVector<f64>,
        out_mean: DVector<f64>,
        out_scale: DVector<f64>,
        w1: DMatrix<f64>,
        b1: DVector<f64>,
        w2: DMatrix<f64>,
        b2: DVector<f64>,
    ) -> Self {
        let path = Simd::selected().unwrap_or_else(|_| Simd::best());
        let kernel = Kernel::new(
            path, &in_mean, &in_scale, &out_mean, &out_scale, &w1, &b1, &w2, &b2,
        );
        Self {
            in_mean,
            in_scale,
            out_mean,
            out_scale,
            w1,
            b1,
            w2,
            b2,
            training: TrainingInfo::default(),
            range: None,
            extrapolation: Extrapolation::default(),
            plan_reach: PlanReach::default(),
            outside: 0,
            kernel,
        }
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.w1.nrows()
    }

    /// The code path [`Mlp::forward`] runs.
    pub fn simd(&self) -> Simd {
        self.kernel.path()
    }

    /// Runs `path` from now on (benchmarks and tests compare the paths on one CPU); an error if
    /// this CPU cannot run it.
    pub fn set_simd(&mut self, path: Simd) -> Result<(), SimdError> {
        match path.missing() {
            None => {
                self.kernel.set_path(path);
                Ok(())
            }
            Some(missing) => Err(SimdError::Unsupported {
                value: path.name().into(),
                path: path.name(),
                missing,
            }),
        }
    }

    /// Forward pass: ΔT_h = f(s, V, ΔV). Allocation-free.
    #[inline]
    pub fn forward(&mut self, s: [f64; 3], v: [f64; 3], dv: [f64; 3]) -> [f64; 3] {
        self.kernel
            .run(&[s[0], s[1], s[2], v[0], v[1], v[2], dv[0], dv[1], dv[2]])
    }

    /// ∂f/∂ΔV at (s, V, 0): the network's own inverse image Jacobian, hand acceleration per
    /// feature acceleration (row-major 3×3, rows the hand axes). Computed unit by unit from the
    /// public fields (the scalar path, not the kernel's); no allocation. The `network-adaptive`
    /// mapping identifies its correction against it.
    pub fn dv_jacobian(&mut self, s: [f64; 3], v: [f64; 3]) -> [[f64; 3]; 3] {
        let input = [s[0], s[1], s[2], v[0], v[1], v[2], 0.0, 0.0, 0.0];
        let mut x = [0.0; INPUTS];
        for i in 0..INPUTS {
            x[i] = (input[i] - self.in_mean[i]) / self.in_scale[i];
        }
        let mut acc = [[0.0; 3]; 3];
        for j in 0..self.hidden() {
            let mut z = self.b1[j];
            for (i, xi) in x.iter().enumerate() {
                z += self.w1[(j, i)] * xi;
            }
            let t = fast_tanh(z);
            let d = 1.0 - t * t;
            for (r, row) in acc.iter_mut().enumerate() {
                let w = self.w2[(r, j)] * d;
                for (c, a) in row.iter_mut().enumerate() {
                    *a += w * self.w1[(j, 6 + c)];
                }
            }
        }
        let mut out = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                out[r][c] = acc[r][c] / self.in_scale[6 + c] * self.out_scale[r];
            }
        }
        out
    }

    /// The network with a constant 3×3 matrix `g` applied to its output, folded exactly into
    /// the output layer: the result computes g·f(s, V, ΔV) (up to rounding). Scales and means
    /// are kept, so the file stays readable and comparable.
    pub fn with_output_correction(&self, g: &[[f64; 3]; 3]) -> Self {
        let hidden = self.hidden();
        let os = &self.out_scale;
        let om = &self.out_mean;
        let (mut w2, mut b2) = (self.w2.clone(), self.b2.clone());
        for r in 0..OUTPUTS {
            for j in 0..hidden {
                let mut acc = 0.0;
                for (k, gk) in g[r].iter().enumerate() {
                    acc += gk * os[k] * self.w2[(k, j)];
                }
                w2[(r, j)] = acc / os[r];
            }
            let mut b = 0.0;
            for (k, gk) in g[r].iter().enumerate() {
                b += gk * (os[k] * self.b2[k] + om[k]);
            }
            b2[r] = (b - om[r]) / os[r];
        }
        // Rebuilt through `from_parts`, so that the kernel packs the corrected output layer.
        let mut n = Self::from_parts(
            self.in_mean.clone(),
            self.in_scale.clone(),
            self.out_mean.clone(),
            self.out_scale.clone(),
            self.w1.clone(),
            self.b1.clone(),
            w2,
            b2,
        );
        n.training = self.training.clone();
        n.range = self.range;
        n.extrapolation = self.extrapolation;
        n.plan_reach = self.plan_reach;
        // The same code path as the network it came from.
        n.kernel.set_path(self.kernel.path());
        n
    }

    /// A 64-bit fingerprint of every parameter (FNV-1a over the bit patterns), so that a
    /// client can check that a weights file is the one a daemon runs (`Status::weights_fingerprint`).
    pub fn fingerprint(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let parts: [&[f64]; 8] = [
            self.in_mean.as_slice(),
            self.in_scale.as_slice(),
            self.out_mean.as_slice(),
            self.out_scale.as_slice(),
            self.w1.as_slice(),
            self.b1.as_slice(),
            self.w2.as_slice(),
            self.b2.as_slice(),
        ];
        for part in parts {
            for x in part {
                for b in x.to_bits().to_le_bytes() {
                    h ^= b as u64;
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        h
    }
}

#[cfg(test)]
mod tests;

//! The learned inverse visual mapping of eq. (5): an MLP with 9 inputs (s, V, ΔV), `H` tanh hidden
//! units and 3 linear outputs (ΔT_h), with input and output normalisation.
//!
//! Inference is allocation-free: [`Mlp::new`] sizes every buffer, [`Mlp::forward`] only writes
//! into them (nalgebra `gemv` into preallocated vectors). The weights file format is JSON,
//! versioned, and validated on load; see `docs/method.md` ("Weights file").

//!
//! This file is the real-time part (the network and its forward pass); [`weights`] is the
//! offline part (the weights file: format, validation, loading and saving).

use nalgebra::{DMatrix, DVector};

mod weights;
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
    /// 1.5 · 2⁵²: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    /// ln 2 split so that k · LN2_HI is exact for |k| < 2¹¹ (fdlibm's constants).
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000); // 6.931471803691238e-1
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76); // 1.9082149292705877e-10
    let y = -2.0 * x.abs();
    let y = if y < -40.0 { -40.0 } else { y };
    let kd = y * LOG2_E + SHIFT;
    let bits = kd.to_bits();
    let k = kd - SHIFT;
    let r = y - k * LN2_HI - k * LN2_LO;
    // exp(r) = Σ cₙ rⁿ with cₙ = 1/n!, n ≤ 13 (truncation error < 5e-18 for |r| ≤ 0.35),
    // evaluated by Estrin's scheme: a short dependency chain keeps the vector units busy.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = 1.0 + r;
    let q1 = 1.0 / 2.0 + r * (1.0 / 6.0);
    let q2 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let q3 = 1.0 / 720.0 + r * (1.0 / 5_040.0);
    let q4 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let q5 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let q6 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let t0 = (q0 + q1 * r2) + (q2 + q3 * r2) * r4;
    let t1 = (q4 + q5 * r2) + q6 * r4;
    let p = t0 + t1 * r8;
    // 2^k: the low 12 bits of `bits` are k (two's complement), −58 ≤ k ≤ 0.
    let scale = f64::from_bits(bits.wrapping_add(1023) << 52);
    let e = p * scale;
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// An MLP ready for allocation-free inference.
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
    x: DVector<f64>,
    h: DVector<f64>,
    y: DVector<f64>,
}

impl Mlp {
    /// A network with the given parameters (all buffers allocated here, never in `forward`).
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
        let hidden = w1.nrows();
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
            x: DVector::zeros(INPUTS),
            h: DVector::zeros(hidden),
            y: DVector::zeros(OUTPUTS),
        }
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.w1.nrows()
    }

    /// Forward pass: ΔT_h = f(s, V, ΔV). Allocation-free.
    #[inline]
    pub fn forward(&mut self, s: [f64; 3], v: [f64; 3], dv: [f64; 3]) -> [f64; 3] {
        for i in 0..3 {
            self.x[i] = s[i];
            self.x[3 + i] = v[i];
            self.x[6 + i] = dv[i];
        }
        for i in 0..INPUTS {
            self.x[i] = (self.x[i] - self.in_mean[i]) / self.in_scale[i];
        }
        // Column-major storage: column i of w1 (length H) is contiguous, so the pre-activations
        // accumulate as 9 vectorisable axpy passes; then one vectorisable tanh pass.
        let hidden = self.h.len();
        let h = self.h.as_mut_slice();
        h.copy_from_slice(self.b1.as_slice());
        let w1 = self.w1.as_slice();
        for i in 0..INPUTS {
            let xi = self.x[i];
            let col = &w1[i * hidden..(i + 1) * hidden];
            for (hj, wj) in h.iter_mut().zip(col) {
                *hj += wj * xi;
            }
        }
        for hj in h.iter_mut() {
            *hj = fast_tanh(*hj);
        }
        self.y.copy_from(&self.b2);
        self.y.gemv(1.0, &self.w2, &self.h, 1.0);
        [
            self.y[0] * self.out_scale[0] + self.out_mean[0],
            self.y[1] * self.out_scale[1] + self.out_mean[1],
            self.y[2] * self.out_scale[2] + self.out_mean[2],
        ]
    }

    /// ∂f/∂ΔV at (s, V, 0): the network's own inverse image Jacobian, hand acceleration per
    /// feature acceleration (row-major 3×3, rows the hand axes). Uses the forward buffers; no
    /// allocation. The `network-adaptive` mapping identifies its correction against it.
    pub fn dv_jacobian(&mut self, s: [f64; 3], v: [f64; 3]) -> [[f64; 3]; 3] {
        let _ = self.forward(s, v, [0.0; 3]);
        let hidden = self.h.len();
        let w1 = self.w1.as_slice();
        let mut out = [[0.0; 3]; 3];
        for (c, col) in (0..3).map(|c| (c, &w1[(6 + c) * hidden..(7 + c) * hidden])) {
            let inv = 1.0 / self.in_scale[6 + c];
            for (r, row) in out.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (j, (hj, wj)) in self.h.iter().zip(col).enumerate() {
                    acc += self.w2[(r, j)] * (1.0 - hj * hj) * wj;
                }
                row[c] = acc * inv * self.out_scale[r];
            }
        }
        out
    }

    /// The network with a constant 3×3 matrix `g` applied to its output, folded exactly into
    /// the output layer: the result computes g·f(s, V, ΔV) (up to rounding). Scales and means
    /// are kept, so the file stays readable and comparable.
    pub fn with_output_correction(&self, g: &[[f64; 3]; 3]) -> Self {
        let mut n = self.clone();
        let hidden = self.hidden();
        let os = &self.out_scale;
        let om = &self.out_mean;
        for r in 0..OUTPUTS {
            for j in 0..hidden {
                let mut acc = 0.0;
                for (k, gk) in g[r].iter().enumerate() {
                    acc += gk * os[k] * self.w2[(k, j)];
                }
                n.w2[(r, j)] = acc / os[r];
            }
            let mut b = 0.0;
            for (k, gk) in g[r].iter().enumerate() {
                b += gk * (os[k] * self.b2[k] + om[k]);
            }
            n.b2[r] = (b - om[r]) / os[r];
        }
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

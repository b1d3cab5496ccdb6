//! The learned inverse visual mapping of eq. (5): an MLP with 9 inputs (s, V, ΔV), `H` tanh hidden
//! units and 3 linear outputs (ΔT_h), with input and output normalisation.
//!
//! Inference is allocation-free: [`Mlp::new`] sizes every buffer, [`Mlp::forward`] only writes
//! into them (nalgebra `gemv` into preallocated vectors). The weights file format is JSON,
//! versioned, and validated on load; see `docs/method.md` ("Weights file").

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// Errors while loading or validating weights.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be read.
    #[error("{file}: cannot read weights: {cause}")]
    Io {
        /// File path.
        file: String,
        /// OS error.
        cause: std::io::Error,
    },
    /// The file is not valid JSON of the expected shape.
    #[error("{file}: malformed weights file: {reason}")]
    Parse {
        /// File path.
        file: String,
        /// Parser message (includes line and column).
        reason: String,
    },
    /// The file parsed but its content is unacceptable.
    #[error("{file}: invalid weights: field `{field}`: {reason}")]
    Invalid {
        /// File path.
        file: String,
        /// Offending field.
        field: String,
        /// Why.
        reason: String,
    },
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Provenance recorded with the weights (not used for inference).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainingInfo {
    /// Number of samples in the training file.
    pub samples: usize,
    /// Training iterations run.
    pub iterations: usize,
    /// Random seed.
    pub seed: u64,
    /// Optimizer name.
    pub optimizer: String,
    /// L2 weight decay λ of the fit (`handeyectl train --weight-decay`). Absent in the file when
    /// 0, and so in files written before the option existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub weight_decay: f64,
    /// Final training MSE in normalised output units.
    pub train_mse: f64,
    /// Final validation MSE in normalised output units.
    pub validation_mse: f64,
    /// Validation RMS error per output, m/s².
    pub validation_rms: [f64; 3],
    /// The sample file trained on.
    pub source: String,
}

/// The on-disk weights document (JSON). Matrices are row-major.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WeightsFile {
    /// Always [`WEIGHTS_FORMAT`].
    pub format: String,
    /// Always [`WEIGHTS_VERSION`].
    pub version: u32,
    /// Input width, 9.
    pub inputs: usize,
    /// Hidden units H.
    pub hidden: usize,
    /// Output width, 3.
    pub outputs: usize,
    /// Always "tanh".
    pub activation: String,
    /// Per-input mean subtracted before the first layer.
    pub input_mean: Vec<f64>,
    /// Per-input scale divided after subtracting the mean (> 0).
    pub input_scale: Vec<f64>,
    /// Per-output scale multiplied onto the raw output (> 0).
    pub output_scale: Vec<f64>,
    /// Per-output mean added after scaling.
    pub output_mean: Vec<f64>,
    /// First layer, H rows of 9.
    pub w1: Vec<Vec<f64>>,
    /// First-layer bias, H.
    pub b1: Vec<f64>,
    /// Second layer, 3 rows of H.
    pub w2: Vec<Vec<f64>>,
    /// Second-layer bias, 3.
    pub b2: Vec<f64>,
    /// Provenance.
    #[serde(default)]
    pub training: TrainingInfo,
}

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

fn check_vec(file: &str, field: &str, v: &[f64], len: usize) -> Result<(), WeightsError> {
    if v.len() != len {
        return Err(WeightsError::Invalid {
            file: file.into(),
            field: field.into(),
            reason: format!("expected {len} values, found {}", v.len()),
        });
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(WeightsError::Invalid {
            file: file.into(),
            field: format!("{field}[{i}]"),
            reason: "value is not finite".into(),
        });
    }
    Ok(())
}

fn check_mat(
    file: &str,
    field: &str,
    m: &[Vec<f64>],
    rows: usize,
    cols: usize,
) -> Result<DMatrix<f64>, WeightsError> {
    if m.len() != rows {
        return Err(WeightsError::Invalid {
            file: file.into(),
            field: field.into(),
            reason: format!("expected {rows} rows, found {}", m.len()),
        });
    }
    for (r, row) in m.iter().enumerate() {
        check_vec(file, &format!("{field}[{r}]"), row, cols)?;
    }
    Ok(DMatrix::from_fn(rows, cols, |r, c| m[r][c]))
}

fn check_positive(file: &str, field: &str, v: &[f64]) -> Result<(), WeightsError> {
    if let Some(i) = v.iter().position(|x| *x <= 0.0) {
        return Err(WeightsError::Invalid {
            file: file.into(),
            field: format!("{field}[{i}]"),
            reason: "scale must be > 0".into(),
        });
    }
    Ok(())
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

    /// Validates a parsed weights document; `file` names it in errors.
    pub fn from_document(doc: &WeightsFile, file: &str) -> Result<Self, WeightsError> {
        let inv = |field: &str, reason: String| WeightsError::Invalid {
            file: file.into(),
            field: field.into(),
            reason,
        };
        if doc.format != WEIGHTS_FORMAT {
            return Err(inv(
                "format",
                format!("expected {WEIGHTS_FORMAT:?}, found {:?}", doc.format),
            ));
        }
        if doc.version != WEIGHTS_VERSION {
            return Err(inv(
                "version",
                format!(
                    "this build reads version {WEIGHTS_VERSION}, file is version {}",
                    doc.version
                ),
            ));
        }
        if doc.inputs != INPUTS {
            return Err(inv(
                "inputs",
                format!("expected {INPUTS}, found {}", doc.inputs),
            ));
        }
        if doc.outputs != OUTPUTS {
            return Err(inv(
                "outputs",
                format!("expected {OUTPUTS}, found {}", doc.outputs),
            ));
        }
        if doc.hidden == 0 || doc.hidden > MAX_HIDDEN {
            return Err(inv(
                "hidden",
                format!("must be in 1..={MAX_HIDDEN}, found {}", doc.hidden),
            ));
        }
        if doc.activation != "tanh" {
            return Err(inv(
                "activation",
                format!("only \"tanh\" is supported, found {:?}", doc.activation),
            ));
        }
        check_vec(file, "input_mean", &doc.input_mean, INPUTS)?;
        check_vec(file, "input_scale", &doc.input_scale, INPUTS)?;
        check_positive(file, "input_scale", &doc.input_scale)?;
        check_vec(file, "output_mean", &doc.output_mean, OUTPUTS)?;
        check_vec(file, "output_scale", &doc.output_scale, OUTPUTS)?;
        check_positive(file, "output_scale", &doc.output_scale)?;
        let w1 = check_mat(file, "w1", &doc.w1, doc.hidden, INPUTS)?;
        check_vec(file, "b1", &doc.b1, doc.hidden)?;
        let w2 = check_mat(file, "w2", &doc.w2, OUTPUTS, doc.hidden)?;
        check_vec(file, "b2", &doc.b2, OUTPUTS)?;
        let mut mlp = Self::from_parts(
            DVector::from_column_slice(&doc.input_mean),
            DVector::from_column_slice(&doc.input_scale),
            DVector::from_column_slice(&doc.output_mean),
            DVector::from_column_slice(&doc.output_scale),
            w1,
            DVector::from_column_slice(&doc.b1),
            w2,
            DVector::from_column_slice(&doc.b2),
        );
        mlp.training = doc.training.clone();
        Ok(mlp)
    }

    /// Parses and validates weights from JSON text; `file` names the source in errors.
    pub fn from_json(text: &str, file: &str) -> Result<Self, WeightsError> {
        let doc: WeightsFile = serde_json::from_str(text).map_err(|e| WeightsError::Parse {
            file: file.into(),
            reason: e.to_string(),
        })?;
        Self::from_document(&doc, file)
    }

    /// Loads and validates a weights file.
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WeightsError::Io {
            file: file.clone(),
            cause: source,
        })?;
        Self::from_json(&text, &file)
    }

    /// The weights document for this network.
    pub fn to_document(&self) -> WeightsFile {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect())
                .collect()
        };
        WeightsFile {
            format: WEIGHTS_FORMAT.into(),
            version: WEIGHTS_VERSION,
            inputs: INPUTS,
            hidden: self.hidden(),
            outputs: OUTPUTS,
            activation: "tanh".into(),
            input_mean: self.in_mean.iter().copied().collect(),
            input_scale: self.in_scale.iter().copied().collect(),
            output_scale: self.out_scale.iter().copied().collect(),
            output_mean: self.out_mean.iter().copied().collect(),
            w1: rows(&self.w1),
            b1: self.b1.iter().copied().collect(),
            w2: rows(&self.w2),
            b2: self.b2.iter().copied().collect(),
            training: self.training.clone(),
        }
    }

    /// Writes the weights as pretty JSON, atomically (temp file + rename).
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text =
            serde_json::to_string_pretty(&self.to_document()).map_err(std::io::Error::other)?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text + "\n")?;
        std::fs::rename(&tmp, path)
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Mlp {
        // H = 2, identity-ish normalisation, hand-computable.
        let mut w1 = DMatrix::zeros(2, INPUTS);
        w1[(0, 0)] = 1.0; // h0 = tanh(x0 + 0.5)
        w1[(1, 6)] = 2.0; // h1 = tanh(2 * dv0)
        let b1 = DVector::from_column_slice(&[0.5, 0.0]);
        let mut w2 = DMatrix::zeros(3, 2);
        w2[(0, 0)] = 1.0;
        w2[(1, 1)] = -1.0;
        w2[(2, 0)] = 0.5;
        w2[(2, 1)] = 0.5;
        let b2 = DVector::from_column_slice(&[0.0, 0.1, 0.0]);
        Mlp::from_parts(
            DVector::zeros(INPUTS),
            DVector::from_element(INPUTS, 1.0),
            DVector::from_column_slice(&[0.0, 0.0, 1.0]),
            DVector::from_column_slice(&[1.0, 1.0, 2.0]),
            w1,
            b1,
            w2,
            b2,
        )
    }

    #[test]
    fn forward_matches_hand_computation() {
        let mut m = tiny();
        let y = m.forward([0.3, 0.0, 0.0], [0.0; 3], [0.25, 0.0, 0.0]);
        let h0 = (0.3f64 + 0.5).tanh();
        let h1 = (2.0f64 * 0.25).tanh();
        assert!((y[0] - h0).abs() < 1e-15);
        assert!((y[1] - (0.1 - h1)).abs() < 1e-15);
        assert!((y[2] - ((0.5 * h0 + 0.5 * h1) * 2.0 + 1.0)).abs() < 1e-15);
    }

    #[test]
    fn document_round_trip() {
        let m = tiny();
        let doc = m.to_document();
        let text = serde_json::to_string(&doc).unwrap();
        let mut back = Mlp::from_json(&text, "mem").unwrap();
        let mut m = m;
        let a = m.forward([0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]);
        let b = back.forward([0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]);
        assert_eq!(a, b);
    }

    #[test]
    fn rejects_wrong_version_shape_and_nan() {
        let mut doc = tiny().to_document();
        doc.version = 99;
        let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
        assert!(e.contains("w.json") && e.contains("version"), "{e}");

        let mut doc = tiny().to_document();
        doc.w1.pop();
        let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
        assert!(e.contains("w1") && e.contains("rows"), "{e}");

        let mut doc = tiny().to_document();
        doc.b2[1] = f64::NAN;
        let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
        assert!(e.contains("b2[1]") && e.contains("finite"), "{e}");

        let mut doc = tiny().to_document();
        doc.input_scale[3] = 0.0;
        let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
        assert!(e.contains("input_scale[3]"), "{e}");

        let e = Mlp::from_json("{ not json", "w.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("w.json") && e.contains("line"), "{e}");
    }
}

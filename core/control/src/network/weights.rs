//! The weights file of the network: its JSON format (versioned, with the training record),
//! field-by-field validation on load with the file and field in every error, and saving. Runs at
//! start-up and in the trainer, never in the cycle.

use super::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    /// The environment asks for a code path this CPU cannot run (see [`super::SIMD_ENV`]).
    #[error("{file}: cannot prepare the network: {source}")]
    Simd {
        /// File path.
        file: String,
        /// What is wrong with the setting.
        source: super::SimdError,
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
    /// The box of inputs the network was trained on (`docs/method.md` §4, "Beyond the training
    /// range"). Absent in files written before it was recorded: the daemon then cannot tell
    /// when it extrapolates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_range: Option<TrainingRange>,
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
        super::Simd::selected().map_err(|source| WeightsError::Simd {
            file: file.into(),
            source,
        })?;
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
        if let Some(r) = &doc.training_range {
            if let Some((i, reason)) = r.problem() {
                return Err(inv(&format!("training_range[{i}]"), reason.into()));
            }
            mlp.range = Some(*r);
        }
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
            training_range: self.range,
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
}

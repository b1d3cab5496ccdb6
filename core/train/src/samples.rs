//! Training-sample CSV files: `(s, V, ΔV, ΔT_h)` per row, with a header.
//!
//! Writers append whole rows with one `write` call each, so an interrupted collect leaves either
//! the header only or the header plus complete rows, never a torn row. Readers report the file,
//! line and column of anything they cannot accept.

use handeye_contract::ipc::TrainingSample;
use std::io::Write;
use std::path::Path;

/// The exact header line of a sample file.
pub const HEADER: &str = "x,y,z,u,v,w,du,dv,dw,ax,ay,az";

/// One parsed row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Network inputs s, V, ΔV.
    pub input: [f64; 9],
    /// Network target ΔT_h.
    pub output: [f64; 3],
}

/// Errors reading a sample file.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    /// The file could not be read.
    #[error("{file}: cannot read samples: {cause}")]
    Io {
        /// File path.
        file: String,
        /// OS error.
        cause: std::io::Error,
    },
    /// A line could not be accepted.
    #[error("{file}:{line}: {reason}")]
    Bad {
        /// File path.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Why.
        reason: String,
    },
}

/// Formats one sample as a CSV row (with trailing newline).
pub fn format_row(s: &TrainingSample) -> String {
    let v: Vec<String> =
        s.s.iter()
            .chain(s.v.iter())
            .chain(s.dv.iter())
            .chain(s.accel.iter())
            .map(|x| format!("{x:e}"))
            .collect();
    let mut line = v.join(",");
    line.push('\n');
    line
}

/// Appends whole rows to a sample file; creates it with the header.
pub struct SampleWriter {
    file: std::fs::File,
    rows: usize,
}

impl SampleWriter {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut file = std::fs::File::create(path)?;
        file.write_all(format!("{HEADER}\n").as_bytes())?;
        Ok(Self { file, rows: 0 })
    }

    /// Appends one row with a single write call.
    pub fn append(&mut self, s: &TrainingSample) -> std::io::Result<()> {
        self.file.write_all(format_row(s).as_bytes())?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Flushes file data to disk.
    pub fn sync(&mut self) -> std::io::Result<()> {
        self.file.sync_data()
    }
}

/// Parses sample CSV text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Vec<Sample>, SampleError> {
    let bad = |line: usize, reason: String| SampleError::Bad {
        file: file.into(),
        line,
        reason,
    };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == HEADER => {}
        Some((_, h)) => {
            return Err(bad(
                1,
                format!("expected header {HEADER:?}, found {:?}", h.trim()),
            ))
        }
        None => return Err(bad(1, "empty file: expected a header line".into())),
    }
    let mut out = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let mut vals = [0.0f64; 12];
        let mut count = 0;
        for (c, field) in line.split(',').enumerate() {
            if c >= 12 {
                return Err(bad(
                    n,
                    format!("more than 12 columns (found column {})", c + 1),
                ));
            }
            let v: f64 = field.trim().parse().map_err(|_| {
                bad(
                    n,
                    format!(
                        "column {} ({}): {:?} is not a number",
                        c + 1,
                        HEADER.split(',').nth(c).unwrap_or("?"),
                        field
                    ),
                )
            })?;
            if !v.is_finite() {
                return Err(bad(
                    n,
                    format!(
                        "column {} ({}): value is not finite",
                        c + 1,
                        HEADER.split(',').nth(c).unwrap_or("?")
                    ),
                ));
            }
            vals[c] = v;
            count += 1;
        }
        if count != 12 {
            return Err(bad(n, format!("expected 12 columns, found {count}")));
        }
        let mut input = [0.0; 9];
        input.copy_from_slice(&vals[..9]);
        let mut output = [0.0; 3];
        output.copy_from_slice(&vals[9..]);
        out.push(Sample { input, output });
    }
    Ok(out)
}

/// Reads and parses a sample file.
pub fn load(path: &Path) -> Result<Vec<Sample>, SampleError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SampleError::Io {
        file: file.clone(),
        cause: source,
    })?;
    parse(&text, &file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let s = TrainingSample {
            index: 1,
            time_ns: 5,
            s: [0.1, -0.2, 0.1],
            v: [1e-3, 2e-3, -3e-3],
            dv: [0.5, -0.25, 1e-7],
            accel: [0.3, 0.2, -0.1],
        };
        let text = format!("{HEADER}\n{}", format_row(&s));
        let rows = parse(&text, "f.csv").unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].input[..3], s.s);
        assert_eq!(rows[0].input[6..], s.dv);
        assert_eq!(rows[0].output, s.accel);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = parse("nope\n", "f.csv").unwrap_err().to_string();
        assert!(e.starts_with("f.csv:1:"), "{e}");
        let text = format!("{HEADER}\n1,2,3,4,5,6,7,8,9,10,11,12\n1,2,3,x,5,6,7,8,9,10,11,12\n");
        let e = parse(&text, "f.csv").unwrap_err().to_string();
        assert!(
            e.starts_with("f.csv:3:") && e.contains("column 4 (u)"),
            "{e}"
        );
        let text = format!("{HEADER}\n1,2,3\n");
        let e = parse(&text, "f.csv").unwrap_err().to_string();
        assert!(e.contains("expected 12 columns"), "{e}");
        let text = format!("{HEADER}\n1,2,3,4,5,6,7,8,9,10,11,NaN\n");
        let e = parse(&text, "f.csv").unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
    }
}

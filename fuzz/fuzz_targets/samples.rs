//! Sample CSV parsing (`samples::parse`): any text is either refused naming the file and a line
//! that exists, or parsed into finite rows that, written again with the collector's own row
//! format, parse back to the same rows.

#![no_main]

use handeye_contract::ipc::TrainingSample;
use handeye_train::samples::{self, format_row, SampleError, HEADER};
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.csv";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match samples::parse(text, FILE) {
        Err(SampleError::Bad { file, line, reason }) => {
            assert_eq!(file, FILE);
            assert!(
                line >= 1 && line <= text.lines().count().max(1),
                "line {line}"
            );
            assert!(!reason.is_empty());
        }
        Err(e) => panic!("parsing text gave an I/O error: {e}"),
        Ok(rows) => {
            let mut out = format!("{HEADER}\n");
            for r in &rows {
                assert!(r.input.iter().chain(r.output.iter()).all(|x| x.is_finite()));
                let v3 = |a: &[f64]| [a[0], a[1], a[2]];
                out.push_str(&format_row(&TrainingSample {
                    index: 0,
                    time_ns: 0,
                    s: v3(&r.input[0..3]),
                    v: v3(&r.input[3..6]),
                    dv: v3(&r.input[6..9]),
                    accel: r.output,
                }));
            }
            let back = samples::parse(&out, FILE).expect("our own rows parse");
            assert_eq!(back, rows);
        }
    }
});

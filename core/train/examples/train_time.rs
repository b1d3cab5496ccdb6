//! Times `train` alone (no CLI, no file writing) for A/B comparisons of the passes:
//!   cargo run --release -p handeye-train --example train_time -- SAMPLES.csv [ITERATIONS] [REPEATS]
//! Prints, per repeat, the wall time, the evaluations, the path and the final MSEs (exactly);
//! `HANDEYE_SIMD` forces a path. H = 40, seed 1,
//! weight decay 0, one thread (bench/train_vs_pytorch.sh's set-up).

use handeye_train::{samples, train, TrainOptions};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let file = args.next().expect("SAMPLES.csv");
    let iterations = args
        .next()
        .map_or(20_000, |s| s.parse().expect("ITERATIONS"));
    let repeats = args.next().map_or(1, |s| s.parse().expect("REPEATS"));
    let data = samples::load(std::path::Path::new(&file)).expect("samples");
    let opts = TrainOptions {
        hidden: 40,
        iterations,
        seed: 1,
        weight_decay: 0.0,
        threads: 1,
        ..TrainOptions::default()
    };
    for _ in 0..repeats {
        let t = Instant::now();
        let (_, r) = train(&data, &opts, &mut |_| {}).expect("train");
        // The MSEs in shortest round-trip form (equal text, equal bits: for comparing paths).
        println!(
            "{:.3} s, {} iterations, {} evaluations, {} path, train {:e}, validation {:e}",
            t.elapsed().as_secs_f64(),
            r.iterations_run,
            r.evaluations,
            r.simd,
            r.train_mse,
            r.validation_mse
        );
    }
}

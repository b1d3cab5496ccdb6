//! Quick per-path inference timing that survives a loaded machine: for each code path this CPU
//! runs, the best (minimum) mean over many short batches of `forward` calls, interleaved
//! between the paths. Criterion's figures (daemon/benches/hot_path.rs, bench/inference.sh)
//! are the reference; this is for A/B checks while others use the CPU.
//!
//!   cargo run --release -p handeye-control --example inference_paths [WEIGHTS.json]

use handeye_control::network::{Mlp, Simd};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/weights/default.json"
        )
        .into()
    });
    let net = Mlp::load(std::path::Path::new(&path)).expect("weights");
    let paths: Vec<Simd> = Simd::all_supported().collect();
    let mut nets: Vec<Mlp> = paths
        .iter()
        .map(|&p| {
            let mut n = net.clone();
            n.set_simd(p).unwrap();
            n
        })
        .collect();
    let mut best = vec![f64::INFINITY; paths.len()];
    const BATCH: u32 = 2_000;
    for _ in 0..300 {
        for (n, b) in nets.iter_mut().zip(best.iter_mut()) {
            let t = Instant::now();
            for i in 0..BATCH {
                let x = i as f64 * 1e-6;
                black_box(n.forward(
                    black_box([0.01 + x, -0.02, 0.1]),
                    black_box([0.001, 0.002, -0.0001]),
                    black_box([0.1, -0.05, 0.01]),
                ));
            }
            *b = b.min(t.elapsed().as_secs_f64() * 1e9 / BATCH as f64);
        }
    }
    println!("9-{}-3, default path {}:", net.hidden(), net.simd());
    for (p, b) in paths.iter().zip(&best) {
        println!("  {p:>9}: {b:7.1} ns (best batch mean of {BATCH})");
    }
}

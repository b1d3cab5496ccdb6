//! Benchmark helper (not part of the product): reads one or more HdrHistogram interval logs
//! written by `handeyectl report --hdr-log`, adds up every interval of one tag (over all the
//! logs given: bench/tail_latency.sh pools its blocks this way), and prints one JSON line:
//! count, p50, p99, p99.9, p99.99, max (ns), and, for a period `--period-ns P`, the number of
//! values above P (late wake-ups) and the sum of floor(value / P) over them (the periods such
//! a wake-up skipped, as the daemon's skip policy counts deadline misses).
//!
//!   cargo run --release -p handeyed --example hdr_stats -- LOG... --tag wakeup --period-ns 1000000

use handeye_contract::latency::{add_saturating, new_histogram, parse_log};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut paths = Vec::new();
    let mut tag = "wakeup".to_string();
    let mut period: u64 = 1_000_000;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--tag" => {
                tag = args[i + 1].clone();
                i += 1;
            }
            "--period-ns" => {
                period = args[i + 1].parse().expect("--period-ns: an integer");
                i += 1;
            }
            p => paths.push(p.to_string()),
        }
        i += 1;
    }
    assert!(
        !paths.is_empty(),
        "usage: hdr_stats LOG... [--tag T] [--period-ns P]"
    );
    let mut total = new_histogram();
    for path in &paths {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {path}: {e}"));
        for iv in parse_log(&bytes).unwrap_or_else(|e| panic!("parsing {path}: {e:?}")) {
            if iv.tag == tag {
                add_saturating(&mut total, &iv.hist);
            }
        }
    }
    let (mut above, mut skipped) = (0u64, 0u64);
    for v in total.iter_recorded() {
        // The bucket's representative value (highest equivalent), as the percentiles use.
        let value = total.highest_equivalent(v.value_iterated_to());
        if value > period {
            above += v.count_at_value();
            skipped += v.count_at_value() * (value / period);
        }
    }
    let q = |x: f64| {
        if total.is_empty() {
            0
        } else {
            total.value_at_quantile(x)
        }
    };
    println!(
        "{}",
        serde_json::json!({
            "tag": tag,
            "count": total.len(),
            "p50": q(0.5),
            "p99": q(0.99),
            "p99_9": q(0.999),
            "p99_99": q(0.9999),
            "max": if total.is_empty() { 0 } else { total.max() },
            "period_ns": period,
            "above_period": above,
            "periods_skipped": skipped,
        })
    );
}

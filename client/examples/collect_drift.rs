//! How far the hand really went during a `handeyectl collect` run: reads the run's raw
//! recording (`OUT.raw`, which holds the plant's `ground_truth` stream) and prints the hand's
//! largest excursion from where it started, per axis, and when it first left a box of
//! half-width `HALF` (default 0.15 m) around the start (times from the daemon's first Collect
//! command; the recording must hold the `commands` stream, as `collect`'s does). The daemon keeps its *dead-reckoned*
//! position inside `collect.half_extent`; with an arm that does not realise the commands
//! exactly, the true excursion printed here is larger (`docs/results.md`, "Real arms").
//!
//! `cargo run --release -p handeyectl --example collect_drift -- OUT.raw [HALF]`

use handeye_contract::ipc::CommandMode;
use handeye_contract::reclog::{Item, LogReader};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let file = PathBuf::from(
        args.next()
            .ok_or_else(|| anyhow::anyhow!("usage: collect_drift OUT.raw [HALF_WIDTH_M]"))?,
    );
    let half: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.15);
    let mut r = LogReader::open(&file)?;
    let (mut start, mut t0) = (None, 0u64);
    let (mut max_dev, mut left_at, mut n, mut last_t) = ([0.0f64; 3], None, 0u64, 0u64);
    let mut max_speed = 0.0f64;
    // The run starts with the daemon's first Collect command: ground truth before it (the plant
    // at rest before the request, and in lockstep possibly seconds of simulated time) is skipped.
    let mut collect_from: Option<u64> = None;
    while let Some((_, rec)) = r.next_record()? {
        let g = match rec.item {
            Item::Command(c) => {
                if collect_from.is_none() && c.mode == CommandMode::Collect as u32 {
                    collect_from = Some(c.send_time_ns);
                }
                continue;
            }
            Item::GroundTruth(g) => g,
            _ => continue,
        };
        if collect_from.is_none_or(|t| g.time_ns < t) {
            continue;
        }
        let p0 = *start.get_or_insert_with(|| {
            t0 = g.time_ns;
            g.hand_pos
        });
        n += 1;
        last_t = g.time_ns;
        let t = (g.time_ns - t0) as f64 * 1e-9;
        for i in 0..3 {
            let d = (g.hand_pos[i] - p0[i]).abs();
            max_dev[i] = max_dev[i].max(d);
            if d > half && left_at.is_none() {
                left_at = Some((t, i));
            }
        }
        max_speed = max_speed.max(handeye_contract::vec3::norm(g.hand_vel));
    }
    let Some(p0) = start else {
        anyhow::bail!(
            "{}: no ground truth after the first Collect command in the recording",
            file.display()
        );
    };
    println!(
        "{}: {n} ground-truth samples over {:.2} s from the first Collect command; hand start [{:.4}, {:.4}, {:.4}] m",
        file.display(),
        (last_t - t0) as f64 * 1e-9,
        p0[0],
        p0[1],
        p0[2]
    );
    println!(
        "largest excursion from the start: x {:.4} m, y {:.4} m, z {:.4} m (max {:.4} m); peak speed {:.3} m/s",
        max_dev[0],
        max_dev[1],
        max_dev[2],
        max_dev.iter().cloned().fold(0.0, f64::max),
        max_speed
    );
    match left_at {
        Some((t, i)) => println!(
            "left the ±{half} m box at t = {t:.2} s (axis {})",
            ["x", "y", "z"][i]
        ),
        None => println!("stayed inside the ±{half} m box"),
    }
    Ok(())
}

//! How consistent are training labels with the plant they describe? An in-process collect run
//! (the daemon's exploration, `sim-plant`'s plant, no processes or IPC) labelled two ways:
//! causally as the daemon does while collecting (first and second frame differences, paired
//! with the command of the cycle that received the frame), and offline by
//! `handeye_train::relabel` (local polynomial fit, commands smoothed by the same weights), for
//! several windows and orders. Each label (s, V, ΔV, ΔT_h) is compared with the hand
//! acceleration the plant's calibrated model (`jacobian-oracle`) gives for (s, V, ΔV): the RMS
//! of that residual, m/s², is how far the labels are from any mapping a network could learn.
//!
//! ```sh
//! cargo run --release -p sim-plant --example label_consistency -- 'noise_std = 6.25e-4' 'rate_hz = 50.0'
//! ```
//!
//! Each argument is one `[camera]` line of the plant config (docs/method.md, "Training labels",
//! quotes its output).

use handeye_config::plant::PlantConfig;
use handeye_contract::clock::{Clock, MockClock};
use handeye_contract::ipc::{validity, Command, CommandMode, FeatureSample};
use handeye_control::exploration::{CollectParams, Exploration};
use handeye_train::relabel::{pick_times, relabel, RawCommand, RawFrame, SmootherParams};
use sim_plant::sim::Plant;

/// The daemon's default `[collect]` section.
fn collect_params() -> CollectParams {
    CollectParams {
        half_extent: 0.2,
        max_speed: 0.25,
        max_accel: 1.5,
        segment_s: 0.4,
        smoothing_s: 0.08,
        sample_interval_s: 0.02,
        max_samples: 1_000_000,
    }
}

fn main() {
    let lines: Vec<String> = std::env::args().skip(1).collect();
    let toml = format!("[camera]\n{}\n", lines.join("\n"));
    let cfg = PlantConfig::from_toml_str(&toml, "arguments", &Default::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let oracle = cfg.oracle();
    let mut plant = Plant::new(&cfg);
    let mut explore = Exploration::new(collect_params(), 1);
    let clock = MockClock::new(1_000_000_000);
    let (mut frames, mut commands) = (Vec::new(), Vec::new());
    // The daemon's causal samples: (s, V, ΔV, ΔT_h).
    let mut causal = Vec::new();
    let mut ring: Vec<(u64, [f64; 3])> = Vec::new();
    let mut next_sample = 0u64;
    let mut arrived: Vec<FeatureSample> = Vec::new();
    for k in 0..62_000u64 {
        let t = clock.now_ns();
        let a = explore.next(1e-3);
        explore.advance(a, 1e-3);
        // The frames published after the previous step reach the daemon in this cycle, whose
        // command is `a` (as in lockstep).
        for f in arrived.drain(..) {
            if f.valid != validity::VALID {
                ring.clear();
                continue;
            }
            ring.push((f.capture_time_ns, f.feature));
            if ring.len() > 3 {
                ring.remove(0);
            }
            if ring.len() == 3 && ring[1].0 >= next_sample {
                let [(t0, s0), (t1, s1), (t2, s2)] = [ring[0], ring[1], ring[2]];
                let (d1, d2) = ((t1 - t0) as f64 * 1e-9, (t2 - t1) as f64 * 1e-9);
                if (d1 - d2).abs() < 0.25 * d1 {
                    let v1 = [0, 1, 2].map(|i| (s1[i] - s0[i]) / d1);
                    let v2 = [0, 1, 2].map(|i| (s2[i] - s1[i]) / d2);
                    let dv = [0, 1, 2].map(|i| (v2[i] - v1[i]) * 2.0 / (d1 + d2));
                    causal.push((s1, v1, dv, a));
                    next_sample = t1 + 20_000_000;
                }
            }
        }
        commands.push(RawCommand {
            seq: k + 1,
            time_ns: t,
            accel: a,
            collect: true,
        });
        let cmd = Command {
            seq: k + 1,
            send_time_ns: t,
            accel: a,
            mode: CommandMode::Collect as u32,
            ..Default::default()
        };
        plant.step(&clock, Some(&cmd));
        while let Some(f) = plant.pop_due() {
            frames.push(RawFrame {
                time_ns: f.capture_time_ns,
                s: f.feature,
                valid: f.valid == validity::VALID,
            });
            arrived.push(f);
        }
        clock.advance(1_000_000);
    }
    let residual = |s, v, dv, a: [f64; 3]| {
        let o = oracle.accel(s, v, dv);
        (0..3).map(|i| (a[i] - o[i]).powi(2)).sum::<f64>() / 3.0
    };
    let rms = |x: &[f64]| (x.iter().sum::<f64>() / x.len() as f64).sqrt();
    println!("camera: {}", lines.join(", "));
    let r: Vec<f64> = causal
        .iter()
        .map(|&(s, v, dv, a)| residual(s, v, dv, a))
        .collect();
    let a2: Vec<f64> = causal
        .iter()
        .map(|c| c.3.iter().map(|x| x * x).sum::<f64>() / 3.0)
        .collect();
    println!(
        "causal (daemon):           {:5} samples, residual RMS {:.4} m/s² (labels' ΔT_h RMS {:.3})",
        r.len(),
        rms(&r),
        rms(&a2)
    );
    let times = pick_times(&frames, &commands, 0.02);
    for order in [2, 3] {
        for w in [0.1, 0.15, 0.2, 0.3, 0.4] {
            let p = SmootherParams {
                half_window_s: w,
                order,
                ..Default::default()
            };
            let out = relabel(&frames, &commands, &times, &p);
            let r: Vec<f64> = out
                .samples
                .iter()
                .map(|s| residual(s.s, s.v, s.dv, s.accel))
                .collect();
            println!(
                "order {order}, ±{:3.0} ms:        {:5} samples, residual RMS {:.4} m/s²",
                w * 1e3,
                r.len(),
                rms(&r)
            );
        }
    }
}

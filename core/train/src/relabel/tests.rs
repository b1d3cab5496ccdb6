//! Unit tests of the offline labels: the fit's weights, the noise it removes, the pairing of
//! features and commands, and the windows it refuses.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const MS: u64 = 1_000_000;

/// Offsets of `n` frames, uneven: nominal spacing `dt` with ±30 % jitter.
fn uneven(n: usize, dt: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let half = (n / 2) as f64;
    (0..n)
        .map(|i| (i as f64 - half) * dt + rng.random_range(-0.3..0.3) * dt)
        .collect()
}

#[test]
fn the_fit_is_exact_on_polynomials_up_to_its_order() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for order in MIN_ORDER..=MAX_ORDER {
        for _ in 0..20 {
            let tau = uneven(17, 0.02, &mut rng);
            let c: Vec<f64> = (0..=order).map(|_| rng.random_range(-2.0..2.0)).collect();
            let y: Vec<f64> = tau
                .iter()
                .map(|t| {
                    c.iter()
                        .enumerate()
                        .map(|(k, ck)| ck * t.powi(k as i32))
                        .sum()
                })
                .collect();
            let w = fit_weights(&tau, order, 0.15).unwrap();
            let dot = |w: &[f64]| w.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>();
            assert!((dot(&w.value) - c[0]).abs() < 1e-10, "order {order}");
            assert!((dot(&w.slope) - c[1]).abs() < 1e-8, "order {order}");
            assert!((dot(&w.second) - 2.0 * c[2]).abs() < 1e-6, "order {order}");
        }
    }
    // A quadratic fit on a symmetric, even grid also gets a cubic's curvature right (the cubic
    // term is odd), but not its slope.
    let tau: Vec<f64> = (-7..=7).map(|i| i as f64 * 0.02).collect();
    let y: Vec<f64> = tau
        .iter()
        .map(|t| 1.0 + 2.0 * t + 3.0 * t * t + 40.0 * t.powi(3))
        .collect();
    let w = fit_weights(&tau, 2, 0.15).unwrap();
    let dot = |w: &[f64]| w.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>();
    assert!((dot(&w.second) - 6.0).abs() < 1e-9);
    assert!((dot(&w.slope) - 2.0).abs() > 0.1);
    // Too few distinct offsets: no fit.
    assert!(fit_weights(&[0.0, 0.01], 2, 0.1).is_none());
    assert!(fit_weights(&[0.01, 0.01, 0.01, 0.01], 2, 0.1).is_none());
}

#[test]
fn the_noise_of_the_acceleration_label_is_about_490_times_lower_at_50_hz() {
    // White noise of 0.5 px at f = 800 px on a still feature, 50 Hz, the default ±300 ms (31
    // frames): the label noise is σ·|w| (the weights' norm), 0.0079 /s², against σ·√6/Δt² =
    // 3.8 /s² for the causal second difference; ±150 ms (15 frames) gives 0.049 /s².
    let sigma = 6.25e-4;
    let dt = 0.02;
    let p = SmootherParams::default();
    let half = (p.half_window_s / dt).round() as i32;
    let tau: Vec<f64> = (-half..=half).map(|i| i as f64 * dt).collect();
    let w = fit_weights(&tau, 2, p.half_window_s).unwrap();
    let norm = w.second.iter().map(|x| x * x).sum::<f64>().sqrt();
    let causal = sigma * 6f64.sqrt() / (dt * dt);
    let ratio = causal / (sigma * norm);
    assert!(ratio > 470.0 && ratio < 500.0, "reduction {ratio}");
    // And measured on a noisy recording, against the causal difference of the same frames.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let frames: Vec<RawFrame> = (0..5000u64)
        .map(|i| {
            let n: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            RawFrame {
                time_ns: i * 20 * MS,
                s: [sigma * n, 0.0, 0.1],
                valid: true,
            }
        })
        .collect();
    let commands = collect_commands(0, 5000 * 20, [0.0; 3]);
    let times: Vec<u64> = (20..4980).map(|i| frames[i].time_ns).collect();
    let out = relabel(&frames, &commands, &times, &p);
    assert_eq!(out.samples.len(), times.len());
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let smooth: Vec<f64> = out.samples.iter().map(|s| s.dv[0]).collect();
    let second: Vec<f64> = (20..4980)
        .map(|i| (frames[i + 1].s[0] - 2.0 * frames[i].s[0] + frames[i - 1].s[0]) / (dt * dt))
        .collect();
    let measured = std(&second) / std(&smooth);
    assert!(
        (std(&smooth) / (sigma * norm) - 1.0).abs() < 0.1,
        "{}",
        std(&smooth)
    );
    assert!(measured > 400.0, "measured reduction {measured}");
    // A still camera and a still hand: the acceleration label is zero.
    assert!(out.samples.iter().all(|s| s.accel == [0.0; 3]));
}

/// Collect commands every millisecond over [from_ms, to_ms) with a constant acceleration.
fn collect_commands(from_ms: u64, to_ms: u64, a: V3) -> Vec<RawCommand> {
    (from_ms..to_ms)
        .map(|k| RawCommand {
            seq: k + 1,
            time_ns: k * MS,
            accel: a,
            collect: true,
        })
        .collect()
}

/// A hand driven by random, often jumping, 1 kHz commands, seen by a camera whose features
/// move linearly with the hand (s = s0 − J·p) at 100 Hz with jitter.
fn linear_plant(seed: u64, ms: u64) -> (Vec<RawFrame>, Vec<RawCommand>, [[f64; 3]; 3]) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let j = [[0.9, 0.1, -0.2], [0.05, 1.1, 0.3], [0.0, -0.1, 0.12]];
    let mut a = [0.0; 3];
    let mut commands = Vec::new();
    let (mut p, mut v) = ([0.0f64; 3], [0.0f64; 3]);
    let mut frames = Vec::new();
    let mut next_frame = 0u64;
    for k in 0..ms {
        if rng.random::<f64>() < 0.02 {
            a = [0; 3].map(|_| rng.random_range(-1.5..1.5));
        }
        commands.push(RawCommand {
            seq: k + 1,
            time_ns: k * MS,
            accel: a,
            collect: true,
        });
        // Frames at whole steps, 10 ms apart ± 2 ms, seen before the step's command acts.
        if k == next_frame {
            let s =
                [0, 1, 2].map(|r| [0.0, 0.0, 0.1][r] - (0..3).map(|c| j[r][c] * p[c]).sum::<f64>());
            frames.push(RawFrame {
                time_ns: k * MS,
                s,
                valid: true,
            });
            next_frame = k + rng.random_range(8..=12);
        }
        for i in 0..3 {
            p[i] += v[i] * 1e-3 + 0.5 * a[i] * 1e-6;
            v[i] += a[i] * 1e-3;
        }
    }
    (frames, commands, j)
}

/// −J·a.
fn minus_j(j: &[[f64; 3]; 3], a: V3) -> V3 {
    j.map(|row| -(row[0] * a[0] + row[1] * a[1] + row[2] * a[2]))
}

#[test]
fn features_and_commands_are_smoothed_alike_so_the_linear_relation_holds_exactly() {
    let (frames, commands, j) = linear_plant(3, 20_000);
    let times = pick_times(&frames, &commands, 0.02);
    assert!(times.len() > 700, "{}", times.len());
    for order in [2, 3] {
        let p = SmootherParams {
            order,
            ..Default::default()
        };
        let out = relabel(&frames, &commands, &times, &p);
        // Only the first and last 300 ms lack a full window.
        assert!(out.skipped.total() <= 30, "{:?}", out.skipped);
        assert!(out.samples.len() + out.skipped.total() as usize == times.len());
        let mut worst = 0.0f64;
        let mut spread = 0.0f64;
        for s in &out.samples {
            let want = minus_j(&j, s.accel);
            worst = (0..3).fold(worst, |w, r| w.max((s.dv[r] - want[r]).abs()));
            spread = spread.max(s.accel[0].abs());
        }
        assert!(worst < 1e-9, "order {order}: ΔV − (−J·ΔT_h) up to {worst}");
        assert!(spread > 0.3, "the commands did vary ({spread})");
    }
}

#[test]
fn the_causal_pairing_is_what_smoothing_the_commands_too_avoids() {
    // The same run, paired with the command in force at the sample instant instead of the
    // smoothed one: the relation breaks wherever the command jumped within the window.
    let (frames, commands, j) = linear_plant(4, 20_000);
    let times = pick_times(&frames, &commands, 0.02);
    let out = relabel(&frames, &commands, &times, &SmootherParams::default());
    let mut worst = 0.0f64;
    for s in &out.samples {
        let i = commands.partition_point(|c| c.time_ns <= s.time_ns) - 1;
        let want = minus_j(&j, commands[i].accel);
        worst = (0..3).fold(worst, |w, r| w.max((s.dv[r] - want[r]).abs()));
    }
    assert!(worst > 0.3, "{worst}");
}

#[test]
fn windows_without_collect_commands_frames_or_with_gaps_are_skipped() {
    let frame = |ms: u64| RawFrame {
        time_ns: ms * MS,
        s: [0.0, 0.0, 0.1],
        valid: true,
    };
    let mut frames: Vec<RawFrame> = (0..300).map(|i| frame(10 * i)).collect();
    // An invalid stretch at 1.0–1.2 s, and 400 ms without frames at 2.3–2.7 s.
    for f in frames
        .iter_mut()
        .filter(|f| (1000..1200).contains(&(f.time_ns / MS)))
    {
        f.valid = false;
    }
    frames.retain(|f| !(2300..2700).contains(&(f.time_ns / MS)));
    // Collect from 0.5 s to 2.9 s, with rest in 1.6–1.61 s and one lost command at 2.0 s.
    let mut commands = collect_commands(0, 3000, [0.1, 0.0, 0.0]);
    for c in commands.iter_mut() {
        let ms = c.time_ns / MS;
        c.collect = (500..2900).contains(&ms) && !(1600..1610).contains(&ms);
    }
    commands.retain(|c| c.time_ns / MS != 2000);
    let p = SmootherParams {
        half_window_s: 0.15,
        max_gap_s: 0.1,
        ..Default::default()
    };
    let at = |ms: u64| relabel(&frames, &commands, &[ms * MS], &p);
    assert_eq!(
        at(800).samples.len(),
        1,
        "a full window of collect commands"
    );
    assert!((at(800).samples[0].accel[0] - 0.1).abs() < 1e-9);
    assert_eq!(
        at(600).skipped.commands,
        1,
        "window reaches back before collect"
    );
    assert_eq!(at(1210).skipped.frames, 1, "invalid frames before it");
    assert_eq!(at(1100).skipped.total(), 1, "inside the invalid stretch");
    assert_eq!(at(1500).skipped.commands, 1, "a rest command in the window");
    assert_eq!(
        at(2050).skipped.commands,
        1,
        "a missing command in the window"
    );
    assert_eq!(at(2290).skipped.frames, 1, "no frames after it");
    let wide = SmootherParams {
        half_window_s: 0.3,
        ..p
    };
    let gap = relabel(&frames, &commands, &[2500 * MS], &wide);
    assert_eq!(gap.skipped.gap, 1, "frames on both sides of a 410 ms gap");
    assert_eq!(at(1800).samples.len(), 1);
    // pick_times keeps to collect commands and the spacing.
    let times = pick_times(&frames, &commands, 0.05);
    assert!(times.iter().all(|&t| (500..2900).contains(&(t / MS))));
    assert!(times.windows(2).all(|w| w[1] - w[0] >= 50 * MS));
    assert_eq!(times[0], 500 * MS);
}

#[test]
fn parameters_are_checked() {
    assert!(SmootherParams::default().validate().is_ok());
    for (p, name) in [
        (
            SmootherParams {
                half_window_s: 0.0,
                ..Default::default()
            },
            "--window-ms",
        ),
        (
            SmootherParams {
                half_window_s: f64::NAN,
                ..Default::default()
            },
            "--window-ms",
        ),
        (
            SmootherParams {
                order: 1,
                ..Default::default()
            },
            "--order",
        ),
        (
            SmootherParams {
                order: 5,
                ..Default::default()
            },
            "--order",
        ),
        (
            SmootherParams {
                min_frames_per_side: 0,
                ..Default::default()
            },
            "--min-frames-per-side",
        ),
        (
            SmootherParams {
                max_gap_s: -1.0,
                ..Default::default()
            },
            "--max-gap-ms",
        ),
    ] {
        assert_eq!(p.validate().unwrap_err().name, name);
    }
}

//! `handeyectl noise`: measures a camera on a static scene. It reads the `features` stream for
//! a while (no daemon needed; the arm must be at rest and the object still) and prints the
//! per-axis feature noise, the frame interval and its jitter, lost and invalid frames, and
//! the estimator settings they suggest (docs/operations.md, "Measuring a camera").
//!
//! The noise is estimated from second differences of consecutive frames,
//! σ = std(`s[k+1] − 2 s[k] + s[k−1]`) / √6, which is blind to a constant drift of the scene; the
//! plain standard deviation about a straight-line fit is printed beside it, and a scene that
//! moved shows up as the second being much larger than the first.

use crate::conn::ConnArgs;
use crate::record_cmd::subscriber;
use anyhow::{bail, Context};
use handeye_contract::ipc::{service, validity, FeatureSample};
use std::time::{Duration, Instant};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct NoiseArgs {
    /// How long to read features, s.
    #[arg(long, default_value_t = 5.0)]
    pub duration: f64,
    /// The daemon's `features.unit_scale` (feature units per normalised unit, e.g. the focal
    /// length in pixels for a pixel camera): the suggested estimator noise, a normalised
    /// quantity, is the measured one divided by it.
    #[arg(long, default_value_t = 1.0)]
    pub unit_scale: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// What was measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CameraNoise {
    /// Frames received.
    pub frames: usize,
    /// Of them invalid (object out of view).
    pub invalid: usize,
    /// Frames missing by their sequence numbers.
    pub lost: u64,
    /// Per-axis noise from second differences, feature units.
    pub noise: [f64; 3],
    /// Per-axis standard deviation about a straight line, feature units.
    pub spread: [f64; 3],
    /// Median frame interval, ms.
    pub interval_median_ms: f64,
    /// Standard deviation of the frame interval, ms.
    pub interval_std_ms: f64,
    /// 1st and 99th percentile of the frame interval, ms.
    pub interval_p01_p99_ms: [f64; 2],
    /// Shortest and longest frame interval, ms.
    pub interval_min_max_ms: [f64; 2],
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// The value at fraction `q` of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Measures `frames` (in arrival order). Needs at least 3 valid frames and 2 intervals.
pub fn measure(frames: &[FeatureSample]) -> Option<CameraNoise> {
    let valid: Vec<&FeatureSample> = frames
        .iter()
        .filter(|f| f.valid == validity::VALID)
        .collect();
    if valid.len() < 3 {
        return None;
    }
    let mut noise = [0.0; 3];
    let mut spread = [0.0; 3];
    let t0 = valid[0].capture_time_ns;
    let t: Vec<f64> = valid
        .iter()
        .map(|f| (f.capture_time_ns - t0) as f64 * 1e-9)
        .collect();
    for k in 0..3 {
        let s: Vec<f64> = valid.iter().map(|f| f.feature[k]).collect();
        let d2: Vec<f64> = s.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
        noise[k] = std(&d2) / 6f64.sqrt();
        // Residual about the least-squares line.
        let (mt, ms) = (mean(&t), mean(&s));
        let stt: f64 = t.iter().map(|x| (x - mt).powi(2)).sum();
        let slope = if stt > 0.0 {
            t.iter()
                .zip(&s)
                .map(|(x, y)| (x - mt) * (y - ms))
                .sum::<f64>()
                / stt
        } else {
            0.0
        };
        let r: Vec<f64> = t
            .iter()
            .zip(&s)
            .map(|(x, y)| y - ms - slope * (x - mt))
            .collect();
        spread[k] = std(&r);
    }
    let mut iv: Vec<f64> = frames
        .windows(2)
        .filter(|w| w[1].capture_time_ns > w[0].capture_time_ns)
        .map(|w| (w[1].capture_time_ns - w[0].capture_time_ns) as f64 * 1e-6)
        .collect();
    if iv.is_empty() {
        return None;
    }
    let interval_std_ms = std(&iv);
    iv.sort_by(f64::total_cmp);
    let lost = frames
        .windows(2)
        .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
        .sum();
    Some(CameraNoise {
        frames: frames.len(),
        invalid: frames.len() - valid.len(),
        lost,
        noise,
        spread,
        interval_median_ms: quantile(&iv, 0.5),
        interval_std_ms,
        interval_p01_p99_ms: [quantile(&iv, 0.01), quantile(&iv, 0.99)],
        interval_min_max_ms: [iv[0], iv[iv.len() - 1]],
    })
}

/// The human-readable report.
pub fn to_text(m: &CameraNoise, unit_scale: f64) -> String {
    let e = |v: [f64; 3]| format!("x {:.3e}  y {:.3e}  z {:.3e}", v[0], v[1], v[2]);
    let mut s = format!(
        "frames: {} ({} invalid, {} lost by their sequence numbers)\n\
         feature noise (std, from second differences): {}  [feature units]\n\
         spread about a straight line:                 {}\n",
        m.frames,
        m.invalid,
        m.lost,
        e(m.noise),
        e(m.spread)
    );
    if (0..3).any(|k| m.spread[k] > 2.0 * m.noise[k] + 1e-15) {
        s += "warning: the spread is more than twice the noise: the scene moved (arm or object); \
              measure again with both still\n";
    }
    s += &format!(
        "frame interval: median {:.3} ms ({:.2} Hz), jitter std {:.3} ms, p1..p99 {:.3}..{:.3} ms, \
         min..max {:.3}..{:.3} ms\n",
        m.interval_median_ms,
        1e3 / m.interval_median_ms,
        m.interval_std_ms,
        m.interval_p01_p99_ms[0],
        m.interval_p01_p99_ms[1],
        m.interval_min_max_ms[0],
        m.interval_min_max_ms[1]
    );
    let xy = m.noise[0].max(m.noise[1]) / unit_scale;
    let z = m.noise[2] / unit_scale;
    s += &format!(
        "suggested estimator measurement noise (normalised units{}):\n  [estimator]\n  \
         noise_xy = {:.2e}\n  noise_z = {:.2e}\n",
        if unit_scale != 1.0 {
            format!(", measured / features.unit_scale {unit_scale}")
        } else {
            String::new()
        },
        xy,
        z
    );
    s
}

/// Runs the command.
pub fn run(conn: &ConnArgs, args: &NoiseArgs) -> anyhow::Result<()> {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0) {
        bail!("--duration must be in (0, 3600] s, got {}", args.duration);
    }
    if !(args.unit_scale.is_finite() && args.unit_scale > 0.0) {
        bail!(
            "--unit-scale must be a positive number, got {}",
            args.unit_scale
        );
    }
    handeye_contract::shutdown::install().context("installing signal handlers")?;
    let settings = conn.settings()?;
    let node = settings.node(&format!("handeyectl_noise_{}", std::process::id()))?;
    let sub = subscriber::<FeatureSample>(&node, &settings, service::FEATURES)?;
    if !args.json {
        eprintln!(
            "noise: reading features under prefix {} for {} s; keep the arm and the object still",
            settings.service_prefix, args.duration
        );
    }
    let mut frames = Vec::new();
    let start = Instant::now();
    let end = Duration::from_secs_f64(args.duration);
    while start.elapsed() < end && !handeye_contract::shutdown::requested() {
        while let Ok(Some(f)) = sub.receive() {
            frames.push(*f);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let Some(m) = measure(&frames) else {
        bail!(
            "{} frames ({} valid) in {:.1} s: too few to measure (is a plant publishing under \
             prefix {}, with the object in view?)",
            frames.len(),
            frames.iter().filter(|f| f.valid == validity::VALID).count(),
            start.elapsed().as_secs_f64(),
            settings.service_prefix
        );
    };
    if args.json {
        let mut v = serde_json::to_value(&m)?;
        v["suggested"] = serde_json::json!({
            "estimator.noise_xy": m.noise[0].max(m.noise[1]) / args.unit_scale,
            "estimator.noise_z": m.noise[2] / args.unit_scale,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", to_text(&m, args.unit_scale));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64, ms: f64, f: [f64; 3]) -> FeatureSample {
        FeatureSample {
            seq,
            capture_time_ns: (ms * 1e6) as u64,
            feature: f,
            valid: validity::VALID,
            link_latency_ns: 0,
        }
    }

    /// A deterministic unit-variance sequence (sum of 12 uniforms).
    fn normals(n: usize, seed: u64) -> Vec<f64> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                (0..12)
                    .map(|_| {
                        x = x
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (x >> 11) as f64 / (1u64 << 53) as f64
                    })
                    .sum::<f64>()
                    - 6.0
            })
            .collect()
    }

    #[test]
    fn noise_interval_and_losses_of_a_synthetic_camera() {
        let n = 5000;
        let (a, b, c) = (normals(n, 1), normals(n, 2), normals(n, 3));
        // 50 Hz with ±1 ms jitter, every 100th frame lost, x noise 6e-4, y 3e-4, z 9e-4, and
        // a slow drift of x that the second differences do not see.
        let mut frames = Vec::new();
        for i in 0..n {
            if i % 100 == 99 {
                continue;
            }
            let jitter = if i % 2 == 0 { 1.0 } else { -1.0 };
            let t = 20.0 * i as f64 + jitter;
            frames.push(frame(
                i as u64 + 1,
                t,
                [
                    1e-5 * t * 1e-3 + 6e-4 * a[i],
                    0.1 + 3e-4 * b[i],
                    0.1 + 9e-4 * c[i],
                ],
            ));
        }
        let m = measure(&frames).unwrap();
        assert_eq!((m.frames, m.invalid, m.lost), (n - 50, 0, 49));
        for (k, want) in [6e-4, 3e-4, 9e-4].into_iter().enumerate() {
            // Second differences of white noise: the estimate is within a few per cent.
            assert!(
                (m.noise[k] / want - 1.0).abs() < 0.05,
                "axis {k}: {:e}",
                m.noise[k]
            );
            assert!(
                (m.spread[k] / want - 1.0).abs() < 0.05,
                "axis {k}: {:e}",
                m.spread[k]
            );
        }
        assert!(
            (m.interval_median_ms - 22.0).abs() < 1e-6
                || (m.interval_median_ms - 18.0).abs() < 1e-6
        );
        assert_eq!(m.interval_min_max_ms, [18.0, 40.0]);
        // ±2 ms about 20 ms, and 49 intervals of about 40 ms where a frame was lost:
        // sqrt(4 + 49/4949 · 20²) = 2.82 ms.
        assert!(
            (m.interval_std_ms - 2.82).abs() < 0.05,
            "{}",
            m.interval_std_ms
        );
        let text = to_text(&m, 1.0);
        // The larger of the x and y noise, and z.
        assert!(
            text.contains(&format!("noise_xy = {:.2e}\n", m.noise[0])),
            "{text}"
        );
        assert!(
            text.contains(&format!("noise_z = {:.2e}\n", m.noise[2])),
            "{text}"
        );
        assert!(!text.contains("warning"), "{text}");
        // A moving scene is called out; a pixel camera's suggestion is scaled back.
        let moving: Vec<FeatureSample> = (0..200)
            .map(|i| {
                let x = 1e-3 * ((i as f64) * 0.1).sin();
                frame(i + 1, 20.0 * i as f64, [x, 0.0, 0.1])
            })
            .collect();
        assert!(to_text(&measure(&moving).unwrap(), 1.0).contains("the scene moved"));
        let px = to_text(&m, 800.0);
        assert!(
            px.contains(&format!("noise_xy = {:.2e}\n", m.noise[0] / 800.0)),
            "{px}"
        );
        assert!(measure(&frames[..2]).is_none());
    }
}

//! Unit tests of the simulated camera: frame clocks, latency ring, noise, losses, readout.

use super::*;
use handeye_config::plant::PlantConfig;
use handeye_contract::ipc::validity;

fn frame_steps(physics: f64, camera: f64, steps: u64) -> Vec<u64> {
    let mut c = FrameClock::new(physics, camera);
    (0..steps).filter(|&k| c.is_frame(k)).collect()
}

#[test]
fn integer_ratio_frames() {
    let f = frame_steps(1000.0, 100.0, 1000);
    assert_eq!(f.len(), 100);
    assert!(
        f.iter().enumerate().all(|(i, &k)| k == 10 * i as u64),
        "{f:?}"
    );
}

#[test]
fn sixty_hz_under_one_kilohertz() {
    let f = frame_steps(1000.0, 60.0, 10_000);
    assert_eq!(f.len(), 600, "60 frames per simulated second");
    assert_eq!(&f[..4], &[0, 17, 34, 50]);
    for w in f.windows(2) {
        let gap = w[1] - w[0];
        assert!(gap == 16 || gap == 17, "gap {gap}");
    }
    // Every frame is the first step with floor(t·60) = n, i.e. k = ceil(n·1000/60).
    for (n, &k) in f.iter().enumerate() {
        assert_eq!(k, (n as u64 * 1000).div_ceil(60));
    }
}

#[test]
fn camera_at_physics_rate_and_odd_rates() {
    assert_eq!(frame_steps(1000.0, 1000.0, 500).len(), 500);
    let f = frame_steps(997.0, 33.3, 99_700);
    assert_eq!(f.len(), 3330);
    let f = frame_steps(20_000.0, 1.0, 60_001);
    assert_eq!(f, vec![0, 20_000, 40_000, 60_000]);
}

#[test]
fn latency_steps_rounding() {
    assert_eq!(latency_steps(0.0, 1000.0), 0);
    assert_eq!(latency_steps(0.010, 1000.0), 10);
    assert_eq!(latency_steps(0.0105, 1000.0), 11);
    assert_eq!(latency_steps(0.0001, 1000.0), 1);
}

#[test]
fn ring_is_fifo_and_bounded() {
    let mut q = LatencyQueue::with_capacity(3);
    let s = |seq| FeatureSample {
        seq,
        ..Default::default()
    };
    q.push(5, s(1));
    q.push(6, s(2));
    assert_eq!(q.pop_due(4), None);
    assert_eq!(q.pop_due(5).map(|x| x.seq), Some(1));
    assert_eq!(q.pop_due(5), None);
    q.push(7, s(3));
    q.push(8, s(4));
    assert_eq!(q.len(), 3);
    q.push(9, s(5));
    assert_eq!(q.dropped(), 1);
    let out: Vec<u64> = std::iter::from_fn(|| q.pop_due(100))
        .map(|x| x.seq)
        .collect();
    assert_eq!(out, vec![3, 4, 5]);
    assert!(q.is_empty());
}

fn run_camera(toml: &str, steps: u64) -> (Camera, Vec<(u64, FeatureSample)>) {
    let cfg = PlantConfig::from_toml_str(toml, "t", &Default::default()).unwrap();
    let mut cam = Camera::new(&cfg.camera, &cfg.physics);
    let mut out = Vec::new();
    for k in 0..steps {
        if cam.is_frame(k) {
            let f = if k % 70 == 0 {
                None
            } else {
                Some([0.1, 0.2, 0.3])
            };
            cam.capture(k, f, k * 1000);
        }
        while let Some(s) = cam.pop_due(k) {
            out.push((k, s));
        }
    }
    (cam, out)
}

#[test]
fn zero_latency_publishes_at_capture() {
    let (cam, out) = run_camera("", 100);
    assert_eq!(out.len(), 10);
    for (i, (k, s)) in out.iter().enumerate() {
        assert_eq!(s.seq, i as u64 + 1);
        assert_eq!(*k, 10 * i as u64);
        assert_eq!(s.capture_time_ns, k * 1000);
    }
    assert_eq!(out[0].1.valid, validity::INVALID);
    assert_eq!(out[0].1.feature, [0.0; 3]);
    assert_eq!(out[1].1.valid, validity::VALID);
    assert_eq!(out[1].1.feature, [0.1, 0.2, 0.3]);
    assert_eq!(cam.frames(), 10);
}

#[test]
fn latency_delays_every_frame_and_never_drops() {
    // Worst case for the ring: camera at the physics rate, maximum latency.
    let (cam, out) = run_camera(
        "[physics]\nrate_hz = 1000.0\n[camera]\nrate_hz = 1000.0\nlatency_ms = 999.0\n",
        5000,
    );
    assert_eq!(cam.queue().dropped(), 0);
    assert_eq!(out.len(), 5000 - 999);
    for (k, s) in &out {
        assert_eq!(*k, s.capture_time_ns / 1000 + 999);
    }
    let (cam, out) = run_camera("[camera]\nrate_hz = 60.0\nlatency_ms = 25.0\n", 2000);
    assert_eq!(cam.queue().dropped(), 0);
    assert!(out.windows(2).all(|w| w[1].1.seq == w[0].1.seq + 1));
    for (k, s) in &out {
        assert_eq!(*k, s.capture_time_ns / 1000 + 25);
    }
}

#[test]
fn noise_is_seeded_and_gaussian() {
    let mut a = Noise::new(0.01, 7);
    let mut b = Noise::new(0.01, 7);
    let mut c = Noise::new(0.01, 8);
    let xa: Vec<[f64; 3]> = (0..20_000).map(|_| a.draw()).collect();
    let xb: Vec<[f64; 3]> = (0..20_000).map(|_| b.draw()).collect();
    assert_eq!(xa, xb);
    assert_ne!(xa[0], c.draw());
    for i in 0..3 {
        let n = xa.len() as f64;
        let mean = xa.iter().map(|v| v[i]).sum::<f64>() / n;
        let var = xa.iter().map(|v| (v[i] - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 3e-4, "mean {mean}");
        assert!((var.sqrt() - 0.01).abs() < 3e-4, "std {}", var.sqrt());
    }
    assert_eq!(Noise::new(0.0, 1).draw(), [0.0; 3]);
}

#[test]
fn noise_applies_to_valid_frames_only() {
    let (_, out) = run_camera("[camera]\nnoise_std = 0.001\n", 1000);
    assert_eq!(out[0].1.feature, [0.0; 3], "invalid frame stays zero");
    let f = out[1].1.feature;
    assert!(f != [0.1, 0.2, 0.3] && (f[0] - 0.1).abs() < 0.01);
}

/// Runs a camera for `steps` physics steps on a fixed feature (`feature(k)` at step k);
/// returns it and every publication (step, sample).
fn run_with(
    toml: &str,
    steps: u64,
    feature: impl Fn(u64) -> Option<[f64; 3]>,
) -> (Camera, Vec<(u64, FeatureSample)>) {
    let cfg = PlantConfig::from_toml_str(toml, "t", &Default::default()).unwrap();
    let mut cam = Camera::new(&cfg.camera, &cfg.physics);
    let mut out = Vec::new();
    for k in 0..steps {
        if cam.readout_step().is_some_and(|r| r <= k) {
            cam.read_out(k, feature(k));
        }
        if cam.is_frame(k) {
            cam.capture(k, feature(k), k * 1_000_000);
        }
        while let Some(s) = cam.pop_due(k) {
            out.push((k, s));
        }
    }
    (cam, out)
}

const MS: u64 = 1_000_000;

#[test]
fn quantisation_rounds_to_the_pixel_grid() {
    let toml = "[camera]\nnoise_std = 0.002\nquantise = true\nfocal_px = 800.0\n\
                principal_point = [320.5, 240.0]\n";
    let (_, out) = run_with(toml, 5000, |_| Some([0.0123, -0.0456, 0.1]));
    let (_, raw) = run_with(
        "[camera]\nnoise_std = 0.002\nfocal_px = 800.0\n",
        5000,
        |_| Some([0.0123, -0.0456, 0.1]),
    );
    assert_eq!(out.len(), 500);
    let mut distinct = std::collections::BTreeSet::new();
    for ((_, q), (_, r)) in out.iter().zip(&raw) {
        let px = [800.0 * q.feature[0] + 320.5, 800.0 * q.feature[1] + 240.0];
        let pz = 800.0 * q.feature[2];
        for v in [px[0], px[1], pz] {
            assert!((v - v.round()).abs() < 1e-9, "{v} is not a whole pixel");
        }
        // The same noise draw, rounded: at most half a pixel away.
        for i in 0..3 {
            assert!((q.feature[i] - r.feature[i]).abs() <= 0.5 / 800.0 + 1e-12);
        }
        distinct.insert(px[0] as i64);
    }
    // 0.002 normalised is 1.6 px of noise: several pixel values occur.
    assert!(distinct.len() >= 5, "{distinct:?}");
}

#[test]
fn pixel_units_put_the_origin_at_the_corner() {
    let f = [0.05, -0.1, 0.1];
    let (_, out) = run_with(
        "[camera]\nunits = \"pixels\"\nfocal_px = 600.0\nprincipal_point = [320.0, 240.0]\n",
        100,
        |_| Some(f),
    );
    assert_eq!(
        out[0].1.feature,
        [600.0 * 0.05 + 320.0, 600.0 * -0.1 + 240.0, 60.0]
    );
    let (_, out) = run_with(
        "[camera]\nunits = \"pixels\"\nquantise = true\nnoise_std = 0.001\n",
        1000,
        |_| Some(f),
    );
    for (_, s) in &out {
        assert!(
            s.feature.iter().all(|v| v.fract() == 0.0),
            "{:?}",
            s.feature
        );
        assert!((s.feature[0] - 360.0).abs() <= 5.0 && (s.feature[2] - 80.0).abs() <= 5.0);
    }
    // Invalid frames stay zero in any units.
    let (_, out) = run_with("[camera]\nunits = \"pixels\"\n", 20, |_| None);
    assert!(out
        .iter()
        .all(|(_, s)| s.feature == [0.0; 3] && s.valid == 0));
}

/// Lengths of the runs of consecutive missing sequence numbers.
fn gaps(out: &[(u64, FeatureSample)]) -> Vec<u64> {
    out.windows(2)
        .map(|w| w[1].1.seq - w[0].1.seq - 1)
        .filter(|&g| g > 0)
        .collect()
}

#[test]
fn drops_happen_at_the_configured_rate_and_skip_seq_numbers() {
    let n = 20_000u64;
    let (cam, out) = run_with(
        "[camera]\nrate_hz = 1000.0\ndrop_probability = 0.1\n",
        n,
        |_| Some([0.0, 0.0, 0.1]),
    );
    assert_eq!(cam.frames(), n);
    assert_eq!(cam.lost() + out.len() as u64, n);
    let rate = cam.lost() as f64 / n as f64;
    // Binomial: std = sqrt(0.1·0.9/20000) = 0.0021; 5 sigma.
    assert!((rate - 0.1).abs() < 0.011, "drop rate {rate}");
    // Seq numbers are those of the captured frames: the gaps add up to the losses.
    assert!(out.windows(2).all(|w| w[1].1.seq > w[0].1.seq));
    let missing: u64 =
        gaps(&out).iter().sum::<u64>() + out[0].1.seq - 1 + n - out.last().unwrap().1.seq;
    assert_eq!(missing, cam.lost());
    assert_eq!(cam.queue().dropped(), 0);
}

#[test]
fn bursts_lose_runs_of_frames_at_the_expected_rate() {
    let n = 50_000u64;
    let (cam, out) = run_with(
        "[camera]\nrate_hz = 1000.0\nburst_probability = 0.02\nburst_max_frames = 5\n",
        n,
        |_| Some([0.0, 0.0, 0.1]),
    );
    // Renewal: (1 - p)/p received frames on average between bursts of mean length 3.
    let expected = 3.0 / ((1.0 - 0.02) / 0.02 + 3.0);
    let rate = cam.lost() as f64 / n as f64;
    assert!(
        (rate - expected).abs() < 0.1 * expected,
        "{rate} vs {expected}"
    );
    let g = gaps(&out);
    // Every length 1..=5 occurs; longer runs only where a burst starts right after another.
    for len in 1..=5 {
        assert!(g.contains(&len), "no gap of {len}: {g:?}");
    }
    let long = g.iter().filter(|&&x| x > 5).count();
    assert!(
        (long as f64) < 0.1 * g.len() as f64,
        "{long} of {}",
        g.len()
    );
}

#[test]
fn dropouts_remove_exactly_the_frames_in_their_intervals() {
    let (cam, out) = run_with(
        "[camera]\ndropouts = [[0.5, 0.15], [2.0, 0.001]]\n",
        3000,
        |_| Some([0.0, 0.0, 0.1]),
    );
    let times: Vec<u64> = out.iter().map(|(_, s)| s.capture_time_ns / MS).collect();
    let expected: Vec<u64> = (0..300)
        .map(|i| 10 * i)
        .filter(|&t| !(500..650).contains(&t) && t != 2000)
        .collect();
    assert_eq!(times, expected);
    assert_eq!(cam.lost(), 16);
}

#[test]
fn frame_jitter_stays_within_its_bound_and_keeps_the_rate() {
    let (_, ideal) = run_with("[camera]\nrate_hz = 50.0\n", 10_000, |_| {
        Some([0.0, 0.0, 0.1])
    });
    let (cam, out) = run_with(
        "[camera]\nrate_hz = 50.0\nframe_jitter_ms = 4.0\n",
        10_000,
        |_| Some([0.0, 0.0, 0.1]),
    );
    assert_eq!(cam.frames(), 500);
    assert_eq!(out.len(), ideal.len());
    let mut moved = 0;
    for (n, (_, s)) in out.iter().enumerate() {
        let t = s.capture_time_ns as f64 / MS as f64;
        let nominal = 20.0 * n as f64;
        // ±4 ms, plus the rounding up to the next 1 ms physics step.
        assert!(
            t >= (nominal - 4.0).max(0.0) - 1e-9 && t <= nominal + 5.0,
            "frame {n} at {t}"
        );
        moved += usize::from(t != nominal);
    }
    assert!(moved > 400, "{moved} of 500 frames moved");
    let intervals: Vec<u64> = out
        .windows(2)
        .map(|w| (w[1].1.capture_time_ns - w[0].1.capture_time_ns) / MS)
        .collect();
    assert!(
        intervals.iter().all(|&i| (11..=29).contains(&i)),
        "{intervals:?}"
    );
    assert!(intervals.iter().min() < Some(&16) && intervals.iter().max() > Some(&24));
}

#[test]
fn latency_jitter_stays_within_its_bound_and_keeps_frames_in_order() {
    let (cam, out) = run_with(
        "[camera]\nrate_hz = 200.0\nlatency_ms = 15.0\nlatency_jitter_ms = 10.0\n",
        20_000,
        |_| Some([0.0, 0.0, 0.1]),
    );
    assert_eq!(cam.queue().dropped(), 0);
    let delays: Vec<u64> = out
        .iter()
        .map(|(k, s)| k - s.capture_time_ns / MS)
        .collect();
    assert!(delays.iter().all(|d| (15..=25).contains(d)), "{delays:?}");
    // 15 + U(0, 10) ms rounded up to whole steps: 16 ..= 25, each about equally often.
    assert!((16..=25).all(|d| delays.contains(&d)), "{delays:?}");
    let mean = delays.iter().sum::<u64>() as f64 / delays.len() as f64;
    assert!((mean - 20.5).abs() < 0.3, "mean delay {mean}");
    assert!(out.windows(2).all(|w| w[1].1.seq == w[0].1.seq + 1));
}

#[test]
fn rolling_shutter_measures_the_feature_point_when_its_row_is_read() {
    // The feature moves along x by 1e-3 per step; its row is 3/4 down the image (y = 0.5
    // with fov_half_width 1), so it is read 0.75 · 8 ms = 6 ms after the time stamp.
    let toml = "[camera]\nrolling_shutter_ms = 8.0\nlatency_ms = 2.0\n";
    let (_, out) = run_with(toml, 200, |k| Some([1e-3 * k as f64, 0.5, 0.1]));
    assert_eq!(out.len(), 20);
    for (k, s) in &out {
        let stamp = s.capture_time_ns / MS;
        assert!(
            (s.feature[0] - 1e-3 * (stamp + 6) as f64).abs() < 1e-12,
            "{s:?}"
        );
        // Published once read (6 ms), which is after the 2 ms latency.
        assert_eq!(*k, stamp + 6);
    }
    // The top row is read at the time stamp: no delay at y = -1.
    let (_, out) = run_with(toml, 200, |k| Some([1e-3 * k as f64, -1.0, 0.1]));
    assert!(out.iter().all(|(k, s)| *k == s.capture_time_ns / MS + 2
        && (s.feature[0] - 1e-3 * (s.capture_time_ns / MS) as f64).abs() < 1e-12));
}

#[test]
fn every_process_is_seeded_and_independent_of_the_others() {
    let all = "[camera]\nrate_hz = 60.0\nnoise_std = 0.001\nframe_jitter_ms = 3.0\n\
               latency_ms = 20.0\nlatency_jitter_ms = 8.0\ndrop_probability = 0.05\n\
               burst_probability = 0.01\nrolling_shutter_ms = 5.0\nquantise = true\n\
               dropouts = [[1.0, 0.2]]\n";
    let f = |k: u64| Some([1e-4 * k as f64, 0.1, 0.1]);
    let (ca, a) = run_with(all, 5000, f);
    let (_, b) = run_with(all, 5000, f);
    assert_eq!(a, b, "same config, same frames");
    assert_eq!(ca.queue().dropped(), 0);
    let (_, c) = run_with(&format!("{all}noise_seed = 2\n"), 5000, f);
    assert_ne!(a, c);
    // Drops do not change the noise of the frames that are kept.
    let (_, ideal) = run_with("[camera]\nnoise_std = 0.001\n", 5000, |_| Some([0.0; 3]));
    let (_, dropping) = run_with(
        "[camera]\nnoise_std = 0.001\ndrop_probability = 0.3\nlatency_jitter_ms = 5.0\n",
        5000,
        |_| Some([0.0; 3]),
    );
    assert!(dropping.len() < ideal.len());
    for (_, s) in &dropping {
        let same = ideal.iter().find(|(_, i)| i.seq == s.seq).unwrap();
        assert_eq!(same.1.feature, s.feature);
    }
}

use super::*;
use crate::estimator::test_util::gauss;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const MS: u64 = 1_000_000;

fn params(noise: f64, adapt: bool) -> EstimatorParams {
    EstimatorParams {
        noise: [noise; 3],
        adapt_noise: adapt,
        noise_window_s: 1.0,
        noise_floor: 1e-7,
        noise_ceiling: 1e-2,
        process_noise: 1e-5,
        adapt_process_noise: false,
        process_noise_floor: 1e-9,
        process_noise_time_s: 0.5,
        max_process_noise: 0.1,
        input_uncertainty: 0.3,
        feedforward_input_uncertainty: 0.0,
        initial_velocity: 1.0,
        initial_disturbance: 10.0,
        input_capacity: 2048,
    }
}

#[test]
fn tracks_a_constant_acceleration_exactly_and_predicts_through_latency() {
    let mut f = FeatureFilter::new(params(1e-6, false));
    let truth = |t: f64| [0.1 + 0.2 * t + 0.15 * t * t, -0.3 * t, 0.1 - 0.05 * t * t];
    for k in 0..200u64 {
        let t = k * 20 * MS;
        f.update(t, truth(t as f64 * 1e-9));
    }
    // 40 ms after the last capture (latency): the prediction is the trajectory.
    let last = 199 * 20 * MS;
    let p = f.predict(last + 40 * MS);
    let want = truth((last + 40 * MS) as f64 * 1e-9);
    for i in 0..3 {
        assert!((p.s[i] - want[i]).abs() < 1e-6, "{:?} vs {want:?}", p.s);
    }
    assert!(
        (p.d[0] - 0.3).abs() < 1e-3 && (p.d[2] + 0.1).abs() < 1e-3,
        "{:?}",
        p.d
    );
    assert!((p.v[1] + 0.3).abs() < 1e-4, "{:?}", p.v);
}

#[test]
fn replays_the_commanded_inputs_between_frames() {
    // s'' = u: a double integrator driven by commands that change every millisecond, seen by a
    // 50 Hz camera with 30 ms latency. The filter knows u, so d stays 0 and the prediction to
    // "now" is exact although the newest frame is 30-50 ms old.
    let mut f = FeatureFilter::new(params(1e-6, false));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut s, mut v) = (0.0f64, 0.0f64);
    let mut frames: Vec<(u64, f64)> = Vec::new();
    let mut worst: f64 = 0.0;
    for k in 0..3000u64 {
        let now = k * MS;
        if k % 20 == 0 {
            frames.push((now, s));
        }
        while let Some(&(tc, z)) = frames.first() {
            if tc + 30 * MS > now {
                break;
            }
            f.update(tc, [z; 3]);
            frames.remove(0);
        }
        if f.frames() >= 3 && k > 500 {
            let p = f.predict(now);
            worst = worst.max((p.s[0] - s).abs()).max((p.v[0] - v).abs() * 1e-2);
        }
        let u: f64 = rng.random_range(-1.0..1.0);
        f.command(now, [u; 3]);
        s += v * 1e-3 + 0.5 * u * 1e-6;
        v += u * 1e-3;
    }
    assert!(worst < 1e-6, "prediction error {worst:e}");
}

#[test]
fn smooths_noise_and_adapts_the_noise_to_what_the_camera_gives() {
    for (true_noise, prior) in [(6e-4, 6e-4), (6e-4, 2e-4), (1e-4, 6e-4)] {
        let mut f = FeatureFilter::new(params(prior, true));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut sq, mut n) = (0.0, 0);
        for k in 0..1500u64 {
            let z = [0.1 + true_noise * gauss(&mut rng); 3];
            f.update(k * 20 * MS, z);
            if k > 500 {
                sq += (f.posterior().s[0] - 0.1).powi(2);
                n += 1;
            }
        }
        let rms = (sq / n as f64).sqrt();
        assert!(
            rms < 0.5 * true_noise,
            "static rms {rms:e} at noise {true_noise:e}"
        );
        let seen = f.noise()[0];
        assert!(
            (seen / true_noise - 1.0).abs() < 0.25,
            "noise estimate {seen:e} for {true_noise:e} (prior {prior:e})"
        );
    }
}

#[test]
fn an_ideal_camera_drives_the_noise_to_the_floor() {
    let mut f = FeatureFilter::new(params(6e-4, true));
    for k in 0..1000u64 {
        let t = k as f64 * 0.01;
        // Motion the model holds (constant acceleration): nothing of it is taken for noise.
        // (An object whose acceleration changes faster than `process_noise` allows would be:
        // docs/method.md §3.)
        f.update(k * 10 * MS, [0.05 * t * t, 0.1, 0.1 + 0.01 * t]);
    }
    let n = f.noise();
    assert!(n.iter().all(|&x| x < 1e-5), "{n:?}");
    // And the prediction 1 s on is bounded in uncertainty by the model.
    let p = f.predict(f.time_ns() + 1_000 * MS);
    assert!(p.sigma.is_finite() && p.sigma > 0.0);
}

#[test]
fn the_noise_estimate_holds_at_every_camera_rate() {
    for (true_noise, rate) in [(6e-4, 50u64), (6e-4, 100), (1e-4, 30), (6e-4, 15)] {
        let mut f = FeatureFilter::new(params(6e-4, true));
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut seen = Vec::new();
        for k in 0..(rate * 60) {
            f.update(
                k * 1000 * MS / rate,
                [0.1 + true_noise * gauss(&mut rng); 3],
            );
            if k > rate * 5 {
                seen.push(f.noise()[0] / true_noise);
            }
        }
        seen.sort_by(f64::total_cmp);
        let (p5, med, p95) = (
            seen[seen.len() / 20],
            seen[seen.len() / 2],
            seen[seen.len() * 19 / 20],
        );
        assert!(
            (0.75..1.3).contains(&med) && p5 > 0.4 && p95 < 2.0,
            "{true_noise:e} at {rate} Hz: estimate/true median {med:.3}, p5 {p5:.3}, p95 {p95:.3}"
        );
    }
}

/// Time for the disturbance estimate to reach 63 % of a step of the feature's acceleration
/// (no noise added: the response is the filter's own, set by its q and r).
fn d_step_time(noise: f64, q: f64, interval_ms: u64) -> f64 {
    let mut p = params(noise, false);
    p.process_noise = q;
    let mut f = FeatureFilter::new(p);
    let dt = interval_ms * MS;
    // At rest for 5 s (the filter settles), then s'' = 1 from t0.
    let t0 = 5_000 * MS;
    let mut k = 0u64;
    loop {
        let t = k * dt;
        let tau = t.saturating_sub(t0) as f64 * 1e-9;
        f.update(t, [0.5 * tau * tau, 0.0, 0.0]);
        if t > t0 && f.posterior().d[0] >= 1.0 - (-1.0f64).exp() {
            return (t - t0) as f64 * 1e-9;
        }
        k += 1;
        assert!(k < 1_000_000, "d never responded");
    }
}

#[test]
fn the_disturbance_time_constant_follows_q_r_and_the_frame_interval() {
    // From the ideal camera (68 rad/s) to a noisy 30 Hz one (about 1.4 rad/s): the measured 63 %
    // time of d's step response is 2.4-2.7 times the formula's 1/ω (measured: three poles
    // near ω respond more slowly than one), over a 50-fold range, and the ordering is kept (the
    // controller derives the feed-forward's low-pass from it).
    let mut last = 0.0;
    for (noise, q, ms) in [
        (1e-7, 1e-5, 10),
        (1e-4, 1e-5, 20),
        (6.25e-4, 1e-5, 20),
        (6.25e-4, 1e-7, 33),
    ] {
        let mut p = params(noise, false);
        p.process_noise = q;
        let tc = FeatureFilter::new(p).disturbance_time_constant(ms as f64 * 1e-3)[0];
        let measured = d_step_time(noise, q, ms);
        let ratio = measured / tc;
        assert!(
            (2.0..3.0).contains(&ratio),
            "noise {noise} q {q} {ms} ms: {measured} s vs {tc} s"
        );
        assert!(tc > last);
        last = tc;
    }
    let f = FeatureFilter::new(params(0.0, false));
    assert_eq!(
        f.disturbance_time_constant(0.02),
        [0.0; 3],
        "no noise: no time constant"
    );
}

/// Runs a noise-free camera at `interval_ms(k)` on a double integrator driven by the commanded
/// inputs `u(t)` realised with the gain `gain` (a mapping that is off), for `secs`, and returns
/// the noise estimate at the end.
fn noise_after(
    prior: f64,
    floor: f64,
    gain: f64,
    secs: f64,
    interval_ms: impl Fn(u64) -> u64,
) -> V3 {
    let mut p = params(prior, true);
    p.noise_floor = floor;
    let mut f = FeatureFilter::new(p);
    let (mut s, mut v) = (0.05f64, 0.02f64);
    let mut next_frame = 0u64;
    let mut k_frame = 0u64;
    let end = (secs * 1000.0) as u64;
    for ms in 0..end {
        let now = ms * MS;
        if ms == next_frame {
            f.update(now, [s; 3]);
            next_frame += interval_ms(k_frame);
            k_frame += 1;
        }
        // A smooth command (2 Hz), as a loop in track gives: its jerk is known to the filter.
        let t = ms as f64 * 1e-3;
        let u = 0.5 * (std::f64::consts::TAU * 2.0 * t).sin();
        f.command(now, [u; 3]);
        s += v * 1e-3 + 0.5 * gain * u * 1e-6;
        v += gain * u * 1e-3;
    }
    f.noise()
}

#[test]
fn a_mapping_error_is_not_taken_for_noise() {
    // The realised acceleration is 1.5 or 0.3 times the commanded one: the residual is 50 % or
    // 70 % of the inputs' own motion. From a 0.5 px prior, the estimate falls to the floor.
    for gain in [1.5, 0.3, 1.0] {
        let n = noise_after(6e-4, 1e-7, gain, 5.0, |_| 10);
        assert!(n.iter().all(|&x| x < 1e-6), "gain {gain}: {n:?}");
    }
}

#[test]
fn unequal_intervals_are_not_taken_for_noise() {
    // A 60 Hz camera on a 1 ms clock: 17, 17, 16 ms, on an object moving at 0.02 /s with a
    // gentle acceleration. Plain third differences see the velocity (0.02 /s × 1 ms / √20 ≈
    // 4e-6) as noise; divided differences do not, and the estimate falls to the floor.
    let mut p = params(1e-7, true);
    p.noise_floor = 1e-8;
    let mut f = FeatureFilter::new(p);
    let mut t_ms = 0u64;
    for k in 0..300u64 {
        let t = t_ms as f64 * 1e-3;
        f.update(t_ms * MS, [0.05 + 0.02 * t + 0.001 * t * t; 3]);
        t_ms += if k % 3 == 2 { 16 } else { 17 };
    }
    let n = f.noise();
    assert!(n.iter().all(|&x| x < 2e-8), "{n:?}");
}

#[test]
fn a_noisy_camera_is_found_from_an_ideal_prior_within_a_few_frames() {
    // The camera's noise unconfigured (the ideal default): the first white samples replace the
    // prior, so the estimate is right within about half a second at 50 Hz.
    let mut f = FeatureFilter::new(params(1e-7, true));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for k in 0..25u64 {
        f.update(k * 20 * MS, [0.1 + 6e-4 * gauss(&mut rng); 3]);
    }
    let n = f.noise();
    assert!(n.iter().all(|&x| (3e-4..1.2e-3).contains(&x)), "{n:?}");
}

#[test]
fn no_noise_sample_spans_inputs_the_filter_was_not_told() {
    // The hand explores by itself (inputs unknown): the feature's jerk is not noise.
    let mut f = FeatureFilter::new(params(1e-7, true));
    let mut s = 0.0f64;
    for k in 0..300u64 {
        let t = k as f64 * 0.01;
        s = 0.01 * (std::f64::consts::TAU * 3.0 * t).sin();
        f.inputs_unknown(k * 10 * MS + 10 * MS);
        f.update(k * 10 * MS, [s; 3]);
    }
    assert!(s.is_finite());
    let n = f.noise();
    assert!(n.iter().all(|&x| x <= 1e-7), "{n:?}");
}

#[test]
fn the_bandwidth_and_the_process_noise_for_it_are_inverse() {
    let f = FeatureFilter::new(params(1e-7, false));
    let w = f.bandwidth(1e-5, 0.01);
    // (1e-5 / (1e-14 · 0.01))^(1/6) = 10^(11/6).
    assert!((w - 10f64.powf(11.0 / 6.0)).abs() < 1e-9 * w, "{w}");
    let q = f.process_noise_for(w, 0.01);
    assert!((q - 1e-5).abs() < 1e-12 * 1e-5 * 1e3, "{q}");
    assert_eq!(f.bandwidth(0.0, 0.01), 0.0);
    assert_eq!(f.bandwidth(1e-5, 0.0), 0.0);
    assert!((f.disturbance_time_constant(0.01)[2] * w - 1.0).abs() < 1e-9);
}

/// RMS position error of the posterior over frames `from..` of a 50 Hz camera at 0.5 px
/// (6.25e-4) of noise, the measured noise in use, on the object `truth`; with the process
/// noise fixed at 1e-5 or adapted.
fn static_and_moving_rms(adapt_q: bool, truth: impl Fn(f64) -> f64, from: u64) -> (f64, f64) {
    let mut p = params(6.25e-4, true);
    p.adapt_process_noise = adapt_q;
    let mut f = FeatureFilter::new(p);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut sq, mut n) = (0.0, 0);
    for k in 0..1500u64 {
        let t = k as f64 * 0.02;
        f.update(
            k * 20 * MS,
            [truth(t) + 6.25e-4 * gauss(&mut rng), 0.0, 0.1],
        );
        if k >= from {
            sq += (f.posterior().s[0] - truth(t)).powi(2);
            n += 1;
        }
    }
    ((sq / n as f64).sqrt(), f.process_noise()[0])
}

#[test]
fn the_adapted_process_noise_smooths_a_still_object_and_follows_one_that_moves() {
    // Still: q falls to its floor, and the estimate is several times better than at 1e-5.
    let (fixed, _) = static_and_moving_rms(false, |_| 0.05, 500);
    let (adapted, q) = static_and_moving_rms(true, |_| 0.05, 500);
    assert_eq!(q, 1e-9);
    assert!(
        adapted < 0.5 * fixed,
        "still: {adapted:e} adapted, {fixed:e} fixed"
    );
    // The same object starting at 10 s on a circle of 0.05 at 0.2 Hz: q rises, and the
    // estimate stays within the camera's noise (it would lag by many times that at the floor).
    let circle = |t: f64| {
        if t < 10.0 {
            0.05
        } else {
            0.05 * (std::f64::consts::TAU * 0.2 * (t - 10.0)).cos()
        }
    };
    let (moving, q) = static_and_moving_rms(true, circle, 600);
    assert!(q > 1e-6, "q {q:e} on a moving object");
    assert!(moving < 6.25e-4, "moving: {moving:e}");
    let mut p = params(6.25e-4, true);
    p.process_noise = 1e-9;
    let mut f = FeatureFilter::new(p);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut worst: f64 = 0.0;
    for k in 0..1500u64 {
        let t = k as f64 * 0.02;
        f.update(
            k * 20 * MS,
            [circle(t) + 6.25e-4 * gauss(&mut rng), 0.0, 0.1],
        );
        if k >= 600 {
            worst = worst.max((f.posterior().s[0] - circle(t)).abs());
        }
    }
    assert!(
        worst > 5.0 * 6.25e-4,
        "a filter held at the floor lags by {worst:e} only"
    );
}

#[test]
fn a_camera_that_reports_whole_pixels_is_not_taken_for_a_noise_free_one() {
    // A still feature at several sub-pixel positions, Gaussian noise, then rounded to a pixel
    // grid (f = 800 px). Most frames repeat exactly; the estimate must still be of the order of
    // the frames' real error, not the floor (it was 0.000-0.12 px before the linear-domain
    // bound, `LONG_FRACTION`).
    let px = 1.0 / 800.0;
    for (sigma_px, at_px) in [(0.3, 0.0), (0.3, 0.25), (0.3, 0.5), (0.5, 0.0), (1.0, 0.0)] {
        let mut f = FeatureFilter::new(params(1e-7, true));
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let s0 = 0.1 + at_px * px;
        let (mut sq, mut seen) = (0.0, Vec::new());
        for k in 0..3000u64 {
            let m = ((s0 + sigma_px * px * gauss(&mut rng)) / px).round() * px;
            sq += (m - s0) * (m - s0);
            f.update(k * 20 * MS, [m; 3]);
            if k > 250 {
                seen.push(f.noise()[0]);
            }
        }
        let rms = (sq / 3000.0).sqrt();
        seen.sort_by(f64::total_cmp);
        let (p5, med) = (seen[seen.len() / 20] / rms, seen[seen.len() / 2] / rms);
        assert!(
            med > 0.5 && med < 1.3 && p5 > 0.4,
            "{sigma_px} px at {at_px} px: estimate / rms error median {med:.3}, p5 {p5:.3}"
        );
    }
}

#[test]
fn a_glitch_moves_the_noise_estimate_by_a_bounded_step() {
    // 0.5 px of noise at 50 Hz, and one wild frame (50 px off) every 5 s: a detector's
    // occasional false detection. The estimate stays near the camera's noise.
    let noise = 6.25e-4;
    let mut f = FeatureFilter::new(params(1e-7, true));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut seen = Vec::new();
    for k in 0..3000u64 {
        let glitch = if k % 250 == 125 { 0.0625 } else { 0.0 };
        f.update(k * 20 * MS, [0.1 + noise * gauss(&mut rng) + glitch; 3]);
        if k > 250 {
            seen.push(f.noise()[0] / noise);
        }
    }
    seen.sort_by(f64::total_cmp);
    let (med, max) = (seen[seen.len() / 2], seen[seen.len() - 1]);
    assert!(
        (0.75..1.5).contains(&med) && max < 4.0,
        "estimate / noise: median {med:.3}, max {max:.3}"
    );
}

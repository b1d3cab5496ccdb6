//! Unit tests of the trainer.

use super::batch::{objective, weight_indices, weight_penalty};
use super::*;
use handeye_control::network::fast_tanh as tanh;

fn random_samples(n: usize, seed: u64, f: impl Fn(&[f64; 9]) -> [f64; 3]) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut input = [0.0; 9];
            for v in &mut input {
                *v = uniform_pm1(&mut rng);
            }
            Sample {
                input,
                output: f(&input),
            }
        })
        .collect()
}

/// y = A·x + 0.3·tanh(x0)·[1, 1, 1] with a fixed A.
fn smooth(x: &[f64; 9]) -> [f64; 3] {
    let mut y = [0.3 * x[0].tanh(); 3];
    for (k, yk) in y.iter_mut().enumerate() {
        for (i, xi) in x.iter().enumerate() {
            *yk += ((k * 9 + i) as f64 * 0.7).sin() * xi;
        }
    }
    y
}

/// A nonlinear target that an H=40 net cannot fit exactly (for the timing test).
fn wiggly(x: &[f64; 9]) -> [f64; 3] {
    let a = (3.0 * x[0] + x[3] * x[6]).sin() + 0.5 * x[1] * x[2];
    let b = (2.0 * x[4]).cos() * x[7] + x[8].powi(3);
    let c = (x[5] + x[0] * x[1]).tanh() + 0.2 * (5.0 * x[2]).sin();
    [a, b, c]
}

#[test]
fn fast_tanh_matches_libm() {
    let mut worst_abs: f64 = 0.0;
    let mut worst_rel: f64 = 0.0;
    let mut x = -25.0;
    while x < 25.0 {
        for v in [x, x * 1e-6, x * 1e-12] {
            let (a, b) = (tanh(v), v.tanh());
            worst_abs = worst_abs.max((a - b).abs());
            if v.abs() > 0.5 {
                worst_rel = worst_rel.max(((a - b) / b).abs());
            }
        }
        x += 0.000_731;
    }
    assert!(worst_abs <= 4e-16, "worst absolute error {worst_abs:e}");
    assert!(
        worst_rel <= 4.0 * f64::EPSILON,
        "worst relative error {worst_rel:e}"
    );
    assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
    assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
    assert_eq!(tanh(f64::INFINITY), 1.0);
    assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
    assert_eq!(tanh(30.0), 1.0);
    assert!(tanh(f64::NAN).is_nan());
}

fn no_progress() -> impl FnMut(Progress) {
    |_| {}
}

fn check_gradient(h: usize, n: usize) {
    check_objective_gradient(h, n, 0.0);
}

fn check_objective_gradient(h: usize, n: usize, lambda: f64) {
    for simd in Simd::all_supported() {
        check_objective_gradient_on(h, n, lambda, simd);
    }
}

fn check_objective_gradient_on(h: usize, n: usize, lambda: f64, simd: Simd) {
    let samples = random_samples(n, 3, wiggly);
    let refs: Vec<&Sample> = samples.iter().collect();
    let norm = Normalisation::of(&refs);
    // Three shards on two threads: the gradient of the combined shards is checked too.
    let mut batch = Sharded::new(&refs, &norm, h, 3, 2, simd);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let theta: Vec<f64> = (0..parameter_count(h))
        .map(|_| uniform_pm1(&mut rng))
        .collect();
    let mut grad = vec![0.0; theta.len()];
    objective(&mut batch, &theta, &mut grad, lambda);
    let mut scratch = vec![0.0; theta.len()];
    let eps = 1e-6;
    for i in 0..theta.len() {
        let mut tp = theta.clone();
        tp[i] += eps;
        let fp = objective(&mut batch, &tp, &mut scratch, lambda);
        let mut tm = theta.clone();
        tm[i] -= eps;
        let fm = objective(&mut batch, &tm, &mut scratch, lambda);
        let fd = (fp - fm) / (2.0 * eps);
        let err = (fd - grad[i]).abs();
        assert!(
            err <= 1e-7 * grad[i].abs().max(1e-2),
            "{simd}: H={h} λ={lambda} param {i}: analytic {} vs finite difference {fd}",
            grad[i]
        );
    }
}

#[test]
fn gradient_matches_finite_differences() {
    // Sample counts below, at and across the eight-sample padding; every path this CPU runs.
    check_gradient(3, 12);
    check_gradient(7, 20);
    check_gradient(1, 10);
    check_gradient(9, 30);
}

/// Every path computes the loss and gradient of a scalar reference (libm tanh, nested loops in
/// index order) within rounding: 1e-13 relative to the loss, and to the largest gradient entry.
#[test]
fn every_path_matches_the_reference_pass() {
    let (h, n) = (40, 203);
    let samples = random_samples(n, 5, wiggly);
    let refs: Vec<&Sample> = samples.iter().collect();
    let norm = Normalisation::of(&refs);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let theta: Vec<f64> = (0..parameter_count(h))
        .map(|_| uniform_pm1(&mut rng))
        .collect();
    // The reference.
    let (w1a, w2at) = layers(&theta, h);
    let mut f_ref = 0.0;
    let mut g_ref = vec![0.0; theta.len()];
    let l1 = layer1_len(h);
    let c = 2.0 / (3 * n) as f64;
    for s in &samples {
        let x: Vec<f64> = (0..INPUTS)
            .map(|i| (s.input[i] - norm.in_mean[i]) / norm.in_scale[i])
            .chain([1.0])
            .collect();
        let a: Vec<f64> = (0..h)
            .map(|k| (0..=INPUTS).map(|i| w1a[(k, i)] * x[i]).sum::<f64>().tanh())
            .chain([1.0])
            .collect();
        for o in 0..OUTPUTS {
            let y: f64 = (0..=h).map(|k| w2at[(k, o)] * a[k]).sum();
            let r = y - (s.output[o] - norm.out_mean[o]) / norm.out_scale[o];
            f_ref += r * r / (3 * n) as f64;
            for k in 0..=h {
                g_ref[l1 + o * (h + 1) + k] += c * r * a[k];
            }
            for k in 0..h {
                let dz = c * r * w2at[(k, o)] * (1.0 - a[k] * a[k]);
                for i in 0..=INPUTS {
                    g_ref[i * h + k] += dz * x[i];
                }
            }
        }
    }
    let gmax = g_ref.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    for simd in Simd::all_supported() {
        let mut batch = Sharded::new(&refs, &norm, h, 3, 1, simd);
        let mut g = vec![0.0; theta.len()];
        let f = batch.value_grad(&theta, &mut g);
        assert!((f - f_ref).abs() <= 1e-13 * f_ref, "{simd}: {f} vs {f_ref}");
        for (i, (a, b)) in g.iter().zip(&g_ref).enumerate() {
            assert!(
                (a - b).abs() <= 1e-13 * gmax,
                "{simd}: entry {i}: {a} vs {b}"
            );
        }
    }
}

#[test]
fn weight_decay_gradient_matches_finite_differences() {
    check_objective_gradient(3, 12, 0.3);
    check_objective_gradient(7, 20, 1e-3);
}

#[test]
fn weight_decay_penalises_the_weights_and_not_the_biases() {
    let h = 5;
    let mut theta = vec![0.0; parameter_count(h)];
    // Every bias 10, every weight 1: the penalty counts the 9·H + 3·H = 12·H weights; the
    // H + 3 biases are free.
    for (i, t) in theta.iter_mut().enumerate() {
        *t = 10.0;
        if weight_indices(h).any(|w| w == i) {
            *t = 1.0;
        }
    }
    assert_eq!(weight_indices(h).count(), 12 * h);
    assert_eq!(weight_penalty(&theta, h, 0.5), 0.5 * 0.5 * (12 * h) as f64);
    assert_eq!(weight_penalty(&theta, h, 0.0), 0.0);
    let (w1a, w2at) = layers(&theta, h);
    assert!(
        w1a.column(INPUTS).iter().all(|&b| b == 10.0),
        "layer-1 biases"
    );
    assert!(w2at.row(h).iter().all(|&b| b == 10.0), "layer-2 biases");
    assert!(w1a.columns(0, INPUTS).iter().all(|&w| w == 1.0));
    assert!(w2at.rows(0, h).iter().all(|&w| w == 1.0));
}

/// A few hundred samples of a smooth map and 9-16-3 (the Python plant test's recipe): the
/// unregularised fit follows the noise (validation MSE well above training MSE); weight decay
/// shrinks the weights and narrows that gap.
#[test]
fn weight_decay_shrinks_the_weights_and_the_overfit() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut samples = random_samples(150, 4, smooth);
    for s in &mut samples {
        for y in &mut s.output {
            *y += 0.3 * uniform_pm1(&mut rng);
        }
    }
    let fit = |weight_decay: f64| {
        let opts = TrainOptions {
            hidden: 16,
            iterations: 2000,
            seed: 1,
            validation_fraction: 0.2,
            weight_decay,
            threads: 0,
        };
        let (mlp, rep) = train(&samples, &opts, &mut no_progress()).unwrap();
        let norm2 = mlp.w1.norm_squared() + mlp.w2.norm_squared();
        (rep, norm2, mlp)
    };
    let (plain, plain_norm, _) = fit(0.0);
    let (decayed, decayed_norm, mlp) = fit(1e-2);
    eprintln!("none: {plain:?} Σw² {plain_norm}\ndecay: {decayed:?} Σw² {decayed_norm}");
    assert_eq!(mlp.training.weight_decay, 1e-2);
    assert!(
        decayed_norm < 0.5 * plain_norm,
        "Σw² {decayed_norm} with decay vs {plain_norm} without"
    );
    let gap = |r: &TrainReport| r.validation_mse / r.train_mse;
    assert!(
        gap(&plain) > 2.0,
        "the unregularised fit overfits: {plain:?}"
    );
    assert!(
        gap(&decayed) < gap(&plain) && decayed.validation_mse < plain.validation_mse,
        "decay {decayed:?} vs none {plain:?}"
    );
}

#[test]
fn fits_a_smooth_function() {
    let samples = random_samples(500, 5, smooth);
    let opts = TrainOptions {
        hidden: 8,
        iterations: 400,
        seed: 2,
        validation_fraction: 0.2,
        weight_decay: 0.0,
        threads: 1,
    };
    let mut reports = Vec::new();
    let (mut mlp, rep) = train(&samples, &opts, &mut |p| reports.push(p)).unwrap();
    assert_eq!(rep.train_samples + rep.validation_samples, 500);
    assert_eq!(rep.validation_samples, 100);
    // Reached: train ≈ 1.1e-4, validation ≈ 1.4e-4 (normalised units); bound 1e-3.
    assert!(
        rep.validation_mse < 1e-3,
        "validation MSE {}",
        rep.validation_mse
    );
    assert!(rep.train_mse < 1e-3, "train MSE {}", rep.train_mse);
    // Progress: ~every 1 %, increasing, ending at the last iteration run.
    assert_eq!(reports.len(), 100);
    assert!(reports.windows(2).all(|w| w[0].iteration < w[1].iteration));
    let last = reports[reports.len() - 1];
    assert_eq!(last.iteration, rep.iterations_run);
    assert_eq!(last.train_mse, rep.train_mse);
    assert_eq!(last.validation_mse, rep.validation_mse);
    // Provenance.
    assert_eq!(mlp.training.samples, 500);
    assert_eq!(mlp.training.iterations, rep.iterations_run);
    assert_eq!(mlp.training.optimizer, "lbfgs");
    assert_eq!(mlp.training.validation_rms, rep.validation_rms);
    assert!(mlp.training.source.is_empty());
    // The inference network reproduces the trainer's error (physical units over all
    // samples = weighted mix of the train and validation errors).
    let mut sq = 0.0;
    for s in &samples {
        let x = &s.input;
        let y = mlp.forward([x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]]);
        for (k, yk) in y.iter().enumerate() {
            sq += ((yk - s.output[k]) / mlp.out_scale[k]).powi(2);
        }
    }
    let mse_all = sq / (3.0 * 500.0);
    let expect = (rep.train_mse * 400.0 + rep.validation_mse * 100.0) / 500.0;
    assert!(
        (mse_all - expect).abs() <= 1e-9 * expect.max(1e-12),
        "{mse_all} vs {expect}"
    );
}

#[test]
fn seeded_and_reproducible() {
    let samples = random_samples(200, 9, wiggly);
    let opts = TrainOptions {
        hidden: 6,
        iterations: 60,
        seed: 7,
        validation_fraction: 0.15,
        weight_decay: 0.0,
        threads: 1,
    };
    let (a, ra) = train(&samples, &opts, &mut no_progress()).unwrap();
    let (b, rb) = train(&samples, &opts, &mut no_progress()).unwrap();
    assert_eq!(a.to_document(), b.to_document());
    assert_eq!(ra, rb);
    // The thread count does not change a bit (the shard count fixes the sums' order).
    for threads in [2, 3, 0] {
        let (t, rt) = train(
            &samples,
            &TrainOptions {
                threads,
                ..opts.clone()
            },
            &mut no_progress(),
        )
        .unwrap();
        assert_eq!(a.to_document(), t.to_document(), "{threads} threads");
        assert_eq!(ra, rt);
    }
    let other = TrainOptions { seed: 8, ..opts };
    let (c, _) = train(&samples, &other, &mut no_progress()).unwrap();
    assert_ne!(a.w1, c.w1);
    assert_ne!(a.in_mean, c.in_mean, "different seed, different split");
}

#[test]
fn constant_column_gets_unit_scale() {
    let mut samples = random_samples(60, 4, smooth);
    for s in &mut samples {
        s.input[4] = 2.5;
    }
    let opts = TrainOptions {
        hidden: 4,
        iterations: 20,
        ..TrainOptions::default()
    };
    let (mlp, rep) = train(&samples, &opts, &mut no_progress()).unwrap();
    assert_eq!(mlp.in_scale[4], 1.0);
    assert_eq!(mlp.in_mean[4], 2.5);
    assert!(rep.train_mse.is_finite());
}

#[test]
fn rejects_bad_options_and_samples() {
    let samples = random_samples(50, 1, smooth);
    let ok = TrainOptions::default();
    let mut p = no_progress();
    let err = |s: &[Sample], o: TrainOptions, p: &mut dyn FnMut(Progress)| {
        train(s, &o, p).err().map(|e| (e.clone(), e.to_string()))
    };

    let (e, msg) = err(
        &samples,
        TrainOptions {
            hidden: 0,
            ..ok.clone()
        },
        &mut p,
    )
    .unwrap();
    assert_eq!(
        e,
        TrainError::HiddenOutOfRange {
            found: 0,
            max: 1024
        }
    );
    assert!(msg.contains("1..=1024"), "{msg}");
    let (e, _) = err(
        &samples,
        TrainOptions {
            hidden: 1025,
            ..ok.clone()
        },
        &mut p,
    )
    .unwrap();
    assert!(matches!(
        e,
        TrainError::HiddenOutOfRange { found: 1025, .. }
    ));
    let (e, _) = err(
        &samples,
        TrainOptions {
            iterations: 0,
            ..ok.clone()
        },
        &mut p,
    )
    .unwrap();
    assert_eq!(e, TrainError::ZeroIterations);
    for f in [0.0, -0.1, 0.9, 1.5, f64::NAN] {
        let o = TrainOptions {
            validation_fraction: f,
            ..ok.clone()
        };
        let (e, msg) = err(&samples, o, &mut p).unwrap();
        assert!(matches!(e, TrainError::BadValidationFraction { .. }), "{f}");
        assert!(msg.contains("(0, 0.9)"), "{msg}");
    }
    for wd in [-1e-3, 1.5, f64::NAN, f64::INFINITY] {
        let o = TrainOptions {
            weight_decay: wd,
            ..ok.clone()
        };
        let (e, msg) = err(&samples, o, &mut p).unwrap();
        assert!(matches!(e, TrainError::BadWeightDecay { .. }), "{wd}");
        assert!(msg.contains("weight decay must be in [0, 1]"), "{msg}");
    }
    let (e, msg) = err(&samples[..9], ok.clone(), &mut p).unwrap();
    assert_eq!(
        e,
        TrainError::TooFewSamples {
            found: 9,
            needed: 10
        }
    );
    assert!(msg.contains("at least 10"), "{msg}");
    let o = TrainOptions {
        validation_fraction: 0.01,
        ..ok.clone()
    };
    let (e, _) = err(&samples[..10], o, &mut p).unwrap();
    assert!(matches!(
        e,
        TrainError::NoValidationSamples { samples: 10, .. }
    ));
    let mut bad = samples.clone();
    bad[17].output[2] = f64::INFINITY;
    let (e, msg) = err(&bad, ok.clone(), &mut p).unwrap();
    assert_eq!(
        e,
        TrainError::NonFiniteSample {
            index: 17,
            part: "output"
        }
    );
    assert!(msg.contains("sample 17"), "{msg}");
    // Values so large that the loss overflows.
    let mut huge = samples.clone();
    huge[3].output[0] = 1e300;
    huge[4].output[0] = -1e300;
    let (e, msg) = err(&huge, ok, &mut p).unwrap();
    assert_eq!(e, TrainError::NonFiniteStatistics { column: "ax" });
    assert!(msg.contains("column ax"), "{msg}");
}

/// The paper's scale: 3061 samples, H = 40, 20000 iterations. Run with
/// `cargo test --release -p handeye-train tests::paper_scale_timing -- --ignored --nocapture`.
#[test]
#[ignore = "timing, ~tens of seconds"]
fn paper_scale_timing() {
    let samples = random_samples(3061, 21, wiggly);
    let opts = TrainOptions::default();
    let start = std::time::Instant::now();
    let (_, rep) = train(&samples, &opts, &mut no_progress()).unwrap();
    let secs = start.elapsed().as_secs_f64();
    println!(
        "3061 samples, H=40: {} iterations in {secs:.1} s ({:.2} ms/iteration); \
         train MSE {:.3e}, validation MSE {:.3e}",
        rep.iterations_run,
        1e3 * secs / rep.iterations_run as f64,
        rep.train_mse,
        rep.validation_mse
    );
}

/// The trained network records the box of every sample's inputs as its training range.
#[test]
fn training_records_the_box_of_the_samples() {
    let samples = random_samples(200, 3, smooth);
    let opts = TrainOptions {
        hidden: 4,
        iterations: 5,
        ..TrainOptions::default()
    };
    let (mlp, _) = train(&samples, &opts, &mut no_progress()).unwrap();
    let r = mlp.range.expect("a range is recorded");
    for i in 0..INPUTS {
        let lo = samples
            .iter()
            .map(|s| s.input[i])
            .fold(f64::INFINITY, f64::min);
        let hi = samples
            .iter()
            .map(|s| s.input[i])
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((r.min[i], r.max[i]), (lo, hi), "input {i}");
    }
}

mod paths;

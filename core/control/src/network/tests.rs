//! Unit tests of the network: forward pass, weights file round trip and validation.

use super::*;

fn tiny() -> Mlp {
    // H = 2, identity-ish normalisation, hand-computable.
    let mut w1 = DMatrix::zeros(2, INPUTS);
    w1[(0, 0)] = 1.0; // h0 = tanh(x0 + 0.5)
    w1[(1, 6)] = 2.0; // h1 = tanh(2 * dv0)
    let b1 = DVector::from_column_slice(&[0.5, 0.0]);
    let mut w2 = DMatrix::zeros(3, 2);
    w2[(0, 0)] = 1.0;
    w2[(1, 1)] = -1.0;
    w2[(2, 0)] = 0.5;
    w2[(2, 1)] = 0.5;
    let b2 = DVector::from_column_slice(&[0.0, 0.1, 0.0]);
    Mlp::from_parts(
        DVector::zeros(INPUTS),
        DVector::from_element(INPUTS, 1.0),
        DVector::from_column_slice(&[0.0, 0.0, 1.0]),
        DVector::from_column_slice(&[1.0, 1.0, 2.0]),
        w1,
        b1,
        w2,
        b2,
    )
}

#[test]
fn forward_matches_hand_computation() {
    let mut m = tiny();
    let y = m.forward([0.3, 0.0, 0.0], [0.0; 3], [0.25, 0.0, 0.0]);
    let h0 = (0.3f64 + 0.5).tanh();
    let h1 = (2.0f64 * 0.25).tanh();
    assert!((y[0] - h0).abs() < 1e-15);
    assert!((y[1] - (0.1 - h1)).abs() < 1e-15);
    assert!((y[2] - ((0.5 * h0 + 0.5 * h1) * 2.0 + 1.0)).abs() < 1e-15);
}

#[test]
fn document_round_trip() {
    let m = tiny();
    let doc = m.to_document();
    let text = serde_json::to_string(&doc).unwrap();
    let mut back = Mlp::from_json(&text, "mem").unwrap();
    let mut m = m;
    let a = m.forward([0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]);
    let b = back.forward([0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]);
    assert_eq!(a, b);
}

#[test]
fn rejects_wrong_version_shape_and_nan() {
    let mut doc = tiny().to_document();
    doc.version = 99;
    let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
    assert!(e.contains("w.json") && e.contains("version"), "{e}");

    let mut doc = tiny().to_document();
    doc.w1.pop();
    let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
    assert!(e.contains("w1") && e.contains("rows"), "{e}");

    let mut doc = tiny().to_document();
    doc.b2[1] = f64::NAN;
    let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
    assert!(e.contains("b2[1]") && e.contains("finite"), "{e}");

    let mut doc = tiny().to_document();
    doc.input_scale[3] = 0.0;
    let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
    assert!(e.contains("input_scale[3]"), "{e}");

    let e = Mlp::from_json("{ not json", "w.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("w.json") && e.contains("line"), "{e}");
}

/// The weights fuzz target's crash of 2026-12-17: serde_json's default float parser read
/// "1.5875054616947438" one ulp off, so a network's own JSON did not load back to the same
/// network. With `float_roundtrip` the parser rounds as the standard library does.
#[test]
fn weights_json_numbers_parse_exactly() {
    for text in [
        "1.5875054616947438",
        "1.5875014616947438",
        "0.1",
        "2.2250738585072014e-308",
    ] {
        let v: f64 = serde_json::from_str(text).unwrap();
        assert_eq!(v, text.parse::<f64>().unwrap(), "{text}");
        let back: f64 = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
        assert_eq!(back.to_bits(), v.to_bits(), "{text} round trip");
    }
}

#[test]
fn the_training_range_round_trips_and_old_files_have_none() {
    let mut m = tiny();
    let old = serde_json::to_string(&m.to_document()).unwrap();
    assert!(!old.contains("training_range"), "absent when unknown");
    assert_eq!(Mlp::from_json(&old, "old.json").unwrap().range, None);
    let mut r = TrainingRange {
        min: [-1.0; INPUTS],
        max: [1.0; INPUTS],
    };
    r.min[2] = 0.05;
    m.range = Some(r);
    let text = serde_json::to_string(&m.to_document()).unwrap();
    assert_eq!(Mlp::from_json(&text, "new.json").unwrap().range, Some(r));
}

#[test]
fn a_bad_training_range_is_refused_naming_the_field() {
    let mut doc = tiny().to_document();
    let mut r = TrainingRange {
        min: [-1.0; INPUTS],
        max: [1.0; INPUTS],
    };
    r.min[2] = 0.05;
    r.max[7] = -2.0;
    doc.training_range = Some(r);
    let e = Mlp::from_document(&doc, "w.json").unwrap_err().to_string();
    assert!(
        e.contains("w.json") && e.contains("training_range[7]") && e.contains("min is above max"),
        "{e}"
    );
    let text = serde_json::to_string(&tiny().to_document())
        .unwrap()
        .replace(
            "\"training\":",
            "\"training_range\":{\"min\":[0],\"max\":[1]},\"training\":",
        );
    let e = Mlp::from_json(&text, "short.json").unwrap_err().to_string();
    assert!(e.contains("short.json") && e.contains("malformed"), "{e}");
}

#[test]
fn the_builtin_weights_record_their_training_range() {
    let text = include_str!("../../../../config/weights/default.json");
    let m = Mlp::from_json(text, "default.json").unwrap();
    let r = m
        .range
        .expect("config/weights/default.json records its range");
    assert!(r.min[2] > 0.0 && r.min[2] < 0.1 && r.max[2] > 0.1, "{r:?}");
}

/// The scalar reference of the accuracy tests: libm's `tanh`, every product rounded before its
/// add, sums in index order, straight from the public fields (not the kernel's layout).
fn reference(m: &Mlp, input: &[f64; INPUTS]) -> [f64; OUTPUTS] {
    let x: Vec<f64> = (0..INPUTS)
        .map(|i| (input[i] - m.in_mean[i]) / m.in_scale[i])
        .collect();
    let h: Vec<f64> = (0..m.hidden())
        .map(|k| {
            let mut z = m.b1[k];
            for (i, xi) in x.iter().enumerate() {
                z += m.w1[(k, i)] * xi;
            }
            z.tanh()
        })
        .collect();
    std::array::from_fn(|o| {
        let mut y = m.b2[o];
        for (k, hk) in h.iter().enumerate() {
            y += m.w2[(o, k)] * hk;
        }
        y * m.out_scale[o] + m.out_mean[o]
    })
}

/// The accuracy every path is held to, per output: `ACCURACY` times the largest value the
/// output's sum can reach, out_scale · (|b2| + Σ|w2|) (tanh is at most 1 in magnitude), so that
/// the bound means "a few roundings of the largest term" for any network.
const ACCURACY: f64 = 1e-14;

fn bound(m: &Mlp, o: usize) -> f64 {
    let sum = m.b2[o].abs() + (0..m.hidden()).map(|k| m.w2[(o, k)].abs()).sum::<f64>();
    ACCURACY * m.out_scale[o] * sum
}

/// A network of `hidden` units with seeded weights of the trained default's magnitudes.
fn random_net(hidden: usize, seed: u64) -> Mlp {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
    let in_mean = DVector::from_fn(INPUTS, |_, _| u(-0.1, 0.1));
    let in_scale = DVector::from_fn(INPUTS, |_, _| u(1e-3, 1.0));
    let out_mean = DVector::from_fn(OUTPUTS, |_, _| u(-1e-3, 1e-3));
    let out_scale = DVector::from_fn(OUTPUTS, |_, _| u(1e-4, 1e-2));
    let w1 = DMatrix::from_fn(hidden, INPUTS, |_, _| u(-3.0, 3.0));
    let b1 = DVector::from_fn(hidden, |_, _| u(-2.0, 2.0));
    let w2 = DMatrix::from_fn(OUTPUTS, hidden, |_, _| u(-2.0, 2.0));
    let b2 = DVector::from_fn(OUTPUTS, |_, _| u(-0.5, 0.5));
    Mlp::from_parts(in_mean, in_scale, out_mean, out_scale, w1, b1, w2, b2)
}

/// Inputs that drive the hidden units from the linear region into saturation.
fn random_inputs(m: &Mlp, n: usize, seed: u64) -> Vec<[f64; INPUTS]> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            std::array::from_fn(|i| m.in_mean[i] + m.in_scale[i] * rng.random_range(-3.0..3.0))
        })
        .collect()
}

fn forward_raw(m: &mut Mlp, x: &[f64; INPUTS]) -> [f64; OUTPUTS] {
    m.forward([x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]])
}

/// Every path this CPU runs agrees with the scalar reference within the documented accuracy,
/// for hidden sizes below, at and across the kernel's eight-unit steps, and for the shipped
/// default network.
#[test]
fn every_path_matches_the_reference() {
    let default = Mlp::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/weights/default.json"),
    )
    .unwrap();
    let mut nets: Vec<Mlp> = [1, 2, 7, 8, 9, 16, 40, 41, 100]
        .iter()
        .map(|&h| random_net(h, h as u64))
        .collect();
    nets.push(default);
    let paths: Vec<Simd> = Simd::all_supported().collect();
    assert!(paths.contains(&Simd::Portable));
    let mut worst: f64 = 0.0;
    for m in &mut nets {
        for x in random_inputs(m, 500, 7) {
            let r = reference(m, &x);
            for &p in &paths {
                m.set_simd(p).unwrap();
                let y = forward_raw(m, &x);
                for o in 0..OUTPUTS {
                    let err = (y[o] - r[o]).abs();
                    let b = bound(m, o);
                    worst = worst.max(err / b * ACCURACY);
                    assert!(
                        err <= b,
                        "{p}, H = {}, output {o}: {} vs reference {} (|Δ| {err:e} > {b:e})",
                        m.hidden(),
                        y[o],
                        r[o]
                    );
                }
            }
        }
    }
    eprintln!("worst error / bound scale: {worst:e} (bound {ACCURACY:e})");
}

/// `fast_tanh_fma` keeps `fast_tanh`'s accuracy against libm.
#[test]
fn tanh_variants_match_libm() {
    let mut worst = [0.0f64; 2];
    for i in -400_000..=400_000 {
        let x = i as f64 * 5e-5;
        let t = x.tanh();
        worst[0] = worst[0].max((fast_tanh(x) - t).abs());
        worst[1] = worst[1].max((fast_tanh_fma(x) - t).abs());
    }
    assert!(worst[0] < 5e-16 && worst[1] < 5e-16, "{worst:?}");
    assert!(fast_tanh_fma(f64::NAN).is_nan());
    assert_eq!(fast_tanh_fma(-0.0).to_bits(), (-0.0f64).to_bits());
    assert_eq!(fast_tanh_fma(1e300), 1.0);
}

#[test]
fn simd_setting_is_validated() {
    assert_eq!(Simd::from_setting(None), Ok(Simd::best()));
    assert_eq!(Simd::from_setting(Some("auto")), Ok(Simd::best()));
    assert_eq!(Simd::from_setting(Some("portable")), Ok(Simd::Portable));
    let e = Simd::from_setting(Some("sse9")).unwrap_err().to_string();
    assert!(
        e.contains(SIMD_ENV) && e.contains("sse9") && e.contains("expected"),
        "{e}"
    );
    for p in Simd::ALL {
        match p.missing() {
            None => assert_eq!(Simd::from_setting(Some(p.name())), Ok(p)),
            Some(missing) => {
                let e = Simd::from_setting(Some(p.name())).unwrap_err().to_string();
                assert!(e.contains(missing), "{e}");
                assert!(random_net(4, 1).set_simd(p).is_err());
            }
        }
    }
}

fn builtin() -> Mlp {
    Mlp::from_json(
        include_str!("../../../../config/weights/default.json"),
        "default.json",
    )
    .unwrap()
}

#[test]
fn dv_jacobian_matches_finite_differences() {
    let mut m = builtin();
    let (s, v) = ([0.01, -0.02, 0.1], [0.003, 0.001, -0.002]);
    let j = m.dv_jacobian(s, v);
    let h = 1e-4;
    for c in 0..3 {
        let (mut up, mut dn) = ([0.0; 3], [0.0; 3]);
        up[c] = h;
        dn[c] = -h;
        let (a, b) = (m.forward(s, v, up), m.forward(s, v, dn));
        for r in 0..3 {
            let fd = (a[r] - b[r]) / (2.0 * h);
            assert!(
                (fd - j[r][c]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "({r},{c}): {fd} vs {}",
                j[r][c]
            );
        }
    }
}

#[test]
fn output_correction_folds_exactly_into_the_output_layer() {
    let mut m = builtin();
    let g = [[0.1, -1.9, 0.2], [2.0, 0.05, -0.3], [0.1, 0.2, 1.5]];
    let mut n = m.with_output_correction(&g);
    assert_ne!(m.fingerprint(), n.fingerprint());
    for k in 0..20 {
        let t = k as f64;
        let (s, v, dv) = (
            [0.02 * t.sin(), 0.01 * t.cos(), 0.08 + 0.002 * t],
            [0.01 * t.cos(), -0.005, 0.001 * t],
            [0.3 * t.sin(), -0.2, 0.05 * t.cos()],
        );
        let a = m.forward(s, v, dv);
        let want = [
            g[0][0] * a[0] + g[0][1] * a[1] + g[0][2] * a[2],
            g[1][0] * a[0] + g[1][1] * a[1] + g[1][2] * a[2],
            g[2][0] * a[0] + g[2][1] * a[1] + g[2][2] * a[2],
        ];
        let got = n.forward(s, v, dv);
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() < 1e-12 * (1.0 + want[i].abs()),
                "{got:?} {want:?}"
            );
        }
    }
    // The identity changes nothing (bit for bit up to the last rounding).
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut same = m.with_output_correction(&id);
    let (a, b) = (
        m.forward([0.0, 0.0, 0.1], [0.0; 3], [0.1, 0.0, 0.0]),
        same.forward([0.0, 0.0, 0.1], [0.0; 3], [0.1, 0.0, 0.0]),
    );
    assert!((0..3).all(|i| (a[i] - b[i]).abs() < 1e-14));
}

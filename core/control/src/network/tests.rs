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

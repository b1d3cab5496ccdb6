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

//! Pixel features in lockstep (issue 11): `sim-plant` publishing pixels (f = 800 px, principal
//! point (320, 240)) tracks Fig. 5(b)'s motion exactly as the normalised plant does when
//! `features.unit_scale` is the focal length, and as well when it is half or twice it ("a unit,
//! not a calibration"). The network is the built-in one with its input standardisation moved to
//! pixels: the same function of the same scene, so any difference is the daemon's doing.

use handeye_tests::{repo_root, Instance};

const F_PX: f64 = 800.0;
const C_PX: [f64; 2] = [320.0, 240.0];

/// The built-in weights with the feature inputs (s, its velocity and ΔV: columns 0–8 but for
/// the offsets of x and y) in pixels; the training range moved with them.
fn pixel_weights(inst: &Instance) -> std::path::PathBuf {
    let src = repo_root().join("config/weights/default.json");
    let mut w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let moved = |v: &mut serde_json::Value, i: usize, offset: bool| {
        let x = v.as_f64().unwrap();
        let off = if offset && i < 2 { C_PX[i] } else { 0.0 };
        *v = serde_json::json!(F_PX * x + off);
    };
    for i in 0..9 {
        moved(&mut w["input_mean"][i], i, true);
        moved(&mut w["input_scale"][i], i, false);
        moved(&mut w["training_range"]["min"][i], i, true);
        moved(&mut w["training_range"]["max"][i], i, true);
    }
    let out = inst.dir.join("pixels.json");
    std::fs::write(&out, w.to_string()).unwrap();
    out
}

/// scenarios/paper/5b.toml with the camera in pixels, the target and weights in pixels, and
/// `features.unit_scale` = `scale`; None: the file as it is (normalised).
fn scenario(inst: &Instance, scale: Option<f64>, weights: &std::path::Path) -> String {
    let text = std::fs::read_to_string(repo_root().join("scenarios/paper/5b.toml")).unwrap();
    let Some(scale) = scale else {
        return repo_root()
            .join("scenarios/paper/5b.toml")
            .display()
            .to_string();
    };
    let target = "feature = [0.0, 0.0, 0.1]";
    assert!(
        text.contains(target),
        "5b's target changed: update this test"
    );
    let camera = "[plant.camera]\n";
    assert!(text.contains(camera) && !text.contains("[daemon"));
    let text =
        text.replace(
            target,
            &format!("feature = [{}, {}, {}]", C_PX[0], C_PX[1], 0.1 * F_PX),
        )
        .replace(
            camera,
            &format!(
                "{camera}units = \"pixels\"\nfocal_px = {F_PX}\nprincipal_point = [{}, {}]\n",
                C_PX[0], C_PX[1]
            ),
        ) + &format!(
            "\n[daemon.features]\nunit_scale = {scale}\n\n[daemon.mapping]\nweights = \"{}\"\n",
            weights.display()
        );
    let file = inst.dir.join(format!("5b-px-{scale}.toml"));
    std::fs::write(&file, text).unwrap();
    file.display().to_string()
}

#[test]
fn pixel_features_track_with_the_unit_scale_right_half_or_twice() {
    let inst = Instance::new("pixels-scale");
    let weights = pixel_weights(&inst);
    let run = |scale: Option<f64>| {
        let file = scenario(&inst, scale, &weights);
        let out = format!("out-{}", scale.unwrap_or(1.0));
        let m = inst.scenario_lockstep(&file, "network", &out);
        let m = &m["metrics"];
        assert_eq!(m["stayed_in_view"], true, "scale {scale:?}: {m}");
        assert!(
            m["settling_time_s"].as_f64().is_some(),
            "scale {scale:?}: never settled: {m}"
        );
        m["rms_error"].as_f64().expect("rms_error")
    };
    let normalised = run(None);
    let right = run(Some(F_PX));
    // The same scene in other units: the pixel run is the normalised one times f (rounding
    // apart).
    assert!(
        (right / F_PX - normalised).abs() <= 0.01 * normalised,
        "pixels at unit_scale = f: RMS {right} px = {} normalised, against {normalised}",
        right / F_PX
    );
    for scale in [0.5 * F_PX, 2.0 * F_PX] {
        let rms = run(Some(scale));
        assert!(
            rms <= 1.25 * right,
            "unit_scale {scale} (f = {F_PX}): RMS {rms} px against {right} px at the right scale"
        );
    }
}

//! Scenario runs (issue 3): `handeyectl scenario run` on the paper's Fig. 5(a) with the real
//! processes, and the refusal of bad scenario files before anything starts.

use handeye_tests::{repo_root, Instance};

fn metric(m: &serde_json::Value, key: &str) -> f64 {
    m["metrics"][key]
        .as_f64()
        .unwrap_or_else(|| panic!("metrics.{key} missing or null: {m}"))
}

/// Fig. 5(a) with the network: acquire the object, then track it at constant velocity out of
/// the training space. Bounds the code reaches, with margin: on the development VM the
/// steady-state error over the final 3 s was 5.5e-16 (max) and the error stayed below 1e-6
/// from t = 5.96 s (the object starts moving at 5.0 s) to the end.
#[test]
fn paper_5a_converges_with_the_network() {
    let inst = Instance::new("scn5a");
    let file = repo_root().join("scenarios/paper/5a.toml");
    let out = inst.dir.join("5a");
    let run = inst.ctl(&[
        "scenario",
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["controller"], "network");
    assert!(metric(&m, "steady_state_max") < 1e-9, "{m}");
    // First below 1e-6 early. (That it then *stays* below is not asserted: these runs are real
    // time, not lockstep, and a CPU-starved plant on a loaded 2-core machine can kick the error
    // up once, as in one CI-like run where it peaked at 3.7e-3 at t = 19 s and recovered.)
    assert!(metric(&m, "first_below_threshold_s") < 9.0, "{m}");
    // 1.3 s on a quiet machine; a late disturbance (see above) moves the last band exit.
    assert!(metric(&m, "settling_time_s") < 29.0, "{m}");
    assert_eq!(m["metrics"]["stayed_in_view"], true);
    // It kept tracking while the hand went twice the training half-range (0.2 m) away.
    assert!(metric(&m, "hand_max_axis_excursion_m") > 0.39, "{m}");
    // Under 1e-4 m on a quiet machine; 1.3e-3 m in the disturbed run described above.
    assert!(metric(&m, "offset_drift_final_m") < 5e-3, "{m}");
    for f in [
        "trace.csv",
        "fig5.svg",
        "error.svg",
        "sim-plant.toml",
        "handeyed.toml",
    ] {
        assert!(out.join(f).exists(), "{f} written");
    }
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,x,y,z,valid,"));
    assert!(
        trace.lines().count() > 2900,
        "one row per 100 Hz frame over 30 s"
    );
}

#[test]
fn bad_scenario_files_are_refused_with_file_key_and_reason() {
    let inst = Instance::new("scnbad");
    let base = "[scenario]\nname = \"bad\"\nduration_s = 5.0\n\
                [[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n";
    for (name, extra, want) in [
        (
            "unknown.toml",
            "[plant.camera]\nfocal_length = 2.0\n",
            vec!["unknown.toml", "focal_length", "unknown field"],
        ),
        (
            "rate.toml",
            "[plant.camera]\nrate_hz = -1.0\n",
            vec!["rate.toml", "plant.camera.rate_hz", "outside"],
        ),
        (
            "away.toml",
            "[plant.camera]\npitch_deg = 200.0\n",
            vec!["away.toml", "plant.object.home", "not in the camera's view"],
        ),
        (
            "daemon.toml",
            "[daemon.servo]\nrate_hz = -5.0\n",
            vec!["daemon.toml", "daemon.servo.rate_hz", "outside"],
        ),
    ] {
        let path = inst.write(name, &format!("{base}{extra}"));
        for cmd in [
            vec!["scenario", "check", path.to_str().unwrap()],
            vec![
                "scenario",
                "run",
                path.to_str().unwrap(),
                "--out",
                inst.dir.join("never").to_str().unwrap(),
            ],
        ] {
            let out = inst.ctl(&cmd);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{name}: {err}");
            for w in &want {
                assert!(err.contains(w), "{name}: `{w}` missing in: {err}");
            }
        }
        assert!(
            !inst.dir.join("never").exists(),
            "nothing started for {name}"
        );
    }
}

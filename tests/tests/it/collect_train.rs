//! The learning pipeline through the real processes: collect random-motion samples from the
//! plant, train a network on them, and load it in the daemon.

use handeye_contract::process::Child;
use handeye_tests::{bin_dir, Instance};
use std::process::Command;
use std::time::Duration;

#[test]
fn collect_then_train_then_load() {
    let mut inst = Instance::new("collect");
    inst.start_daemon(
        "[collect]\nsample_interval_ms = 10.0\n",
        &["--weights", "none"],
    );
    inst.start_plant("");
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let csv = inst.dir.join("samples.csv");
    let out = inst.ctl(&[
        "collect",
        "--samples",
        "150",
        "--out",
        csv.to_str().unwrap(),
        "--seed",
        "3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(handeye_train::samples::HEADER));
    assert_eq!(lines.count(), 150);
    let rows = handeye_train::samples::load(&csv).expect("parses");
    // The arm really moved: commanded accelerations and feature velocities vary.
    let spread = |f: &dyn Fn(&handeye_train::samples::Sample) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(spread(&|r| r.output[0]) > 0.1, "ax spread");
    assert!(spread(&|r| r.input[3]) > 1e-3, "u spread");
    let s = inst.wait_status("rest after collect", Duration::from_secs(10), |s| {
        s["mode"] == "rest"
    });
    assert_eq!(s["rest_reason"], "collect-done");

    let weights = inst.dir.join("w.json");
    let out = inst.ctl(&[
        "train",
        "--samples",
        csv.to_str().unwrap(),
        "--out",
        weights.to_str().unwrap(),
        "--hidden",
        "8",
        "--iterations",
        "200",
        "--seed",
        "2",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(bin_dir().join("handeyed"))
        .args(["--weights", weights.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("9-8-3"));
}

#[test]
fn collect_interrupted_keeps_whole_rows() {
    let mut inst = Instance::new("collectint");
    inst.start_daemon(
        "[collect]\nsample_interval_ms = 10.0\n",
        &["--weights", "none"],
    );
    inst.start_plant("");
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let csv = inst.dir.join("samples.csv");
    let mut all = vec![
        "--prefix".to_string(),
        inst.prefix.clone(),
        "--iox-root".into(),
        inst.iox_root.display().to_string(),
    ];
    all.extend(
        [
            "collect",
            "--samples",
            "100000",
            "--out",
            csv.to_str().unwrap(),
        ]
        .map(String::from),
    );
    let child = Command::new(bin_dir().join("handeyectl"))
        .args(&all)
        .spawn()
        .unwrap();
    let mut child = Child::new("handeyectl collect", child);
    inst.wait_status("collecting", Duration::from_secs(30), |s| {
        s["collected"].as_u64().unwrap_or(0) > 20
    });
    child.kill().unwrap();
    let rows = handeye_train::samples::load(&csv).expect("whole rows only");
    assert!(!rows.is_empty());
    let _ = inst.ctl(&["stop"]);
}

#[test]
fn retraining_on_the_committed_samples_reaches_the_committed_validation_error() {
    let inst = Instance::new("retrain");
    let root = handeye_tests::repo_root();
    let committed = handeye_control::network::Mlp::load(&root.join("config/weights/default.json"))
        .expect("committed weights");
    let info = committed.training.clone();
    assert_eq!(
        (info.samples, info.iterations, committed.hidden()),
        (3061, 20000, 40)
    );
    let out_path = inst.dir.join("retrained.json");
    let out = inst.ctl(&[
        "train",
        "--samples",
        root.join("config/weights/default-samples.csv")
            .to_str()
            .unwrap(),
        "--out",
        out_path.to_str().unwrap(),
        "--hidden",
        "40",
        "--iterations",
        "20000",
        "--seed",
        &info.seed.to_string(),
        // The committed network is the paper's unregularised fit (no `weight_decay` recorded
        // = 0), not the trainer's default.
        "--weight-decay",
        &info.weight_decay.to_string(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = handeye_control::network::Mlp::load(&out_path)
        .unwrap()
        .training;
    // Same data, sizes and seed: the validation error is the committed one (to 25 %; it is
    // bit-identical on the machine that produced the file).
    assert!(
        again.validation_mse <= info.validation_mse * 1.25,
        "retrained validation MSE {} vs committed {}",
        again.validation_mse,
        info.validation_mse
    );
    assert!(again.validation_mse >= info.validation_mse * 0.75);
}

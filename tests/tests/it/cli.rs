//! The command-line contract: plain errors, exit codes, and refusal of bad input before
//! anything starts.

use handeye_tests::{bin_dir, Instance};
use std::process::Command;
use std::time::Duration;

#[test]
fn client_without_daemon_says_so_and_exits_1() {
    let inst = Instance::new("nodaemon");
    let out = inst.ctl(&["status"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no handeyed"), "{err}");
    assert!(err.contains(&inst.prefix), "names the prefix: {err}");
}

#[test]
fn bad_targets_are_rejected_with_exit_1() {
    let mut inst = Instance::new("badtarget");
    inst.start_daemon("", &[]);
    inst.wait_status("daemon up", Duration::from_secs(30), |_| true);
    for (args, needle) in [
        (["target", "nan", "0", "0.1"], "finite"),
        (["target", "0", "inf", "0.1"], "finite"),
        (["target", "5", "0", "0.1"], "range"),
        (["target", "0", "0", "-0.1"], "range"),
    ] {
        let out = inst.ctl(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let s = inst.status().expect("status");
    assert_eq!(s["target"], serde_json::Value::Null, "nothing was set");
}

fn run(bin: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(bin_dir().join(bin))
        .args(args)
        .output()
        .expect("run");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn daemon_refuses_bad_config_naming_file_and_key() {
    let inst = Instance::new("badcfg");
    for (text, key) in [
        ("[servo]\nrate_hz = -1.0\n", "servo.rate_hz"),
        ("[servo]\nrate = 1000.0\n", "rate"),
        ("[generator]\nc1 = \"x\"\n", "c1"),
        ("[limits]\nmax_accel = 0.0\n", "limits.max_accel"),
    ] {
        let p = inst.write("bad.toml", text);
        let (code, err) = run("handeyed", &["--config", p.to_str().unwrap(), "--check"]);
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("bad.toml") && err.contains(key),
            "{text}: {err}"
        );
    }
}

#[test]
fn daemon_refuses_bad_weights_naming_file_and_problem() {
    let inst = Instance::new("badweights");
    let good =
        std::fs::read_to_string(handeye_tests::repo_root().join("config/weights/default.json"))
            .expect("default weights");
    let mut doc: serde_json::Value = serde_json::from_str(&good).unwrap();
    doc["version"] = 7.into();
    let p = inst.write("w.json", &doc.to_string());
    let (code, err) = run("handeyed", &["--weights", p.to_str().unwrap(), "--check"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("w.json") && err.contains("version"), "{err}");
    let mut doc: serde_json::Value = serde_json::from_str(&good).unwrap();
    doc["w1"].as_array_mut().unwrap().pop();
    let p = inst.write("w.json", &doc.to_string());
    let (code, err) = run("handeyed", &["--weights", p.to_str().unwrap(), "--check"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("w1") && err.contains("rows"), "{err}");
}

#[test]
fn plant_refuses_bad_config_naming_file_and_key() {
    let inst = Instance::new("badplant");
    for (text, key) in [
        ("[physics]\nrate_hz = -5.0\n", "physics.rate_hz"),
        ("[camera]\nfps = 30.0\n", "fps"),
        ("[arm]\nmax_accel = 0.0\n", "arm.max_accel"),
    ] {
        let p = inst.write("plant.toml", text);
        let (code, err) = run(
            "sim-plant",
            &["--config", p.to_str().unwrap(), "--duration", "0.1"],
        );
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("plant.toml") && err.contains(key),
            "{text}: {err}"
        );
    }
}

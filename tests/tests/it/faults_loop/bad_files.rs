//! Malformed and unsafe config, weights and sample files refused naming file, key or line, and
//! reason (issue 5, item 5).

use super::*;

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
fn malformed_and_unsafe_configs_are_refused_naming_file_key_and_reason() {
    let inst = Instance::new("badfiles-cfg");
    // (text, what the message must name, a word of the reason)
    let daemon_cases: &[(&str, &str, &str)] = &[
        ("[servo\nrate_hz = 100.0\n", "line 1", "TOML"),
        ("[servo]\nrate_hz = \n", "line 2", "TOML"),
        (
            "[servo]\nrate_hz = 1000.0\nrate_hz = 10.0\n",
            "line 3",
            "duplicate",
        ),
        ("[limits]\nmax_acel = 1.0\n", "max_acel", "unknown"),
        (
            "[limits]\nmax_accel = \"fast\"\n",
            "max_accel",
            "invalid type",
        ),
        // Unsafe for the loop: beyond what it can do, zero or negative limits, not finite.
        ("[servo]\nrate_hz = 20000.0\n", "servo.rate_hz", "outside"),
        ("[servo]\nrate_hz = 0.0\n", "servo.rate_hz", "outside"),
        ("[servo]\nrate_hz = nan\n", "servo.rate_hz", "not finite"),
        (
            "[limits]\nmax_accel = 0.0\n",
            "limits.max_accel",
            "must be > 0",
        ),
        (
            "[limits]\nmax_accel = -2.0\n",
            "limits.max_accel",
            "must be > 0",
        ),
        (
            "[limits]\nmax_speed = 0.0\n",
            "limits.max_speed",
            "must be > 0",
        ),
        (
            "[limits]\nmax_speed = inf\n",
            "limits.max_speed",
            "not finite",
        ),
        (
            "[collect]\nmax_accel = -1.0\n",
            "collect.max_accel",
            "must be > 0",
        ),
        (
            "[collect]\nmax_speed = 0.0\n",
            "collect.max_speed",
            "must be > 0",
        ),
        (
            "[servo]\nmax_feature_age_ms = 0.0\n",
            "servo.max_feature_age_ms",
            "must be > 0",
        ),
        (
            "[features]\nmax_abs_xy = -1.0\n",
            "features.max_abs_xy",
            "must be > 0",
        ),
    ];
    for (text, key, reason) in daemon_cases {
        let p = inst.write("bad.toml", text);
        let (code, err) = run("handeyed", &["--config", p.to_str().unwrap(), "--check"]);
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("bad.toml") && err.contains(key) && err.contains(reason),
            "{text:?}: expected file, {key:?} and {reason:?} in: {err}"
        );
    }
    // `[rt] priority` (issue 4) is checked when the key exists in this build.
    let p = inst.write("rt.toml", "[rt]\npriority = 1000\n");
    let (code, err) = run("handeyed", &["--config", p.to_str().unwrap(), "--check"]);
    if !err.contains("unknown field `rt`") {
        assert_eq!(code, Some(2), "priority 1000: {err}");
        assert!(err.contains("rt.toml") && err.contains("priority"), "{err}");
    }
    let plant_cases: &[(&str, &str, &str)] = &[
        ("[arm\n", "line 1", "TOML"),
        ("[arm]\nmax_accel = -1.0\n", "arm.max_accel", "must be > 0"),
        ("[arm]\nmax_speed = 0.0\n", "arm.max_speed", ""),
        (
            "[arm]\ncommand_timeout_ms = 0.0\n",
            "arm.command_timeout_ms",
            "",
        ),
        (
            "[physics]\nrate_hz = nan\n",
            "physics.rate_hz",
            "not finite",
        ),
        (
            "[object]\nmotion = \"zigzag\"\n",
            "zigzag",
            "unknown variant",
        ),
    ];
    for (text, key, reason) in plant_cases {
        let p = inst.write("plant.toml", text);
        let (code, err) = run(
            "sim-plant",
            &["--config", p.to_str().unwrap(), "--duration", "0.1"],
        );
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains("plant.toml") && err.contains(key) && err.contains(reason),
            "{text:?}: expected file, {key:?} and {reason:?} in: {err}"
        );
    }
}

#[test]
fn malformed_weights_and_sample_files_are_refused_naming_file_and_reason() {
    let inst = Instance::new("badfiles-data");
    let good =
        std::fs::read_to_string(handeye_tests::repo_root().join("config/weights/default.json"))
            .expect("default weights");
    let doc: serde_json::Value = serde_json::from_str(&good).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut d = doc.clone();
        f(&mut d);
        d.to_string()
    };
    let weight_cases: Vec<(String, &str)> = vec![
        (
            "{\"format\": \"handeye-mlp\",\n  \"version\": 1,\n  oops".into(),
            "line 3",
        ),
        (good[..good.len() / 2].to_string(), "EOF"),
        (edit(&|d| d["hidden"] = 0.into()), "hidden"),
        (edit(&|d| d["hidden"] = 100000.into()), "hidden"),
        (
            edit(&|d| d["input_scale"][2] = (-1.0).into()),
            "input_scale[2]",
        ),
        (
            edit(&|d| d["w2"][1].as_array_mut().unwrap().truncate(3)),
            "w2[1]",
        ),
        (
            good.replacen("\"b1\": [", "\"b1\": [1e400, ", 1),
            "number out of range",
        ),
        (edit(&|d| d["activation"] = "relu".into()), "activation"),
        (edit(&|d| d["extra"] = 1.into()), "unknown field"),
        (edit(&|d| d["format"] = "other".into()), "format"),
    ];
    for (text, needle) in &weight_cases {
        let p = inst.write("w.json", text);
        let (code, err) = run("handeyed", &["--weights", p.to_str().unwrap(), "--check"]);
        assert_eq!(code, Some(2), "{needle}: {err}");
        assert!(
            err.contains("w.json") && err.contains(needle),
            "expected {needle:?}: {err}"
        );
    }
    let header = handeye_train::samples::HEADER;
    let row = "1,2,3,4,5,6,7,8,9,10,11,12";
    let sample_cases: Vec<(String, &str)> = vec![
        ("x,y,z\n".into(), "s.csv:1:"),
        (String::new(), "s.csv:1:"),
        (format!("{header}\n{row}\n1,2,3,4,5\n"), "s.csv:3:"),
        (
            format!("{header}\n{row}\n{row},13\n"),
            "more than 12 columns",
        ),
        (
            format!("{header}\n1,2,3,4,oops,6,7,8,9,10,11,12\n"),
            "column 5 (v)",
        ),
        (
            format!("{header}\n1,2,3,4,5,6,7,8,9,10,11,inf\n"),
            "not finite",
        ),
        (
            format!("{header}\n{row}\n{row}\n1,2,3,4,5,6,7,8,9,10,1"),
            "s.csv:4:",
        ),
    ];
    for (text, needle) in &sample_cases {
        let p = inst.write("s.csv", text);
        let out = inst.ctl(&[
            "train",
            "--samples",
            p.to_str().unwrap(),
            "--out",
            inst.dir.join("out.json").to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{needle}: {err}");
        assert!(err.contains(needle), "expected {needle:?}: {err}");
        assert!(!inst.dir.join("out.json").exists(), "no weights written");
    }
}

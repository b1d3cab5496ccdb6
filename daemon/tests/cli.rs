//! `handeyed` command line: the embedded defaults and the built-in network validate.

#[test]
fn defaults_and_builtin_network_validate() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_handeyed"))
        .arg("--check")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("1000 Hz") && text.contains("9-40-3"),
        "{text}"
    );
}

fn check_with(config: &str) -> std::process::Output {
    let dir = std::env::temp_dir().join(format!("handeyed-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("c{}.toml", config.len()));
    std::fs::write(&path, config).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_handeyed"))
        .arg("--config")
        .arg(&path)
        .arg("--check")
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    out
}

/// Issue 11: a stated camera the config cannot serve is refused with exit 2, naming the file,
/// the key and what to change; a camera it serves badly gets a warning from `--check`; a
/// camera it serves well is said to be trackable.
#[test]
fn check_tells_whether_the_config_can_track_the_stated_camera() {
    let out = check_with(
        "[servo]\nmax_feature_age_ms = 50.0\n[features]\ncamera_rate_hz = 30.0\n\
         camera_latency_ms = 30.0\n",
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(".toml: key `features.camera_rate_hz`")
            && err.contains("rest between frames")
            && err.contains("Raise servo.max_feature_age_ms above 64 ms"),
        "{err}"
    );
    let out = check_with(
        "[servo]\ntrigger = \"frame\"\nrate_hz = 100.0\n[features]\ncamera_rate_hz = 30.0\n",
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("warning: servo.trigger = \"frame\" with servo.rate_hz = 100")
            && text.contains("Set servo.rate_hz below the camera's rate"),
        "{text}"
    );
    let out = check_with("[features]\ncamera_rate_hz = 30.0\ncamera_latency_ms = 40.0\n");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("this config can track it"),
        "{text}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_handeyed"))
        .arg("--check")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("camera not stated"));
}

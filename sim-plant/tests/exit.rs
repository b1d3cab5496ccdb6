//! `sim-plant` exit codes and error messages: 2 for configuration errors (naming file and key),
//! 0 after `--duration`.

use std::process::Command;

fn plant() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sim-plant"))
}

#[test]
fn config_errors_exit_2_naming_file_and_key() {
    let dir = std::env::temp_dir().join(format!("sim-plant-exit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (text, key) in [
        ("[camera]\nrate_hz = 5000.0\n", "camera.rate_hz"),
        ("[object]\nhome = [0.0, 0.0, -2.0]\n", "object.home"),
        ("[arm]\nmax_speeed = 1.0\n", "max_speeed"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let out = plant().arg("--config").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert!(err.starts_with("sim-plant: error: "), "{err}");
        assert!(
            err.contains("bad.toml") && err.contains(key),
            "{text}: {err}"
        );
    }
    let out = plant()
        .args(["--config", "/nonexistent/p.toml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(
        err.matches("No such file").count(),
        1,
        "cause printed once: {err}"
    );
    let out = plant().args(["--iox-root", "relative"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn duration_runs_and_exits_0() {
    let root = format!("/tmp/iox-simplant-exit-{}", std::process::id());
    std::fs::create_dir_all(&root).unwrap();
    let prefix = format!("simplant-exit-{}/", std::process::id());
    let out = plant()
        .args([
            "--prefix",
            &prefix,
            "--iox-root",
            &root,
            "--duration",
            "0.3",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "serving on prefix {prefix} at 1000 Hz physics, 100 Hz camera"
        )),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&root);
    let out = plant().args(["--duration", "-1"]).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "clap refuses a negative duration"
    );
}

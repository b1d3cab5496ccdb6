//! `handeye-bridge` command line: the shipped configs validate and print back as valid configs,
//! and a bad one is refused with exit status 2, naming the file and the key. (Also makes
//! `cargo test --workspace` build the binary that `tests/it/bridge.rs` starts.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_handeye-bridge"))
        .args(args)
        .output()
        .expect("running handeye-bridge")
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handeye-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn shipped_configs_print_back_as_valid_configs() {
    for name in ["bridge-plant.toml", "bridge-daemon.toml"] {
        let file = shipped(name);
        let out = bridge(&["--config", file.to_str().unwrap(), "--print-config"]);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let printed = scratch(name);
        std::fs::write(&printed, &out.stdout).unwrap();
        let again = bridge(&["--config", printed.to_str().unwrap(), "--print-config"]);
        assert!(
            again.status.success(),
            "{name} printed back: {}",
            String::from_utf8_lossy(&again.stderr)
        );
        assert_eq!(
            String::from_utf8_lossy(&again.stdout),
            String::from_utf8_lossy(&out.stdout),
            "{name}: the printed config is not a fixed point"
        );
    }
}

#[test]
fn a_bad_config_is_refused_naming_file_and_key() {
    let text = std::fs::read_to_string(shipped("bridge-daemon.toml")).unwrap();
    let bad = text.replace("[bridge]\n", "[bridge]\nno_such_key = 1\n");
    assert_ne!(bad, text, "bridge-daemon.toml has no [bridge] section");
    let file = scratch("bad.toml");
    std::fs::write(&file, bad).unwrap();
    let out = bridge(&["--config", file.to_str().unwrap(), "--print-config"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("no_such_key"),
        "{err}"
    );
}

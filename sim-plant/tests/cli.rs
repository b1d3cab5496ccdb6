//! `sim-plant` command line: the printed default config is itself a valid config.

#[test]
fn printed_config_round_trips() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sim-plant"))
        .arg("--print-config")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = std::env::temp_dir().join(format!("sim-plant-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("printed.toml");
    std::fs::write(&p, &out.stdout).unwrap();
    let back = handeye_config::plant::PlantConfig::from_file(
        Some(&p),
        &handeye_config::IpcOverrides::default(),
    );
    assert!(back.is_ok(), "{back:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shipped_config_file_is_the_defaults() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/sim-plant.toml");
    let ov = handeye_config::IpcOverrides::default();
    let from_file = handeye_config::plant::PlantConfig::from_file(Some(&path), &ov).unwrap();
    let defaults = handeye_config::plant::PlantConfig::from_file(None, &ov).unwrap();
    assert_eq!(from_file.to_toml(), defaults.to_toml());
}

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

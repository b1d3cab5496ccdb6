//! `handeyectl` command line: every subcommand of the issue exists.

#[test]
fn help_lists_the_subcommands() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_handeyectl"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in [
        "target", "status", "stop", "collect", "train", "demo", "report", "record", "log",
    ] {
        assert!(text.contains(cmd), "missing {cmd}: {text}");
    }
}

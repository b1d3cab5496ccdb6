//! Every configuration key is documented three times: the doc comment on its field of the raw
//! struct, its row in `config/README.md`, and its line in the commented TOML written for it
//! (`config/handeyed.toml` for the daemon, [`crate::plant::RawPlantConfig::to_toml`] for the
//! plant). These tests check that the three list the same keys, section by section, for both
//! programs, so that a key added, renamed or removed in one place and not the others fails.
//!
//! The struct side is read from the sources (so that a key the serializer skips, such as an
//! absent `servo.frame_wait`, still counts) and cross-checked against what serde writes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// `section.key` names.
type Keys = BTreeSet<String>;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(repo().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The fields of `pub struct NAME { ... }` in `src`, each with whether a `///` doc comment
/// stands above it (attributes may stand between).
fn struct_fields(src: &str, name: &str) -> Vec<(String, String, bool)> {
    let head = format!("pub struct {name} {{");
    let start = src
        .find(&head)
        .unwrap_or_else(|| panic!("no `{head}` in the sources"))
        + head.len();
    let body = &src[start..start + src[start..].find("\n}").expect("end of struct")];
    let mut out = Vec::new();
    let mut documented = false;
    for line in body.lines().map(str::trim) {
        if line.starts_with("///") {
            documented = true;
        } else if line.starts_with("#[") {
            assert!(
                !line.contains("rename"),
                "{name}: a renamed field ({line}); teach this test serde's renames"
            );
        } else if let Some(rest) = line.strip_prefix("pub ") {
            let (field, ty) = rest.split_once(':').expect("pub field: Type");
            out.push((
                field.trim().to_string(),
                ty.trim().trim_end_matches(',').to_string(),
                documented,
            ));
            documented = false;
        } else if !line.is_empty() && !line.starts_with("//") {
            panic!("{name}: unexpected line in the struct body: {line}");
        }
    }
    out
}

/// `section.key` for every field of every section of the raw document `top`, from the sources;
/// panics on a field without a doc comment.
fn struct_keys(src: &str, top: &str) -> Keys {
    let mut keys = Keys::new();
    for (section, ty, documented) in struct_fields(src, top) {
        assert!(documented, "{top}.{section} has no doc comment");
        for (key, _, documented) in struct_fields(src, &ty) {
            assert!(
                documented,
                "{ty}.{key} ([{section}] {key}) has no doc comment"
            );
            keys.insert(format!("{section}.{key}"));
        }
    }
    keys
}

/// `section.key` of every table row under the `### `[section]`` headings of the README part
/// that starts at heading `part` (up to the next `## ` heading), plus the shared `[ipc]` part.
fn readme_keys(readme: &str, part: &str) -> Keys {
    let mut keys = Keys::new();
    let mut in_part = false;
    let mut section: Option<String> = None;
    for line in readme.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            in_part = h == part || h.starts_with("`[ipc]`");
            section = h.starts_with("`[ipc]`").then(|| "ipc".to_string());
            continue;
        }
        if !in_part {
            continue;
        }
        if let Some(h) = line.strip_prefix("### `[") {
            section = Some(h[..h.find(']').expect("]")].to_string());
            continue;
        }
        if let (Some(s), Some(row)) = (&section, line.strip_prefix("| `")) {
            let key = &row[..row.find('`').expect("closing `")];
            keys.insert(format!("{s}.{key}"));
        }
    }
    keys
}

/// `section.key` of a commented TOML file: the keys it sets, and the ones it shows commented
/// out (`# key = value` directly under the section, for optional keys without a default).
fn toml_keys(text: &str) -> Keys {
    let table: toml::Table = toml::from_str(text).expect("the written TOML parses");
    let mut keys = Keys::new();
    for (section, v) in &table {
        for key in v.as_table().expect("only sections at the top").keys() {
            keys.insert(format!("{section}.{key}"));
        }
    }
    let mut section = String::new();
    for line in text.lines() {
        if let Some(h) = line.strip_prefix('[') {
            section = h.trim_end_matches(']').to_string();
        } else if let Some((key, _)) = line.strip_prefix("# ").and_then(|l| l.split_once(" = ")) {
            if !key.is_empty()
                && key
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
            {
                keys.insert(format!("{section}.{key}"));
            }
        }
    }
    keys
}

/// What serde writes for `doc`, as `section.key` (keys skipped when absent are missing).
fn serialized_keys<T: serde::Serialize>(doc: &T) -> Keys {
    toml_keys(&toml::to_string(doc).unwrap())
}

fn assert_same(what: &str, code: &Keys, other: &Keys) {
    let missing: Vec<_> = code.difference(other).collect();
    let extra: Vec<_> = other.difference(code).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "{what}: keys of the raw structs missing there: {missing:?}; keys there that the raw \
         structs do not have: {extra:?}"
    );
}

#[test]
fn daemon_keys_agree_in_code_readme_and_the_commented_toml() {
    let src = read("core/config/src/daemon/raw.rs")
        + &read("core/config/src/daemon/estimator.rs")
        + &read("core/config/src/daemon/hand_state.rs")
        + &read("core/config/src/lib.rs");
    let code = struct_keys(&src, "RawDaemonConfig");
    assert!(code.len() > 50, "{} keys read from the sources", code.len());
    let mut full = crate::daemon::RawDaemonConfig::default();
    full.servo.frame_wait = Some(crate::daemon::FrameWait::Event);
    assert_same(
        "serde's view of RawDaemonConfig",
        &code,
        &serialized_keys(&full),
    );
    assert_same(
        "config/README.md, \"## `handeyed`\"",
        &code,
        &readme_keys(&read("config/README.md"), "`handeyed`"),
    );
    assert_same(
        "config/handeyed.toml",
        &code,
        &toml_keys(&read("config/handeyed.toml")),
    );
}

#[test]
fn plant_keys_agree_in_code_readme_and_the_commented_toml() {
    let src = read("core/config/src/plant/mod.rs")
        + &read("core/config/src/plant/arm.rs")
        + &read("core/config/src/plant/camera.rs")
        + &read("core/config/src/plant/object.rs")
        + &read("core/config/src/plant/hand_state.rs")
        + &read("core/config/src/lib.rs");
    let code = struct_keys(&src, "RawPlantConfig");
    assert!(code.len() > 30, "{} keys read from the sources", code.len());
    let raw = crate::plant::RawPlantConfig::default();
    assert_same(
        "serde's view of RawPlantConfig",
        &code,
        &serialized_keys(&raw),
    );
    assert_same(
        "config/README.md, \"## `sim-plant`\"",
        &code,
        &readme_keys(&read("config/README.md"), "`sim-plant`"),
    );
    assert_same("RawPlantConfig::to_toml", &code, &toml_keys(&raw.to_toml()));
    assert_same(
        "config/sim-plant.toml",
        &code,
        &toml_keys(&read("config/sim-plant.toml")),
    );
}

/// The readers above find what they should: a key missing from one copy is reported.
#[test]
fn a_key_missing_from_a_copy_is_found() {
    let readme = read("config/README.md");
    let keys = readme_keys(&readme, "`handeyed`");
    assert!(keys.contains("servo.frame_wait") && keys.contains("ipc.iceoryx2_root"));
    assert!(
        !keys.contains("physics.rate_hz"),
        "the plant's part is not the daemon's"
    );
    let cut = readme.replace("| `frame_wait` |", "| frame_wait |");
    assert!(!readme_keys(&cut, "`handeyed`").contains("servo.frame_wait"));
    let toml = read("config/handeyed.toml");
    assert!(
        toml_keys(&toml).contains("servo.frame_wait"),
        "the commented-out key"
    );
    let cut = toml.replace("# frame_wait = ", "# frame_wait: ");
    assert!(!toml_keys(&cut).contains("servo.frame_wait"));
}

//! Checks every contract fact the prose states, in every document a plant author reads (the
//! README, docs/*.md, config/README.md, the examples' READMEs) and in the Python plant's
//! `contract.py`, against this build. `layout_tests` checks docs/ipc.md's tables and C block;
//! this checks the sentences around them, where the numbers used to go stale:
//! - a number tagged with a constant, "`64` (`STREAM_MAX_BUFFER`)", is that constant's value,
//!   and the constant exists;
//! - a QoS setting stated with a number ("max buffer 4", "`max_nodes` 32") carries such a tag,
//!   so that it is checked too;
//! - "`Command` (104 bytes)" is the payload's size;
//! - the current contract version, wherever it is stated ("`CONTRACT_VERSION` = 5", "Contract
//!   version: **5**"); the readable recording versions are checked in `reclog`'s tests;
//! - contract.py's constants, sizes and field offsets.
//!
//! State a fact in one of these forms and it is checked; a test below fails on the others.

use super::layout_tests::layouts;
use super::*;
use regex::Regex;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn repo_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .find(|d| d.join("docs/ipc.md").is_file())
        .unwrap_or_else(|| panic!("no docs/ipc.md above {}", here.display()))
        .to_path_buf()
}

/// The documents a plant author reads, with their text.
fn documents() -> Vec<(String, String)> {
    let root = repo_root();
    let mut paths = vec![root.join("README.md"), root.join("config/README.md")];
    for dir in ["docs", "examples"] {
        let mut stack = vec![root.join(dir)];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "md") {
                    paths.push(p);
                }
            }
        }
    }
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            let name = p.strip_prefix(&root).unwrap().display().to_string();
            (name, text)
        })
        .collect()
}

/// Every constant a document may tag a number with.
fn constants() -> BTreeMap<&'static str, u64> {
    use qos::*;
    let c = |v: usize| v as u64;
    BTreeMap::from([
        ("LATEST_BUFFER", c(LATEST_BUFFER)),
        ("STREAM_MAX_BUFFER", c(STREAM_MAX_BUFFER)),
        ("OBSERVER_BUFFER", c(OBSERVER_BUFFER)),
        ("SAMPLE_BUFFER", c(SAMPLE_BUFFER)),
        ("MAX_SUBSCRIBERS", c(MAX_SUBSCRIBERS)),
        ("MAX_PUBLISHERS", c(MAX_PUBLISHERS)),
        ("MAX_NODES", c(MAX_NODES)),
        ("MAX_CLIENTS", c(MAX_CLIENTS)),
        ("MAX_REPORT_CLIENTS", c(MAX_REPORT_CLIENTS)),
        ("MAX_SAMPLE_SUBSCRIBERS", c(MAX_SAMPLE_SUBSCRIBERS)),
        ("LATENCY_BUFFER", c(LATENCY_BUFFER)),
        ("MAX_LATENCY_SUBSCRIBERS", c(MAX_LATENCY_SUBSCRIBERS)),
        ("MAX_NOTIFIERS", c(MAX_NOTIFIERS)),
        ("MAX_LISTENERS", c(MAX_LISTENERS)),
        ("CONTRACT_VERSION", u64::from(CONTRACT_VERSION)),
        ("BLOB_CAPACITY", c(BLOB_CAPACITY)),
        ("HISTOGRAMS", c(HISTOGRAMS)),
    ])
}

/// Line number (1-based) of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text[..at].matches('\n').count() + 1
}

fn assert_none(what: &str, bad: Vec<String>) {
    assert!(bad.is_empty(), "{what}:\n  {}", bad.join("\n  "));
}

#[test]
fn tagged_numbers_are_the_constants_values() {
    let consts = constants();
    let tag = Regex::new(r"(?:`(\d+)`|\b(\d+)) \(`(?:[a-z_]+::)*([A-Z][A-Z0-9_]{2,})`\)").unwrap();
    let mut bad = Vec::new();
    let mut seen = 0;
    for (name, text) in documents() {
        for m in tag.captures_iter(&text) {
            let n: u64 = m.get(1).or(m.get(2)).unwrap().as_str().parse().unwrap();
            let k = &m[3];
            let line = line_of(&text, m.get(0).unwrap().start());
            seen += 1;
            match consts.get(k) {
                Some(&v) if v == n => {}
                Some(&v) => bad.push(format!("{name}:{line}: {n} (`{k}`), but {k} is {v}")),
                None => bad.push(format!(
                    "{name}:{line}: {n} (`{k}`): no such contract constant (known: {:?})",
                    consts.keys().collect::<Vec<_>>()
                )),
            }
        }
    }
    assert_none("numbers tagged with the wrong constant", bad);
    assert!(
        seen >= 10,
        "only {seen} tagged numbers found: did the form change?"
    );
}

#[test]
fn qos_numbers_carry_a_constant_tag() {
    // A QoS setting, then its number ("`max_nodes` 32", "buffer of 64"), or a number, then a
    // count the QoS limits ("16 subscribers"); the constant's tag must follow the number.
    let setting = Regex::new(
        r"(?i)\b(?:subscriber[_ ]max[_ ]buffer(?:[_ ]size)?|max(?:imum)? buffer|buffer(?:[_ ]size)?|max[_ ]subscribers|max[_ ]publishers|max[_ ]nodes|max[_ ]notifiers|max[_ ]listeners|max[_ ]clients)`?\s*(?:=|of|is)?\s*`?(\d+)`?(\s*\(`[A-Z][A-Z0-9_]+`\))?",
    )
    .unwrap();
    let count = Regex::new(
        r"\b`?(\d+)`?(\s*\(`[A-Z][A-Z0-9_]+`\))?\s+(?:subscribers|publishers|nodes|notifiers|listeners)\b(\s*\(`(?:[a-z_]+::)*[A-Z][A-Z0-9_]+`)?",
    )
    .unwrap();
    let mut bad = Vec::new();
    for (name, text) in documents() {
        for re in [&setting, &count] {
            for m in re.captures_iter(&text) {
                let at = m.get(0).unwrap().start();
                // iceoryx2's own defaults are no contract constants.
                let before = &text[text[..at]
                    .char_indices()
                    .rev()
                    .nth(160)
                    .map_or(0, |(i, _)| i)..at];
                let tagged = m.get(2).is_some() || m.get(3).is_some();
                if tagged || before.contains("iceoryx2's default") {
                    continue;
                }
                bad.push(format!(
                    "{name}:{}: \"{}\": tag the number with the constant it is, e.g. `{}` (`MAX_NODES`)",
                    line_of(&text, at),
                    m[0].trim(),
                    &m[1]
                ));
            }
        }
    }
    assert_none("QoS numbers without a constant tag", bad);
}

#[test]
fn stated_payload_sizes_are_this_builds() {
    let sizes: BTreeMap<&str, usize> = layouts().iter().map(|l| (l.name, l.size)).collect();
    let stated = Regex::new(r"`([A-Z][A-Za-z]+)`(?: \(|, | is )(\d+)(?: bytes| B\b)").unwrap();
    let mut bad = Vec::new();
    let mut seen = 0;
    for (name, text) in documents() {
        for m in stated.captures_iter(&text) {
            let Some(&size) = sizes.get(&m[1]) else {
                continue;
            };
            seen += 1;
            let n: usize = m[2].parse().unwrap();
            if n != size {
                let line = line_of(&text, m.get(0).unwrap().start());
                bad.push(format!(
                    "{name}:{line}: `{}` {n} bytes, but it is {size}",
                    &m[1]
                ));
            }
        }
    }
    assert_none("payload sizes", bad);
    assert!(
        seen >= 5,
        "only {seen} stated sizes found: did the form change?"
    );
}

#[test]
fn stated_contract_versions_are_this_builds() {
    let forms = [
        Regex::new(r"`?CONTRACT_VERSION`?\s*=\s*\**(\d+)").unwrap(),
        Regex::new(r"(?i)contract version:?\s*\**(\d+)\**\s*\(`CONTRACT_VERSION`").unwrap(),
        Regex::new(r"(?i)contract version: \**(\d+)").unwrap(),
    ];
    let mut bad = Vec::new();
    let mut seen = 0;
    for (name, text) in documents() {
        for re in &forms {
            for m in re.captures_iter(&text) {
                seen += 1;
                if m[1].parse::<u32>() != Ok(CONTRACT_VERSION) {
                    let line = line_of(&text, m.get(0).unwrap().start());
                    bad.push(format!(
                        "{name}:{line}: \"{}\", this build is {CONTRACT_VERSION}",
                        &m[0]
                    ));
                }
            }
        }
    }
    assert_none("contract versions", bad);
    assert!(seen >= 3, "only {seen} version statements found");
    // The recording versions a reader accepts: in `reclog`'s tests (reclog imports ipc).
}

#[test]
fn python_plants_contract_module_matches() {
    let path = repo_root().join("examples/python-plant/contract.py");
    let py = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let consts = constants();
    let mut bad = Vec::new();
    let assign = Regex::new(r"(?m)^([A-Z][A-Z0-9_]+) = (\d+)\s*(?:#.*)?$").unwrap();
    let mut seen = 0;
    for m in assign.captures_iter(&py) {
        if let Some(&v) = consts.get(&m[1]) {
            seen += 1;
            if m[2].parse::<u64>() != Ok(v) {
                bad.push(format!(
                    "contract.py: {} = {}, this build {v}",
                    &m[1], &m[2]
                ));
            }
        }
    }
    assert!(
        seen >= 6,
        "contract.py: only {seen} contract constants found"
    );
    let layouts = layouts();
    let check = Regex::new(r"(?s)_check_layout\(\s*([A-Za-z]+),\s*(\d+),\s*\{([^}]*)\}").unwrap();
    let entry = Regex::new(r#""([a-z_0-9]+)":\s*(\d+)"#).unwrap();
    let mut checked = Vec::new();
    for m in check.captures_iter(&py) {
        let t = &m[1];
        let l = layouts
            .iter()
            .find(|l| l.name == t)
            .unwrap_or_else(|| panic!("contract.py checks {t}, which is no payload"));
        checked.push(t.to_string());
        if m[2].parse::<usize>() != Ok(l.size) {
            bad.push(format!(
                "contract.py: {t} size {}, this build {}",
                &m[2], l.size
            ));
        }
        for e in entry.captures_iter(&m[3]) {
            match l.fields.iter().find(|f| f.name == e[1]) {
                Some(f) if e[2].parse::<usize>() == Ok(f.offset) => {}
                Some(f) => bad.push(format!(
                    "contract.py: {t}.{} at {}, this build {}",
                    &e[1], &e[2], f.offset
                )),
                None => bad.push(format!("contract.py: {t}.{}: no such field", &e[1])),
            }
        }
    }
    for t in ["FeatureSample", "Command", "GroundTruth"] {
        assert!(
            checked.iter().any(|c| c == t),
            "contract.py: no _check_layout({t}, …)"
        );
    }
    // Class docstrings: "…; 104 bytes, alignment 8."
    let doc = Regex::new(
        r#"(?s)class ([A-Za-z]+)\(ctypes\.Structure\):\s*"""[^"]*?(\d+) bytes, alignment (\d+)"#,
    )
    .unwrap();
    for m in doc.captures_iter(&py) {
        if let Some(l) = layouts.iter().find(|l| l.name == &m[1]) {
            if m[2].parse::<usize>() != Ok(l.size) || m[3].parse::<usize>() != Ok(l.align) {
                bad.push(format!(
                    "contract.py: class {} docstring says {} bytes",
                    &m[1], &m[2]
                ));
            }
        }
    }
    assert_none("examples/python-plant/contract.py", bad);
}

#[test]
fn stated_type_names_exist() {
    let names: Vec<&str> = layouts().iter().filter_map(|l| l.type_name).collect();
    let stated = Regex::new(r"\bhandeye::([A-Z][A-Za-z]+)\b").unwrap();
    let mut bad = Vec::new();
    let mut seen = 0;
    for (name, text) in documents() {
        for m in stated.captures_iter(&text) {
            seen += 1;
            if !names.contains(&m.get(0).unwrap().as_str()) {
                let line = line_of(&text, m.get(0).unwrap().start());
                bad.push(format!(
                    "{name}:{line}: {} is no payload type name ({names:?})",
                    &m[0]
                ));
            }
        }
    }
    assert_none("type names", bad);
    assert!(seen >= 5, "only {seen} type names found");
}

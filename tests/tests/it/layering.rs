//! The one-way architecture (`docs/architecture.md`, "The rule"), checked on the sources:
//! the library crates depend on each other in one direction only (configuration → algorithms →
//! contract; the trainer beside the configuration), and no crate's top-level modules import each
//! other in a circle. Cargo already refuses crate cycles; this also refuses a dependency that
//! points the wrong way and module cycles inside a crate, which Cargo allows.

use handeye_tests::repo_root;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each library crate and the handeye crates it may depend on.
const LAYERS: [(&str, &[&str]); 5] = [
    ("core/contract", &[]),
    ("core/control", &["handeye-contract"]),
    ("core/config", &["handeye-contract", "handeye-control"]),
    ("core/train", &["handeye-contract", "handeye-control"]),
    // The bridge's library: the contract's types and the config layer's TOML helpers, never
    // the algorithms.
    ("bridge", &["handeye-config", "handeye-contract"]),
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a source file belongs to (`src/a.rs`, `src/a/b.rs` → `a`; `lib.rs` →
/// None).
fn top_module(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.trim_end_matches(".rs");
    (name != "lib").then(|| name.to_string())
}

/// The code of a file without comments and without its unit tests (a `#[cfg(test)]` module and
/// everything after it; tests may reach anywhere), and without the files that are test modules.
fn production_code(file: &Path) -> String {
    if file.file_name().is_some_and(|n| n == "tests.rs") {
        return String::new();
    }
    let text = std::fs::read_to_string(file).unwrap();
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    code.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Top-level modules named after `crate::` in `code`.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        if i > 0 {
            let before = code.as_bytes()[i - 1];
            if before.is_ascii_alphanumeric() || before == b'_' {
                continue; // handeye_contract::..., not crate::
            }
        }
        let rest = &code[i + "crate::".len()..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

/// A cycle in `graph`, if any, as the path of module names.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match state.get(n).copied().unwrap_or(0) {
            1 => {
                let at = path.iter().position(|p| p == n).unwrap();
                let mut cycle = path[at..].to_vec();
                cycle.push(n.to_string());
                return Some(cycle);
            }
            2 => return None,
            _ => {}
        }
        state.insert(n.to_string(), 1);
        path.push(n.to_string());
        for m in graph.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, graph, state, path) {
                return Some(c);
            }
        }
        path.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if let Some(c) = visit(n, graph, &mut state, &mut Vec::new()) {
            return Some(c);
        }
    }
    None
}

/// The module graph of one crate: top-level module → the top-level modules it imports.
fn module_graph(krate: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let src = krate.join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let Some(m) = top_module(&src, f) else {
            continue;
        };
        let refs = crate_refs(&production_code(f));
        let entry = graph.entry(m.clone()).or_default();
        entry.extend(refs.into_iter().filter(|r| *r != m));
    }
    graph
}

#[test]
fn no_module_imports_its_importers() {
    let root = repo_root();
    for (dir, _) in LAYERS {
        let graph = module_graph(&root.join(dir));
        assert!(graph.len() >= 2, "{dir}: found only {graph:?}");
        if let Some(cycle) = find_cycle(&graph) {
            panic!(
                "{dir}: modules import each other in a circle: {}",
                cycle.join(" → ")
            );
        }
    }
}

#[test]
fn library_crates_depend_one_way() {
    let root = repo_root();
    for (dir, allowed) in LAYERS {
        let manifest = std::fs::read_to_string(root.join(dir).join("Cargo.toml")).unwrap();
        let doc: toml::Table = manifest.parse().unwrap();
        let deps = doc
            .get("dependencies")
            .and_then(|d| d.as_table())
            .unwrap_or_else(|| panic!("{dir}/Cargo.toml: no [dependencies]"));
        let handeye: BTreeSet<&str> = deps
            .keys()
            .map(String::as_str)
            .filter(|k| k.starts_with("handeye"))
            .collect();
        let allowed: BTreeSet<&str> = allowed.iter().copied().collect();
        assert!(
            handeye.is_subset(&allowed),
            "{dir} depends on {:?}; its layer allows only {allowed:?}",
            handeye.difference(&allowed).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(find_cycle(&g).unwrap(), ["a", "b", "c", "a"]);
    let dag: BTreeMap<String, BTreeSet<String>> = [("a", vec!["b"]), ("b", vec![])]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
        .collect();
    assert_eq!(find_cycle(&dag), None);
    assert_eq!(
        crate_refs("use crate::ipc::X; handeye_contract::vec3::V3; crate::mapping"),
        ["ipc", "mapping"].into_iter().map(String::from).collect()
    );
}

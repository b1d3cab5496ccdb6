//! Which files some process holds open (`/proc/*/fd`), and the names parsed out of iceoryx2's
//! files.

use super::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Paths under given directories that some process holds open (`/proc/<pid>/fd`). A process
/// whose descriptors cannot be read (other than one that exited meanwhile) makes the scan
/// incomplete: then every path counts as held, and nothing is removed on its account.
#[derive(Debug, Default)]
pub struct InUse {
    paths: HashSet<PathBuf>,
    /// A process could not be inspected.
    pub incomplete: bool,
}

impl InUse {
    /// Scans `/proc/*/fd`.
    pub fn scan(dirs: &[&Path]) -> Self {
        let mut me = InUse::default();
        let under = |p: &Path| dirs.iter().any(|d| p.starts_with(d));
        for e in read_dir(Path::new("/proc")) {
            let name = e.file_name();
            let Some(pid) = name
                .to_str()
                .filter(|s| s.bytes().all(|b| b.is_ascii_digit()))
            else {
                continue;
            };
            match std::fs::read_dir(Path::new("/proc").join(pid).join("fd")) {
                Ok(rd) => {
                    for fd in rd.flatten() {
                        if let Ok(target) = std::fs::read_link(fd.path()) {
                            let target = strip_deleted(target);
                            if under(&target) {
                                me.paths.insert(target);
                            }
                        }
                    }
                }
                // The process exited meanwhile: it holds nothing.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(_) => me.incomplete = true,
            }
        }
        me
    }

    /// Whether some process holds `p` open (always true after an incomplete scan).
    pub fn holds(&self, p: &Path) -> bool {
        self.incomplete || self.paths.contains(p)
    }
}

/// The `unique_service_id` of a static service config (iceoryx2 0.10 writes it as TOML: a
/// table `[unique_service_id]` with `payload_value` and `unique_value`; the id is their u128
/// `payload_value | unique_value << 64`, the name of the dynamic config).
pub(super) fn unique_service_id(text: &str) -> Option<u128> {
    let mut in_table = false;
    let (mut payload, mut unique) = (None, None);
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_table = line == "[unique_service_id]";
            continue;
        }
        if !in_table {
            continue;
        }
        if let Some((k, v)) = line.split_once('=') {
            let v = v.trim().parse::<u64>().ok();
            match k.trim() {
                "payload_value" => payload = v,
                "unique_value" => unique = v,
                _ => {}
            }
        }
    }
    Some(u128::from(payload?) | u128::from(unique?) << 64)
}

/// `name` of `dir/<prefix><name><suffix>`.
pub(super) fn file_stem(p: &Path, prefix: &str, suffix: &str) -> Option<String> {
    let n = p.file_name()?.to_str()?;
    Some(n.strip_prefix(prefix)?.strip_suffix(suffix)?.to_string())
}

pub(super) fn strip_deleted(p: PathBuf) -> PathBuf {
    match p.to_str().and_then(|s| s.strip_suffix(" (deleted)")) {
        Some(s) => PathBuf::from(s),
        None => p,
    }
}

//! The inventory of an instance's files: what each one is, by its name and place ([`Kind`]),
//! and their totals ([`Usage`]).

use super::*;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// What an iceoryx2 file of the instance is, as told by its name and place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// `nodes/P<node>.node_monitor[_context|_owner_lock]`.
    NodeMonitor {
        /// Node id.
        node: u128,
    },
    /// `nodes/<node>/Pnode.details`.
    NodeDetails {
        /// Node id.
        node: u128,
    },
    /// `nodes/<node>/P<hash>.service_tag`.
    ServiceTag {
        /// Node id.
        node: u128,
    },
    /// `nodes/<node>/P<port>.port_tag`.
    PortTag {
        /// Node id.
        node: u128,
        /// Port id.
        port: u128,
    },
    /// Anything else under `nodes/<node>/`.
    NodeOther {
        /// Node id.
        node: u128,
    },
    /// Under `services/`: static service configs and service resources.
    Service,
    /// Shared memory `P<h>_<port>.data`: a port's data segment.
    DataSegment {
        /// Port id.
        port: u128,
    },
    /// Shared memory `P<h>_<sender>_<receiver>.connection`.
    Connection {
        /// Sending port id.
        sender: u128,
        /// Receiving port id.
        receiver: u128,
    },
    /// Shared memory `P<h>_<id>.dynamic`: a service's dynamic config.
    DynamicConfig {
        /// The service's unique id (its static config's `unique_service_id`).
        service: u128,
    },
    /// An empty directory `nodes/<node>/` (a node killed between creating its directory and its
    /// details file). It carries no prefix: the root should be the instance's own.
    EmptyNodeDir {
        /// Node id.
        node: u128,
    },
    /// Shared memory `….global_mgmt`: the instance's id counter (kept for the instance's life).
    GlobalMgmt,
    /// Any other file with the prefix.
    Other,
}

/// One file of the instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoxFile {
    /// Full path.
    pub path: PathBuf,
    /// Size, bytes.
    pub bytes: u64,
    /// What it is.
    pub kind: Kind,
    /// In shared memory (`/dev/shm`), not under the root.
    pub shm: bool,
    /// Last modification.
    pub modified: Option<SystemTime>,
}

/// Totals over an instance's files, as status reports them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Usage {
    /// Files under the root with the prefix, and shared-memory files with the prefix.
    pub files: u64,
    /// Their total size, bytes.
    pub bytes: u64,
    /// Of those, shared-memory segments (`/dev/shm`).
    pub segments: u64,
    /// Their total size, bytes.
    pub segment_bytes: u64,
}

impl Usage {
    /// Totals of `files`.
    pub fn of(files: &[IoxFile]) -> Self {
        let mut u = Usage::default();
        for f in files {
            u.files += 1;
            u.bytes += f.bytes;
            if f.shm {
                u.segments += 1;
                u.segment_bytes += f.bytes;
            }
        }
        u
    }
}

/// The instance: its root directory and prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instance {
    /// iceoryx2 root directory.
    pub root: PathBuf,
    /// iceoryx2 `global.prefix`.
    pub prefix: String,
    /// Shared-memory directory ([`SHM_DIR`]; a test may point it elsewhere).
    pub shm: PathBuf,
}

impl Instance {
    /// The instance of `settings` (the default root when none is set).
    pub fn of(settings: &crate::ipc::IpcSettings) -> Self {
        let root = if settings.iceoryx2_root.is_empty() {
            DEFAULT_ROOT
        } else {
            settings.iceoryx2_root.as_str()
        };
        Self {
            root: PathBuf::from(root),
            prefix: settings.iceoryx2_prefix.clone(),
            shm: PathBuf::from(SHM_DIR),
        }
    }

    /// Every file of the instance, sorted by path. Unreadable directories count as empty.
    pub fn files(&self) -> Vec<IoxFile> {
        let mut out = Vec::new();
        if self.prefix.is_empty() {
            // Without a prefix nothing can be told apart from other programs' files.
            return out;
        }
        let nodes = self.root.join("nodes");
        for e in read_dir(&nodes) {
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            if path.is_dir() {
                let Ok(node) = name.parse::<u128>() else {
                    continue;
                };
                if read_dir(&path).next().is_none() {
                    push(&mut out, path, Kind::EmptyNodeDir { node }, false);
                    continue;
                }
                for f in read_dir(&path) {
                    let fname = f.file_name().to_string_lossy().into_owned();
                    let Some(rest) = fname.strip_prefix(&self.prefix) else {
                        continue;
                    };
                    let kind = if rest == "node.details" {
                        Kind::NodeDetails { node }
                    } else if rest.ends_with(".service_tag") {
                        Kind::ServiceTag { node }
                    } else if let Some(port) = rest
                        .strip_suffix(".port_tag")
                        .and_then(|p| p.parse::<u128>().ok())
                    {
                        Kind::PortTag { node, port }
                    } else {
                        Kind::NodeOther { node }
                    };
                    push(&mut out, f.path(), kind, false);
                }
            } else if let Some(rest) = name.strip_prefix(&self.prefix) {
                let kind = monitor_node(rest)
                    .map(|node| Kind::NodeMonitor { node })
                    .unwrap_or(Kind::Other);
                push(&mut out, path, kind, false);
            }
        }
        let mut services = Vec::new();
        walk(&self.root.join("services"), &self.prefix, &mut services);
        for p in services {
            push(&mut out, p, Kind::Service, false);
        }
        for e in read_dir(&self.shm) {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(rest) = name.strip_prefix(&self.prefix) else {
                continue;
            };
            push(&mut out, e.path(), shm_kind(rest), true);
        }
        out.sort_by(|a, b| a.path.cmp(&b.path));
        out
    }

    /// Totals of [`Instance::files`].
    pub fn usage(&self) -> Usage {
        Usage::of(&self.files())
    }
}

pub(super) fn read_dir(dir: &Path) -> impl Iterator<Item = std::fs::DirEntry> {
    std::fs::read_dir(dir).into_iter().flatten().flatten()
}

/// Files with the prefix anywhere under `dir` (directories are recursed whatever their name:
/// iceoryx2 names per-service resource directories by hash alone).
pub(super) fn walk(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    for e in read_dir(dir) {
        let p = e.path();
        if p.is_dir() {
            walk(&p, prefix, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(p);
        }
    }
}

pub(super) fn push(out: &mut Vec<IoxFile>, path: PathBuf, kind: Kind, shm: bool) {
    let meta = std::fs::symlink_metadata(&path).ok();
    out.push(IoxFile {
        bytes: meta.as_ref().map_or(0, |m| m.len()),
        modified: meta.and_then(|m| m.modified().ok()),
        path,
        kind,
        shm,
    });
}

/// The node id of a monitor file name (prefix removed): `<id>.node_monitor`, `…_context`,
/// `…_owner_lock`.
pub(super) fn monitor_node(rest: &str) -> Option<u128> {
    let base = rest
        .strip_suffix(".node_monitor")
        .or_else(|| rest.strip_suffix(".node_monitor_context"))
        .or_else(|| rest.strip_suffix(".node_monitor_owner_lock"))?;
    base.parse().ok()
}

/// The kind of a shared-memory file (prefix removed): `<h>_<name><suffix>`.
pub(super) fn shm_kind(rest: &str) -> Kind {
    let Some((_, name)) = rest.split_once('_') else {
        return Kind::Other;
    };
    if let Some(port) = name
        .strip_suffix(".data")
        .and_then(|p| p.parse::<u128>().ok())
    {
        return Kind::DataSegment { port };
    }
    if let Some((s, r)) = name
        .strip_suffix(".connection")
        .and_then(|c| c.split_once('_'))
    {
        if let (Ok(sender), Ok(receiver)) = (s.parse(), r.parse()) {
            return Kind::Connection { sender, receiver };
        }
    }
    if let Some(service) = name
        .strip_suffix(".dynamic")
        .and_then(|p| p.parse::<u128>().ok())
    {
        return Kind::DynamicConfig { service };
    }
    if name.ends_with(".global_mgmt") {
        return Kind::GlobalMgmt;
    }
    Kind::Other
}

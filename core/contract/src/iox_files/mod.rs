//! The files of one iceoryx2 instance (its root directory and its `global.prefix`): an
//! inventory that status reports ([`Usage`]), and the removal of leftovers that iceoryx2 0.10's
//! own dead-node cleanup cannot see ([`Sweeper`]).
//!
//! iceoryx2 keeps, for an instance with root `R` and prefix `P`:
//! - `R/nodes/P<node>.node_monitor`, `…_context`, `…_owner_lock`: a node's liveness token (file
//!   locks); `Node::list` reads these;
//! - `R/nodes/<node>/Pnode.details`, `P<hash>.service_tag`, `P<port>.port_tag`: what the node
//!   owns, which its dead-node cleanup follows;
//! - `R/services/P<hash>.service` (and per-service resource directories): static service configs;
//! - `/dev/shm/P<h>_<port>.data` (a port's data segment), `P<h>_<sender>_<receiver>.connection`,
//!   `P<h>_<service id>.dynamic`, `P<h>_node.<version>.global_mgmt` (shared memory).
//!
//! A process SIGKILLed in the middle of creating its node, a tag, a service or a port can leave
//! files that no `Node::list` entry points to, or a dead node whose cleanup can never complete
//! (docs/operations.md §7, "Leftover files", has the table). [`Sweeper`] removes exactly those,
//! under the instance's root and prefix only (shared memory only under a prefix of the
//! instance's own, [`DEFAULT_PREFIX`]), and only once it has proved that no live process owns
//! them ([`Reason`] states each proof); a leftover must also be older than [`GRACE`] and have
//! been seen by the previous sweep too. For a dead node whose details are lost it writes them
//! back, so that iceoryx2's own cleanup can finish it.
//!
//! This runs on non-real-time threads only (the daemon's control thread, the plant's
//! housekeeping thread): it reads directories and `/proc`, and allocates.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Where POSIX shared memory lives on this platform.
pub const SHM_DIR: &str = "/dev/shm";

/// How old a leftover must be before it is removed: far longer than the microseconds a live
/// process spends between creating a node's files.
pub const GRACE: Duration = Duration::from_secs(2);

/// iceoryx2's default prefix. Shared memory carries the prefix but not the root, so under this
/// prefix the shared-memory files of every iceoryx2 program with the default prefix look alike:
/// [`Sweeper`] then leaves shared memory alone.
pub const DEFAULT_PREFIX: &str = "iox2_";

/// iceoryx2's default root when none is configured.
pub const DEFAULT_ROOT: &str = "/tmp/iceoryx2/";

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

fn read_dir(dir: &Path) -> impl Iterator<Item = std::fs::DirEntry> {
    std::fs::read_dir(dir).into_iter().flatten().flatten()
}

/// Files with the prefix anywhere under `dir` (directories are recursed whatever their name:
/// iceoryx2 names per-service resource directories by hash alone).
fn walk(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    for e in read_dir(dir) {
        let p = e.path();
        if p.is_dir() {
            walk(&p, prefix, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(p);
        }
    }
}

fn push(out: &mut Vec<IoxFile>, path: PathBuf, kind: Kind, shm: bool) {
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
fn monitor_node(rest: &str) -> Option<u128> {
    let base = rest
        .strip_suffix(".node_monitor")
        .or_else(|| rest.strip_suffix(".node_monitor_context"))
        .or_else(|| rest.strip_suffix(".node_monitor_owner_lock"))?;
    base.parse().ok()
}

/// The kind of a shared-memory file (prefix removed): `<h>_<name><suffix>`.
fn shm_kind(rest: &str) -> Kind {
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
fn unique_service_id(text: &str) -> Option<u128> {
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
fn file_stem(p: &Path, prefix: &str, suffix: &str) -> Option<String> {
    let n = p.file_name()?.to_str()?;
    Some(n.strip_prefix(prefix)?.strip_suffix(suffix)?.to_string())
}

fn strip_deleted(p: PathBuf) -> PathBuf {
    match p.to_str().and_then(|s| s.strip_suffix(" (deleted)")) {
        Some(s) => PathBuf::from(s),
        None => p,
    }
}

/// Why a file is a leftover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    /// A node directory without any liveness token: its process was killed between creating
    /// the two, and `Node::list` never shows it.
    NodeWithoutToken,
    /// A liveness token stuck "starting" whose files no process holds open: its process was
    /// killed while creating it, and `Node::list` never shows it.
    TokenNeverFinished,
    /// A data segment that no node's port tag names, or a connection with an end no port tag
    /// names. A port's tag is created before its segment and connections and removed after
    /// them, so no live port owns the segment, and the connection has a dead end.
    UntaggedSegment,
    /// A static service config that no node's service tag names. A node creates its tag before
    /// the service's static config and holds it while it uses the service, so no live node
    /// uses it; it is what a process killed while creating the service left (iceoryx2 issue
    /// #1584).
    UntaggedService,
    /// A service's dynamic config whose static config is gone (a process killed while it
    /// removed the service, static config first): no process can open the service any more.
    OrphanDynamicConfig,
    /// An empty node directory with no token of any prefix for its id.
    EmptyNodeDir,
    /// A shared-memory file of size 0: its creator was killed between creating it and giving
    /// it its size (a live creator does both at once). iceoryx2 0.10's open of such a file
    /// waits for it for ever, ignoring its timeout, so a dead-node cleanup that meets it never
    /// returns; [`Housekeeping::run`] skips the cleanup while one exists.
    EmptySegment,
    /// An unfinished (empty, never made read-only) tag of a dead node: its process was killed
    /// while creating it. iceoryx2 does not list it, so it keeps the node's directory from being
    /// removed and the node's cleanup from ever completing.
    UnfinishedTag,
}

/// A removed (or removable) leftover.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Leftover {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Why.
    pub reason: Reason,
}

/// How `Node::list` reports a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Listed {
    /// Alive.
    Alive,
    /// Dead; `details` tells whether its details could be read.
    Dead {
        /// The node's details were readable.
        details: bool,
    },
    /// Inaccessible or undefined.
    Other,
}

/// Every node `Node::list` reports for `cfg`; None when the list cannot be read (then nothing
/// may be swept).
pub fn list_nodes(cfg: &iceoryx2::config::Config) -> Option<HashMap<u128, Listed>> {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let mut ids = HashMap::new();
    Node::<crate::ipc::IoxService>::list(cfg, |s| {
        let (id, l) = match &s {
            NodeState::Alive(v) => (v.id().value(), Listed::Alive),
            NodeState::Dead(v) => (
                v.id().value(),
                Listed::Dead {
                    details: v.details().is_some(),
                },
            ),
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => (id.value(), Listed::Other),
        };
        ids.insert(id, l);
        CallbackProgression::Continue
    })
    .ok()?;
    Some(ids)
}

/// What one [`Sweeper::sweep`] did.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct SweepReport {
    /// Files removed.
    pub removed: Vec<Leftover>,
    /// Dead nodes whose details were written back so that iceoryx2's cleanup can find them.
    pub repaired: Vec<u128>,
}

/// Finds and removes the leftovers of an instance (see the module docs for the proof required).
/// Call [`Sweeper::sweep`] about once a second on a non-real-time thread, just before
/// `Node::try_cleanup_dead_nodes`.
#[derive(Debug)]
pub struct Sweeper {
    instance: Instance,
    /// The details file of a live node of this process on this instance (the template written
    /// back for dead nodes that lost theirs; iceoryx2 reads only the config from it).
    template: Option<PathBuf>,
    /// Candidates seen by the previous sweep.
    seen: HashSet<(PathBuf, Reason)>,
    /// Leftovers removed since creation.
    pub removed: u64,
    /// Their bytes.
    pub removed_bytes: u64,
    /// Dead nodes repaired since creation.
    pub repaired: u64,
    /// How old a leftover must be ([`GRACE`]).
    pub grace: Duration,
}

/// The mode iceoryx2 creates a static-storage file (tag, details) with; it makes it read-only
/// once it is complete.
const UNFINISHED_MODE: u32 = 0o600;
/// The mode of a complete static-storage file.
const FINISHED_MODE: u32 = 0o400;

fn mode(f: &IoxFile) -> Option<u32> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::symlink_metadata(&f.path)
        .ok()
        .map(|m| m.permissions().mode() & 0o777)
}

impl Sweeper {
    /// A sweeper for `instance`; `own_node` is a live node of this process on it (its details
    /// are the template for [`Reason::UnfinishedTag`] repairs).
    pub fn new(instance: Instance, own_node: Option<u128>) -> Self {
        let template = own_node.map(|id| {
            instance
                .root
                .join("nodes")
                .join(id.to_string())
                .join(format!("{}node.details", instance.prefix))
        });
        Self {
            instance,
            template,
            seen: HashSet::new(),
            removed: 0,
            removed_bytes: 0,
            repaired: 0,
            grace: GRACE,
        }
    }

    /// The instance swept.
    pub fn instance(&self) -> &Instance {
        &self.instance
    }

    /// Leftovers in `files` that pass every check but the second sighting, given the nodes
    /// that `Node::list` reports (listed nodes are iceoryx2's own business, except for the
    /// unfinished tags of dead ones).
    pub fn candidates(
        &self,
        files: &[IoxFile],
        listed: &HashMap<u128, Listed>,
        now: SystemTime,
    ) -> Vec<Leftover> {
        let old = |f: &IoxFile| {
            f.modified
                .and_then(|m| now.duration_since(m).ok())
                .is_some_and(|age| age >= self.grace)
        };
        let mut monitors: HashMap<u128, Vec<&IoxFile>> = HashMap::new();
        let mut dirs: HashMap<u128, Vec<&IoxFile>> = HashMap::new();
        let mut tagged: HashSet<u128> = HashSet::new();
        let mut service_tags: HashSet<String> = HashSet::new();
        for f in files {
            if let Kind::ServiceTag { .. } = f.kind {
                if let Some(h) = file_stem(&f.path, &self.instance.prefix, ".service_tag") {
                    service_tags.insert(h);
                }
            }
            match f.kind {
                Kind::NodeMonitor { node } => monitors.entry(node).or_default().push(f),
                Kind::PortTag { node, port } => {
                    tagged.insert(port);
                    dirs.entry(node).or_default().push(f);
                }
                Kind::NodeDetails { node }
                | Kind::ServiceTag { node }
                | Kind::NodeOther { node } => dirs.entry(node).or_default().push(f),
                _ => {}
            }
        }
        // The unique ids of the services whose static config exists (None: one is unreadable,
        // then no dynamic config is judged).
        let static_ids: Option<HashSet<u128>> = files
            .iter()
            .filter(|f| f.kind == Kind::Service && f.path.extension() == Some("service".as_ref()))
            .map(|f| {
                std::fs::read_to_string(&f.path)
                    .ok()
                    .and_then(|t| unique_service_id(&t))
            })
            .collect();
        let any_token = |node: u128| {
            let id = node.to_string();
            read_dir(&self.instance.root.join("nodes")).any(|e| {
                e.file_name()
                    .to_str()
                    .and_then(|n| n.split_once(".node_monitor"))
                    .is_some_and(|(stem, _)| stem.ends_with(&id))
            })
        };
        let leftover = |f: &IoxFile, reason| Leftover {
            path: f.path.clone(),
            bytes: f.bytes,
            reason,
        };
        let mut out = Vec::new();
        let mut in_use: Option<InUse> = None;
        let scan = || InUse::scan(&[self.instance.root.as_path(), self.instance.shm.as_path()]);
        for (node, dir) in &dirs {
            match listed.get(node) {
                Some(Listed::Dead { .. }) => {
                    // iceoryx2 says its process is gone: only an unfinished tag stands between
                    // it and a complete cleanup.
                    out.extend(
                        dir.iter()
                            .filter(|f| {
                                matches!(f.kind, Kind::ServiceTag { .. } | Kind::PortTag { .. })
                                    && f.bytes == 0
                                    && mode(f) == Some(UNFINISHED_MODE)
                            })
                            .map(|f| leftover(f, Reason::UnfinishedTag)),
                    );
                }
                Some(_) => {}
                None if monitors.contains_key(node) => {}
                None => {
                    if dir.iter().all(|f| old(f)) {
                        out.extend(dir.iter().map(|f| leftover(f, Reason::NodeWithoutToken)));
                    }
                }
            }
        }
        for (node, mon) in &monitors {
            if listed.contains_key(node) || !mon.iter().all(|f| old(f)) {
                continue;
            }
            let used = in_use.get_or_insert_with(scan);
            if mon.iter().any(|f| used.holds(&f.path)) {
                continue;
            }
            let dir = dirs.get(node).map(Vec::as_slice).unwrap_or(&[]);
            if !dir.iter().all(|f| old(f)) {
                continue;
            }
            out.extend(
                mon.iter()
                    .chain(dir)
                    .map(|f| leftover(f, Reason::TokenNeverFinished)),
            );
        }
        // Shared memory is named by prefix only: with a prefix of its own it is the instance's.
        let own_shm = self.instance.prefix != DEFAULT_PREFIX;
        for f in files {
            if f.shm && !own_shm {
                continue;
            }
            let untagged = match f.kind {
                Kind::DataSegment { port } => !tagged.contains(&port),
                // One end is gone (killed after the connection was made, before it registered,
                // so that the other end never disconnects it): a connection with a dead end
                // carries nothing any more.
                Kind::Connection { sender, receiver } => {
                    !tagged.contains(&sender) || !tagged.contains(&receiver)
                }
                _ => false,
            };
            if f.shm && f.bytes == 0 && old(f) {
                out.push(leftover(f, Reason::EmptySegment));
                continue;
            }
            if untagged && old(f) {
                out.push(leftover(f, Reason::UntaggedSegment));
            }
            if let Kind::DynamicConfig { service } = f.kind {
                if old(f)
                    && static_ids
                        .as_ref()
                        .is_some_and(|ids| !ids.contains(&service))
                {
                    out.push(leftover(f, Reason::OrphanDynamicConfig));
                }
            }
            if let Kind::EmptyNodeDir { node } = f.kind {
                if old(f) && !listed.contains_key(&node) && !any_token(node) {
                    out.push(leftover(f, Reason::EmptyNodeDir));
                }
            }
            if f.kind == Kind::Service && old(f) {
                if let Some(h) = file_stem(&f.path, &self.instance.prefix, ".service") {
                    if f.path.parent() == Some(&self.instance.root.join("services"))
                        && !service_tags.contains(&h)
                    {
                        out.push(leftover(f, Reason::UntaggedService));
                    }
                }
            }
        }
        out.sort_by(|a, b| a.path.cmp(&b.path));
        out
    }

    /// One sweep: lists the files, removes the candidates ([`Sweeper::candidates`]) that the
    /// previous sweep found too (unfinished tags of dead nodes at once), and writes the details
    /// back for dead nodes that lost theirs, so that the `try_cleanup_dead_nodes` that follows
    /// can remove them. `listed` is [`list_nodes`].
    pub fn sweep(&mut self, listed: &HashMap<u128, Listed>) -> SweepReport {
        let files = self.instance.files();
        let found = self.candidates(&files, listed, SystemTime::now());
        let mut report = SweepReport::default();
        let mut seen = HashSet::new();
        for l in found {
            let key = (l.path.clone(), l.reason);
            if l.reason == Reason::UnfinishedTag || self.seen.contains(&key) {
                let gone = if l.reason == Reason::EmptyNodeDir {
                    // Fails, harmlessly, if a file appeared meanwhile.
                    std::fs::remove_dir(&l.path)
                } else {
                    std::fs::remove_file(&l.path)
                };
                if gone.is_ok() {
                    self.removed += 1;
                    self.removed_bytes += l.bytes;
                    report.removed.push(l);
                }
            } else {
                seen.insert(key);
            }
        }
        self.seen = seen;
        let nodes = self.instance.root.join("nodes");
        for l in &report.removed {
            if matches!(
                l.reason,
                Reason::NodeWithoutToken | Reason::TokenNeverFinished
            ) {
                if let Some(dir) = l.path.parent().filter(|d| *d != nodes) {
                    // Only ever an empty directory: other prefixes' files keep theirs.
                    let _ = std::fs::remove_dir(dir);
                }
            }
        }
        for (node, l) in listed {
            if *l == (Listed::Dead { details: false }) && self.write_details(*node) {
                self.repaired += 1;
                report.repaired.push(*node);
            }
        }
        report
    }

    /// Writes the template details for a dead node whose details iceoryx2 cannot read
    /// (missing, unfinished, or left empty by a housekeeper killed while it repaired them): into
    /// a temporary file, made read-only as iceoryx2 makes its own, then renamed over the node's
    /// details in one step, so that a kill at any point leaves either the old state or the
    /// repaired one (and at worst the temporary file, which the next repair replaces).
    fn write_details(&self, node: u128) -> bool {
        use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
        let Some(template) = &self.template else {
            return false;
        };
        let Ok(bytes) = std::fs::read(template) else {
            return false;
        };
        let dir = self.instance.root.join("nodes").join(node.to_string());
        let path = dir.join(format!("{}node.details", self.instance.prefix));
        let tmp = dir.join(format!("{}node.details.repair", self.instance.prefix));
        if std::fs::create_dir_all(&dir).is_err() {
            return false;
        }
        let _ = std::fs::remove_file(&tmp);
        let ok = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(UNFINISHED_MODE)
            .open(&tmp)
            .and_then(|mut f| std::io::Write::write_all(&mut f, &bytes))
            .and_then(|()| {
                std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(FINISHED_MODE))
            })
            .and_then(|()| std::fs::rename(&tmp, &path))
            .is_ok();
        if !ok {
            let _ = std::fs::remove_file(&tmp);
        }
        ok
    }
}

/// The periodic iceoryx2 housekeeping of a process: [`Sweeper::sweep`], then
/// `try_cleanup_dead_nodes`, then the instance's [`Usage`]. Run [`Housekeeping::run`] about
/// once a second on a non-real-time thread.
#[derive(Debug)]
pub struct Housekeeping {
    cfg: iceoryx2::config::Config,
    sweeper: Sweeper,
}

/// What one [`Housekeeping::run`] did and saw.
#[derive(Debug, Default, Clone)]
pub struct Round {
    /// The sweep.
    pub sweep: SweepReport,
    /// Dead nodes iceoryx2 removed.
    pub cleaned: u64,
    /// The instance's files after it.
    pub usage: Usage,
}

impl Housekeeping {
    /// Housekeeping for `node`'s instance (`settings`).
    pub fn new(
        settings: &crate::ipc::IpcSettings,
        node: &iceoryx2::node::Node<crate::ipc::IoxService>,
    ) -> Result<Self, crate::ipc::IpcError> {
        Ok(Self {
            cfg: settings.iceoryx2_config()?,
            sweeper: Sweeper::new(Instance::of(settings), Some(node.id().value())),
        })
    }

    /// The sweeper (its running totals).
    pub fn sweeper(&self) -> &Sweeper {
        &self.sweeper
    }

    /// One round.
    pub fn run(&mut self, node: &iceoryx2::node::Node<crate::ipc::IoxService>) -> Round {
        let sweep = match list_nodes(&self.cfg) {
            Some(listed) => self.sweeper.sweep(&listed),
            None => SweepReport::default(),
        };
        // iceoryx2's cleanup would hang on an empty segment (Reason::EmptySegment): wait until
        // the sweep has removed it (a few seconds).
        let own_shm = self.sweeper.instance.prefix != DEFAULT_PREFIX;
        let empty_segment = own_shm
            && self
                .sweeper
                .instance
                .files()
                .iter()
                .any(|f| f.shm && f.bytes == 0);
        let cleaned = if empty_segment {
            0
        } else {
            node.try_cleanup_dead_nodes().cleanups
        };
        Round {
            sweep,
            cleaned,
            usage: self.sweeper.instance.usage(),
        }
    }
}

#[cfg(test)]
mod tests;

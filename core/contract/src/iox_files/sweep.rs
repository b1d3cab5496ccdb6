//! The leftovers of an instance, the proof that no live process owns each one ([`Reason`]),
//! and their removal ([`Sweeper`]).

use super::*;
use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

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
    pub(super) instance: Instance,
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
pub(super) const UNFINISHED_MODE: u32 = 0o600;
/// The mode of a complete static-storage file.
pub(super) const FINISHED_MODE: u32 = 0o400;

pub(super) fn mode(f: &IoxFile) -> Option<u32> {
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

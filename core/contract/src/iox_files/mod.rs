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

mod housekeeping;
mod in_use;
mod inventory;
mod sweep;

pub use housekeeping::*;
pub use in_use::*;
pub use inventory::*;
pub use sweep::*;

use std::time::Duration;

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

#[cfg(test)]
mod tests;

//! `handeye-bridge`: joins the handeye processes of two hosts over Zenoh. It forwards chosen
//! services of this host's iceoryx2 instance to Zenoh key expressions (publish-subscribe streams
//! as Zenoh publications, request-response services as Zenoh queries) and back on the other
//! host, typed by the wire contract. It runs as its own process, off the daemon's real-time
//! path, and never blocks the local side: bounded queues shed their oldest message.
//!
//! Modules, from the pure to the running:
//! - [`envelope`]: the framing every message carries on Zenoh (contract version, type name,
//!   payload size) and its checks; fuzzed by `fuzz/fuzz_targets/bridge_envelope.rs`.
//! - [`clock`]: the peer's clock offset from a ping exchange, and the time-stamp mapping.
//! - [`config`]: the TOML configuration, raw then validated.
//! - [`stats`]: the counters and the status document.
//! - `net` (feature `net`): the Zenoh session, the local iceoryx2 thread and the queues.

pub mod clock;
pub mod config;
pub mod envelope;
#[cfg(feature = "net")]
pub mod net;
pub mod stats;

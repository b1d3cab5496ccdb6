//! handeye-contract: what every party of a handeye instance agrees on, and what a plant written in
//! another language mirrors.
//!
//! - [`ipc`]: the iceoryx2 payload types with their `type_name`s, the contract version, service
//!   names and QoS, and the port builders;
//! - [`request`]: the client request codec and its field-by-field validation;
//! - [`lockstep`]: the virtual time line shared by lockstep plant, daemon and driver;
//! - [`reclog`]: the recording format;
//! - [`latency`]: the latency histograms, their allocation-free recording and the report format;
//! - [`clock`] and [`vec3`]: CLOCK_MONOTONIC time and the `[f64; 3]` helpers the wire uses;
//! - [`shutdown`] and [`process`]: the process plumbing every binary shares (the SIGTERM/SIGINT
//!   flag, child processes stopped and reaped safely).
//!
//! This crate depends on no other handeye crate: the dependencies of the workspace point from
//! configuration to algorithms to this contract, never back (`docs/architecture.md`).

// Component-wise 3-vector arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod clock;
pub mod iox_files;
pub mod ipc;
pub mod latency;
pub mod lockstep;
pub mod process;
pub mod reclog;
pub mod request;
pub mod shutdown;
pub mod vec3;

//! The wire contract between `sim-plant` (or a real plant), `handeyed` and `handeyectl`.
//!
//! Every payload is `#[repr(C)]`, `Copy`, fixed-size, made only of `u32`, `u64` and `f64`, and
//! carries an explicit iceoryx2 `type_name`, so that a plant written in another language can
//! match it from `docs/ipc.md` alone. All services live under a configurable prefix (default
//! `handeye/`). Time stamps are CLOCK_MONOTONIC nanoseconds; features are normalised image
//! coordinates (focal length 1); accelerations are m/s² in the arm's base frame.
//!
//! The payloads are kept by the service that carries them, one module each, and re-exported
//! here, so that every one is named `ipc::X` (the layout tests compare them all with
//! `docs/ipc.md`): `features`, `hand_state`, `commands`, `ground_truth`, `samples`, `lockstep`
//! (streams); `control` and `report` (request-response services) with `status` and
//! `status_values` (the snapshot the `status` topic and every control response carry);
//! `plant_latency`. The service names are [`service`], the QoS and the openers `ports`.

use iceoryx2::prelude::*;

pub mod explain;
mod ports;
pub mod service;

mod commands;
mod control;
mod features;
mod ground_truth;
mod hand_state;
mod lockstep;
mod plant_latency;
mod report;
mod samples;
mod status;
mod status_values;

pub use commands::*;
pub use control::*;
pub use features::*;
pub use ground_truth::*;
pub use hand_state::*;
pub use lockstep::*;
pub use plant_latency::*;
pub use ports::*;
pub use report::*;
pub use samples::*;
pub use status::*;
pub use status_values::*;

/// The iceoryx2 service flavour used by every handeye process (inter-process, shared memory).
pub type IoxService = iceoryx2::service::ipc::Service;

/// Version of this contract; bumped on any layout change. Carried in [`Status::contract_version`].
pub const CONTRACT_VERSION: u32 = 11;

#[cfg(test)]
mod doc_facts_tests;
#[cfg(test)]
pub(crate) mod layout_tests;

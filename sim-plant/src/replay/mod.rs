//! The replay plant (`sim-plant replay FILE [--lockstep]`): plays a recording made by
//! `handeyectl record` (`handeye_contract::reclog`) back into a daemon instead of simulating.
//!
//! - **Real time** ([`run_realtime`]): publishes the recorded feature samples (and ground truth)
//!   at their original relative times, their time stamps shifted to now, and notifies
//!   `frame_event` after each feature, so that a real-time daemon sees a fresh camera stream.
//!   Open loop: the daemon's commands are not read. For offline analysis of a session.
//! - **Lockstep** ([`run_lockstep`]), the exact check: drives a daemon running with
//!   `servo.trigger = "lockstep"` through the recorded daemon session, one recorded command at a
//!   time, and compares every command it answers with the recorded one, field by field and
//!   floats bitwise. For each recorded command, in seq order: set the recorded target through
//!   the control service if it differs from the one in force; publish the feature sample the
//!   recorded cycle read (`input_seq`), if any, and the recorded hand state it read
//!   (`hand_seq`, contract 8), if any ([`Session::hand_states`]); publish `Tick { step: i, time_ns:
//!   send_time_ns }`; wait for the daemon's command with that `send_time_ns` (resending the
//!   tick every 50 ms of wall time, giving up after 10 s) and compare.
//!
//! What the daemon does not see on a stream cannot be replayed: a SetTarget repeating the
//! target in force, a Stop while no target is set, or a collect run (refused) leave no trace in
//! the commands. The daemon must run the recorded session's configuration and network.
//!
//! The parts, each a module: `session` (the session to replay, taken from the recording alone:
//! which inputs each command's cycle read), `compare` (the command comparison and what a
//! lockstep replay found), `lockstep` (driving the daemon, tick by tick), `control` (its
//! control-service requests) and `realtime`.

use anyhow::{Context, Result};
use handeye_contract::ipc::{self, qos, IpcSettings};
use iceoryx2::prelude::*;
use std::time::Duration;

mod compare;
mod control;
mod lockstep;
mod realtime;
mod session;

pub use compare::{diff_commands, LockstepOutcome};
pub use lockstep::run_lockstep;
pub use realtime::{run_realtime, RealtimeOutcome};
pub use session::{lockstep_session, Session, HAND_SEQ_CONTRACT};

/// How long to wait for the daemon's answer to one tick, or for the daemon to appear.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// A stream the replay publishes on.
type Stream<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::IoxService, T, ()>;
/// A publisher on a [`Stream`].
type Publisher<T> = iceoryx2::port::publisher::Publisher<ipc::IoxService, T, ()>;

/// Opens the latest-value stream `suffix` and a publisher on it; `what` names the stream in the
/// error. The stream is returned too, for its subscriber count.
fn publisher<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::IoxService>,
    settings: &IpcSettings,
    suffix: &str,
    what: &str,
) -> Result<(Stream<T>, Publisher<T>)> {
    let stream = ipc::open_stream::<T>(node, settings, suffix, qos::LATEST_BUFFER)?;
    let publisher = stream
        .publisher_builder()
        .create()
        .with_context(|| format!("cannot create the {what} publisher"))?;
    Ok((stream, publisher))
}

#[cfg(test)]
mod tests;

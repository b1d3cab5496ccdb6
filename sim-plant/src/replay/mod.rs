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

#[cfg(test)]
mod tests;

//! The lockstep streams (`lockstep_tick`, `lockstep_permit`, `lockstep_done`; `docs/ipc.md`
//! §7): the plant's request for one step's command, and the pacing between a driver and the
//! plant. The shared time line is [`crate::lockstep`].

use iceoryx2::prelude::*;

/// Lockstep: the plant's request for the command of one step ([`service::LOCKSTEP_TICK`](crate::ipc::service::LOCKSTEP_TICK)).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Tick")]
pub struct Tick {
    /// Physics step index (0, 1, ...; a resent tick repeats it).
    pub step: u64,
    /// Simulated time of the step (CLOCK_MONOTONIC ns on the plant's virtual time line): the
    /// daemon's clock for the cycle, echoed in [`Command::send_time_ns`](crate::ipc::Command::send_time_ns).
    pub time_ns: u64,
}

/// Lockstep pacing between a driver and the plant ([`service::LOCKSTEP_PERMIT`](crate::ipc::service::LOCKSTEP_PERMIT),
/// [`service::LOCKSTEP_DONE`](crate::ipc::service::LOCKSTEP_DONE)).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Permit")]
pub struct Permit {
    /// Permit: steps below this may run. Done: every step below this has run.
    pub until_step: u64,
    /// Done only: simulated time after the last step run (ns).
    pub time_ns: u64,
}

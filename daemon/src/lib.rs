//! The servo loop of `handeyed`, as a library so that it is unit-tested with a mock clock and
//! mock ports, and allocation-tested (`daemon/tests/no_alloc.rs`), apart from the binary's glue.
//!
//! - [`ports`]: the traits the loop runs on (clock, feature and command streams, frame event,
//!   lockstep ticks) and the [`ports::WaitMode`] chosen at set-up;
//! - [`wait`]: how a cycle starts in each wait mode;
//! - [`cycle`]: the loop's state and one cycle ([`cycle::Servo`]);
//! - [`links`]: the bounded channels between the servo and control threads;
//! - [`iox`]: the daemon's implementations of the traits (CLOCK_MONOTONIC, iceoryx2).
//!
//! The binary (`main.rs`) adds the other threads (control, reporting, supervisor), the
//! real-time set-up (`rt.rs`) and the servo thread's start (`servo.rs`).

pub mod cycle;
pub mod iox;
pub mod links;
pub mod ports;
pub mod wait;

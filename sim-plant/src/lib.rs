//! The simulated eye-in-hand plant behind the `sim-plant` binary, as a library so that its
//! pieces can be unit-tested and driven in-process.
//!
//! Modules, from the physics up:
//! - [`arm`]: the translating arm with its acceleration, speed and workspace limits, and the
//!   non-ideal arm of the simulation (servo lag, gain error, braking rate, its own controller's
//!   rate, command rule and jitter);
//! - [`stall`]: stalls of the simulated plant process;
//! - [`object`]: the stick's trajectory over simulation time;
//! - [`geometry`]: the mounted camera's projection of the stick into image features;
//! - [`camera`]: frame timing, sequence numbers, latency and noise;
//! - [`watchdog`]: the command watchdog every plant implements;
//! - [`sim`]: one physics step of the whole plant;
//! - [`hand_state`]: the arm's measured state, published on `hand_state` (contract 6);
//! - [`hardware`]: the camera-side and arm-side traits, the boundary a real driver implements;
//! - [`latency`]: end-to-end latency histograms, recorded in the loop and published;
//! - [`answer_probe`]: benchmarks only, publication → answer latency polled at the plant;
//! - [`run`]: the real-time loop (generic over the hardware traits) and its iceoryx2 ports;
//! - [`lockstep`]: the simulation stepped by the daemon's commands on a simulated clock;
//! - [`replay`]: a recorded feature stream played back into a daemon.

pub mod answer_probe;
pub mod arm;
pub mod camera;
pub mod geometry;
pub mod hand_state;
pub mod hardware;
pub mod housekeeping;
pub mod latency;
pub mod lockstep;
pub mod object;
pub mod replay;
pub mod run;
pub mod sim;
pub mod stall;
pub mod watchdog;

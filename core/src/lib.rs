//! handeye-core: the contract and the algorithms of the handeye uncalibrated visual servo.
//!
//! Everything the three binaries (`handeyed`, `sim-plant`, `handeyectl`) agree on lives here:
//! the iceoryx2 wire types ([`ipc`]), the validated configuration ([`config`]), the camera
//! geometry shared by the config validator and the simulator ([`geometry`]), and the pure
//! algorithms of the paper: the feature estimator ([`estimator`]), the three-regime velocity
//! generator with the PI law of eq. 6 ([`generator`]), the learned inverse visual mapping
//! ([`network`]), the controller that chains them ([`controller`]), the random exploration used to
//! collect training samples ([`exploration`]), the sample files ([`samples`]) and the offline
//! trainer ([`train`]). Nothing in here does I/O on the real-time path.

// Component-wise 3-vector arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod clock;
pub mod config;
pub mod controller;
pub mod estimator;
pub mod exploration;
pub mod generator;
pub mod geometry;
pub mod ipc;
pub mod latency;
pub mod lockstep;
pub mod mapping;
pub mod metrics;
pub mod network;
pub mod reclog;
pub mod request;
pub mod samples;
pub mod shutdown;
pub mod train;
pub mod vec3;

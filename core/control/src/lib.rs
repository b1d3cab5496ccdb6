//! handeye-control: the algorithms of the paper and its baselines, as pure code.
//!
//! The feature gate and estimator ([`estimator`]), the three-regime velocity generator with the
//! PI law of eq. 6 ([`generator`]), the learned inverse visual mapping ([`network`]), the
//! baselines behind the same [`mapping::InverseMapping`] trait ([`mapping`]), the controller
//! that chains them into one servo cycle ([`controller`]), the random exploration used to collect
//! training samples ([`exploration`]) and the camera geometry ([`geometry`]).
//!
//! Each algorithm owns its parameter type; `handeye-config` builds them from the config files.
//! This crate depends only on `handeye-contract`. Nothing in it does I/O on the real-time path.

// Component-wise 3-vector arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod controller;
pub mod estimator;
pub mod exploration;
pub mod generator;
pub mod geometry;
pub mod hand;
pub mod mapping;
pub mod network;

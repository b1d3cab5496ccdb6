//! The `features` stream (plant → daemon): one camera measurement of the object's image
//! features per frame, and its validity flag.

use iceoryx2::prelude::*;

/// Feature validity flag values ([`FeatureSample::valid`]).
pub mod validity {
    /// The feature could not be measured (object out of view, behind the camera, lost track).
    pub const INVALID: u32 = 0;
    /// The feature is a valid measurement.
    pub const VALID: u32 = 1;
}

/// One camera measurement of the object's image features, published by the plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::FeatureSample")]
pub struct FeatureSample {
    /// Frame counter, strictly increasing by one per captured frame, starting at 1.
    pub seq: u64,
    /// Exposure (capture) time, CLOCK_MONOTONIC, nanoseconds.
    pub capture_time_ns: u64,
    /// `[x, y, z]`: x, y = normalised image coordinates of the feature point (focal length 1);
    /// z = the stick's length in the image, in the same normalised units.
    pub feature: [f64; 3],
    /// [`validity::VALID`] or [`validity::INVALID`].
    pub valid: u32,
    /// Latency the bridge link added to this sample, ns (contract 9; a reserved 0 before): 0
    /// when the sample did not cross a `handeye-bridge` (a local plant writes 0). A receiving
    /// bridge sets it to the time from the sending bridge's take of the sample to its own
    /// local publication (mapped into one clock), adding to what an earlier hop wrote; it
    /// saturates at `u32::MAX` (4.29 s). The daemon records it in [`histogram::LINK`](crate::ipc::histogram::LINK); the
    /// capture time already includes it (the feature's age is the camera's latency plus this).
    pub link_latency_ns: u32,
}

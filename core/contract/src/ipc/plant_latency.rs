//! The `plant_latency` stream (plant → daemon): the end-to-end latency the plant measured over
//! one interval, as a serialized histogram.

use iceoryx2::prelude::*;

use super::BLOB_CAPACITY;

/// End-to-end latency measured by the plant over one interval: a serialized HdrHistogram.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::PlantLatency")]
pub struct PlantLatency {
    /// Report counter of this plant run, from 1.
    pub seq: u64,
    /// Start of the interval (CLOCK_MONOTONIC ns).
    pub start_time_ns: u64,
    /// End of the interval (CLOCK_MONOTONIC ns).
    pub end_time_ns: u64,
    /// Values recorded in the interval.
    pub count: u64,
    /// Bytes used in `data`.
    pub len: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// The interval's histogram of feature capture → command receipt, ns, in the HdrHistogram
    /// "V2 compressed" (deflate) encoding; only what was recorded in this interval.
    pub data: [u8; BLOB_CAPACITY],
}

impl Default for PlantLatency {
    fn default() -> Self {
        Self {
            seq: 0,
            start_time_ns: 0,
            end_time_ns: 0,
            count: 0,
            len: 0,
            reserved: 0,
            data: [0; BLOB_CAPACITY],
        }
    }
}

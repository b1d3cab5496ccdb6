//! The `report` service (client ⇄ daemon, request-response): the latency histograms, what a
//! report request asks for, its result codes, and the answer with the summaries over the
//! time since start and over the last interval, and a page of an HdrHistogram log.

use iceoryx2::prelude::*;

use super::CONTRACT_VERSION;

/// Capacity of the byte payloads of [`PlantLatency`](crate::ipc::PlantLatency) and [`ReportResponse`].
pub const BLOB_CAPACITY: usize = 16 * 1024;

/// Number of latency histograms in a report (indices: [`histogram`]).
pub const HISTOGRAMS: usize = 6;

/// Indices and names of the latency histograms in [`ReportScope::histograms`]. Every value is in
/// nanoseconds.
pub mod histogram {
    /// Wake-up latency: actual minus scheduled start of a timer-started servo cycle.
    pub const WAKEUP: usize = 0;
    /// Cycle compute time: newest feature read → command sent.
    pub const COMPUTE: usize = 1;
    /// Age of a feature (since its capture) in the cycle that first uses it.
    pub const FEATURE_AGE: usize = 2;
    /// Interval between the starts of two successive servo cycles.
    pub const PERIOD: usize = 3;
    /// End to end, recorded by the plant: feature capture → first command computed from that
    /// feature received at the plant.
    pub const END_TO_END: usize = 4;
    /// Latency the bridge link added to a feature ([`super::FeatureSample::link_latency_ns`](crate::ipc::FeatureSample::link_latency_ns)),
    /// recorded by the daemon in the cycle that first uses the feature, only for features that
    /// crossed a bridge (contract 9; empty with a local plant). Part of [`FEATURE_AGE`].
    pub const LINK: usize = 5;
    /// Names used by the CLI, JSON and the tags of the HdrHistogram interval log.
    pub const NAMES: [&str; super::HISTOGRAMS] =
        ["wakeup", "compute", "feature_age", "period", "e2e", "link"];
}

/// Kinds of [`ReportRequest`].
pub mod report_kind {
    /// Answer with the summaries only.
    pub const SUMMARY: u32 = 0;
    /// Clear the since-start and interval histograms, then answer with the (empty) summaries.
    pub const RESET: u32 = 1;
    /// Answer with the summaries and a chunk of an HdrHistogram interval log
    /// ([`super::ReportRequest::which`]).
    pub const HDR_LOG: u32 = 2;
}

/// Which log a [`report_kind::HDR_LOG`] request pages through.
pub mod report_log {
    /// Every retained interval, each histogram tagged with its name.
    pub const INTERVALS: u32 = 0;
    /// One interval per histogram covering the time since start (or reset).
    pub const TOTALS: u32 = 1;
}

/// Result codes of a [`ReportResponse`].
pub mod report_result {
    /// Done.
    pub const OK: u32 = 0;
    /// Unknown kind or log.
    pub const UNKNOWN_REQUEST: u32 = 1;
    /// The snapshot being paged through was replaced; start again at offset 0.
    pub const STALE_SNAPSHOT: u32 = 2;
    /// The offset lies beyond the snapshot's length.
    pub const BAD_OFFSET: u32 = 3;
}

/// A request for latency reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::ReportRequest")]
pub struct ReportRequest {
    /// A [`report_kind`] value.
    pub kind: u32,
    /// A [`report_log`] value (HDR_LOG only).
    pub which: u32,
    /// Snapshot id from the answer to offset 0; ignored at offset 0 (HDR_LOG only).
    pub snapshot: u64,
    /// Byte offset into the log (HDR_LOG only); 0 takes a new snapshot.
    pub offset: u64,
}

/// Percentiles of one latency histogram, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LatencySummary {
    /// Values recorded.
    pub count: u64,
    /// Smallest value (0 when empty).
    pub min_ns: u64,
    /// Largest value (0 when empty).
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
    /// 50th percentile.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p99_9_ns: u64,
    /// 99.99th percentile.
    pub p99_99_ns: u64,
}

/// The latency histograms over one span of time.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ReportScope {
    /// Start of the span (CLOCK_MONOTONIC ns; 0: nothing recorded yet).
    pub start_time_ns: u64,
    /// End of the span (CLOCK_MONOTONIC ns).
    pub end_time_ns: u64,
    /// Servo cycles run in the span.
    pub cycles: u64,
    /// Of those, cycles started by a new frame (frame trigger).
    pub frame_cycles: u64,
    /// Deadlines missed in the span (skip policy).
    pub deadline_misses: u64,
    /// Wake-ups more than one period late in the span, each skipping one or more deadlines
    /// (contract version 4): the count cyclictest's overrun statistics compare with.
    pub late_wakeups: u64,
    /// One summary per histogram, indexed by [`histogram`].
    pub histograms: [LatencySummary; HISTOGRAMS],
}

/// The daemon's answer to a [`ReportRequest`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::ReportResponse")]
pub struct ReportResponse {
    /// A [`report_result`] code.
    pub result: u32,
    /// [`CONTRACT_VERSION`].
    pub contract_version: u32,
    /// Since the daemon started, or since the last reset (complete intervals, plus the plant's
    /// end-to-end reports received so far).
    pub since_start: ReportScope,
    /// The last complete reporting interval.
    pub last_interval: ReportScope,
    /// Id of the log snapshot this chunk belongs to (HDR_LOG).
    pub snapshot: u64,
    /// Length of the whole log snapshot, bytes (HDR_LOG).
    pub total_len: u64,
    /// Offset of this chunk in the log (HDR_LOG).
    pub offset: u64,
    /// Bytes used in `chunk`.
    pub chunk_len: u64,
    /// Bytes `offset .. offset + chunk_len` of the log (text, ASCII).
    pub chunk: [u8; BLOB_CAPACITY],
}

impl Default for ReportResponse {
    fn default() -> Self {
        Self {
            result: report_result::OK,
            contract_version: CONTRACT_VERSION,
            since_start: ReportScope::default(),
            last_interval: ReportScope::default(),
            snapshot: 0,
            total_len: 0,
            offset: 0,
            chunk_len: 0,
            chunk: [0; BLOB_CAPACITY],
        }
    }
}

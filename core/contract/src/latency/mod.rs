//! Latency histograms: recorded in real-time loops without allocating, collected and reported
//! elsewhere.
//!
//! The servo loop (and the plant's loop) records into HdrHistograms created before the loop with
//! fixed bounds ([`new_histogram`]: 1 ns to [`HIGHEST_NS`], 3 significant digits, auto-resize
//! off), so recording is an index computation and an add: no allocation, no lock. Values above
//! the bound are clamped to it (`saturating_record`).
//!
//! Handing the numbers to a reporting thread never blocks the loop: a [`Rotor`] double-buffers
//! them. The loop records into its current set; at the end of an interval it swaps that set for
//! a spare one that the reporting thread handed back, and passes the full one on. Both
//! directions are bounded crossbeam channels used only with `try_send` / `try_recv`; two sets
//! circulate, so neither channel can fill. When no spare is back yet, the loop simply keeps
//! recording into the current set and tries again next cycle; the interval is then longer, and
//! its start and end times say so.
//!
//! The reporting side ([`Accumulator`]) keeps "since start" (or since the last reset) and "last
//! interval", adds the plant's end-to-end reports, summarises percentiles for the wire
//! ([`crate::ipc::ReportScope`]), and writes standard HdrHistogram interval logs (V2 compressed
//! histograms, one tag per histogram), which HdrHistogram's own tools read.
//!
//! Memory: one histogram is about 216 KiB (27 648 `u64` counts for 1 ns to 60 s at 3 digits), and
//! with locked memory every one of them is resident. So the reporting side keeps only the
//! since-start histograms and the one collecting the plant's reports; the last interval is kept
//! as its summary and its interval-log lines, both computed from the loop's full set before it
//! goes back as a spare. The loop's sets use 32-bit counts ([`LoopHist`], 108 KiB each): one
//! interval cannot fill them. The daemon holds 2 loop sets of 5 and 7 full histograms (6 since
//! start, 1 pending end-to-end), 2.6 MiB (`docs/performance.md`, Memory; contract 8's four loop
//! and six full histograms were 2.1 MiB).

//!
//! Modules: [`record`] is the real-time side (the loop's histogram sets and the [`Rotor`] that
//! hands them over; nothing in it allocates after construction), [`report`] the reporting side
//! (accumulation, percentile summaries, JSON, interval logs; allocates freely, never on a
//! real-time thread). This file holds the histogram types and helpers both sides share.

use crate::ipc::{LatencySummary, BLOB_CAPACITY};
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer};
use hdrhistogram::{Counter, Histogram};

pub mod record;
pub mod report;
pub use record::*;
pub use report::*;

/// Highest value a histogram tracks, ns (60 s). Larger values are recorded as this value.
pub const HIGHEST_NS: u64 = 60_000_000_000;
/// Significant decimal digits kept (relative error ≤ 0.1 %).
pub const SIGFIG: u8 = 3;
/// The histograms the servo loop records itself (all but end-to-end).
pub const LOOP_HISTOGRAMS: usize = 5;

/// The [`histogram`](crate::ipc::histogram) index of each of the loop's histograms, in
/// [`LoopSet::hist`] order: the wire's first four, then the bridge link's (contract 9; the
/// plant's end-to-end histogram, index 4 on the wire, is not the loop's).
pub const LOOP_WIRE: [usize; LOOP_HISTOGRAMS] = {
    use crate::ipc::histogram::*;
    [WAKEUP, COMPUTE, FEATURE_AGE, PERIOD, LINK]
};

/// The slot in [`LoopSet::hist`] of the histogram with wire index `which` (any but
/// [`END_TO_END`](crate::ipc::histogram::END_TO_END)).
#[inline]
pub const fn loop_slot(which: usize) -> usize {
    if which == crate::ipc::histogram::LINK {
        4
    } else {
        which
    }
}

/// A latency histogram, ns.
pub type Hist = Histogram<u64>;

/// A histogram of one interval of the servo loop: the same bounds as [`Hist`], 32-bit counts
/// (half the memory). One interval is about a second, so a bucket would need 4·10⁹ values in it
/// to saturate (five days at 10 kHz without a rotation); the reporting side adds it into 64-bit
/// [`Hist`]s.
pub type LoopHist = Histogram<u32>;

/// A histogram with the fixed bounds used everywhere; auto-resize is off, so recording never
/// allocates.
pub fn new_histogram() -> Hist {
    let mut h = Hist::new_with_bounds(1, HIGHEST_NS, SIGFIG).expect("valid fixed bounds");
    h.auto(false);
    h
}

/// A [`LoopHist`] with the fixed bounds of [`new_histogram`]; recording never allocates.
pub fn new_loop_histogram() -> LoopHist {
    let mut h = LoopHist::new_with_bounds(1, HIGHEST_NS, SIGFIG).expect("valid fixed bounds");
    h.auto(false);
    h
}

/// Adds a loop histogram into a 64-bit one (same bounds: each recorded bucket lands in the same
/// bucket).
pub fn add_loop(dst: &mut Hist, src: &LoopHist) {
    for v in src.iter_recorded() {
        dst.saturating_record_n(v.value_iterated_to(), u64::from(v.count_at_value()));
    }
}

/// Adds `src` into `dst`; values beyond `dst`'s range (a foreign encoder's wider bounds) are
/// clamped instead of refused.
pub fn add_saturating(dst: &mut Hist, src: &Hist) {
    if dst.add(src).is_err() {
        for v in src.iter_recorded() {
            dst.saturating_record_n(v.value_iterated_to(), v.count_at_value());
        }
    }
}

/// The percentiles of `h` for the wire.
pub fn summarize<C: Counter>(h: &Histogram<C>) -> LatencySummary {
    if h.is_empty() {
        return LatencySummary::default();
    }
    LatencySummary {
        count: h.len(),
        min_ns: h.min(),
        max_ns: h.max(),
        mean_ns: h.mean(),
        p50_ns: h.value_at_quantile(0.5),
        p90_ns: h.value_at_quantile(0.9),
        p99_ns: h.value_at_quantile(0.99),
        p99_9_ns: h.value_at_quantile(0.999),
        p99_99_ns: h.value_at_quantile(0.9999),
    }
}

/// Serializes `h` in the V2 compressed (deflate) encoding.
pub fn encode(h: &Hist) -> Vec<u8> {
    let mut out = Vec::new();
    V2DeflateSerializer::new()
        .serialize(h, &mut out)
        .expect("serializing into a Vec cannot fail");
    out
}

/// Errors decoding histograms, plant reports and interval logs; hdrhistogram's and base64's
/// own errors are kept as sources.
#[derive(Debug, thiserror::Error)]
pub enum HistogramError {
    /// The bytes are not a histogram in a standard HdrHistogram encoding.
    #[error("not an HdrHistogram encoding")]
    Decode(#[source] hdrhistogram::serialization::DeserializeError),
    /// A plant report states more bytes than its blob holds.
    #[error("length {len} exceeds {BLOB_CAPACITY}")]
    TooLong {
        /// The stated length.
        len: usize,
    },
    /// A line of an interval log does not parse.
    #[error("interval log: unparsable entry at byte {offset}")]
    LogEntry {
        /// Byte offset of the entry in the log.
        offset: usize,
    },
    /// An interval's histogram is not valid base64.
    #[error("interval log: base64")]
    Base64(#[source] base64::DecodeError),
}

/// Decodes a histogram in any standard HdrHistogram V2 encoding, plain or compressed: what the
/// Rust, C, Java and Python implementations write (cookies `0x1c849313` / `0x1c849314`).
pub fn decode(bytes: &[u8]) -> Result<Hist, HistogramError> {
    Deserializer::new()
        .deserialize::<u64, _>(&mut &bytes[..])
        .map_err(HistogramError::Decode)
}

#[cfg(test)]
mod tests;

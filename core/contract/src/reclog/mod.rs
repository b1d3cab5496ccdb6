//! The recording log: the compact, versioned binary file that `handeyectl record` writes and
//! `handeyectl log` and `sim-plant replay` read. It holds the wire payloads of the `features`,
//! `commands`, `status`, `ground_truth`, `lockstep_tick` and `hand_state` streams, each with the recorder's
//! receipt time, so that a session can be summarised, plotted and replayed into a fresh daemon.
//!
//! The format (specified in `docs/ipc.md`, "Recording log format"):
//! - a header: magic, format version ([`FORMAT_VERSION`]), the wire [`CONTRACT_VERSION`], the
//!   recording's start times, a table of record kinds with their payload sizes and type names,
//!   and the service prefix;
//! - then records, each `kind: u32 | crc32: u32 | recv_time_ns: u64 | payload`, where the payload
//!   is the wire struct's bytes exactly as laid out in `docs/ipc.md` §3, little-endian, and its
//!   length is fixed by the kind;
//! - last, on a clean stop, one [`kind::END`] record.
//!
//! The writer appends whole records only and flushes them in batches, so a recorder killed at
//! any moment leaves a file whose records all read back; at most one incomplete record at the
//! very end (a write cut short by SIGKILL) is reported as a torn tail ([`Ending::TornTail`]) and
//! skipped. Anything else wrong with a file is a [`LogError`] naming the file, the byte offset
//! and the reason.
//!
//! Not on the real-time path: the writer allocates and does file I/O, on its own thread
//! ([`spawn_writer`]) so that the thread receiving from iceoryx2 never waits on the disk.

use crate::ipc::{Command, FeatureSample, GroundTruth, HandState, Status, Tick, CONTRACT_VERSION};

/// Wire contract versions whose recorded payloads (`FeatureSample`, `Command`, `Status`,
/// `GroundTruth`, `Tick`) have this build's layouts, and which the reader therefore accepts:
/// version 4 changed only the latency reports, which are not recorded; version 5 appended fields
/// to `Status`, so a recording of 3 or 4 holds shorter `Status` payloads ([`STATUS_V4_SIZE`]
/// bytes), read with the new fields zero; version 6 appended the hand-state fields, so a
/// recording of 5 holds [`STATUS_V5_SIZE`]-byte `Status` payloads, read the same way (its
/// `reserved5`, now `hand_source`, was 0: dead reckoning, which it was). The `hand_state`
/// stream is recorded since format kind 7 ([`kind::HAND_STATE`], additive: a recording without
/// it reads as before, and a reader that does not know the kind skips its records). Version 7
/// appended the adaptive mapping's fields, a request kind and the iceoryx2 file counts, so a recording of 6 holds
/// [`STATUS_V6_SIZE`]-byte `Status` payloads. Version 8 changed no layout: it named
/// `Command`'s last (reserved, 0) `u32` `hand_seq`, so a recording of 7 reads with `hand_seq` 0
/// ("no hand state read"), and a replay of it falls back to matching hand states by time.
/// Version 9 changed no recorded layout either: it named `FeatureSample`'s last (reserved, 0)
/// `u32` `link_latency_ns`, so a recording of 8 reads with it 0 ("not bridged"), which it was;
/// its other change, a sixth histogram in the latency reports, is not recorded. Version 10
/// changed no layout: it named `Status`'s `reserved7` (0) `loop_speedup_milli`, so a recording
/// of 9 reads with it 0 ("not reported"). Version 11 appended the arm's lag and the ring
/// guard's cap to `Status`, so a recording of 7 to 10 holds [`STATUS_V10_SIZE`]-byte `Status`
/// payloads, read with those fields 0 ("none measured", "no cap").
pub const READABLE_CONTRACTS: &[u32] = &[3, 4, 5, 6, 7, 8, 9, 10, 11];

/// Size of a `Status` of contracts 3 and 4: the prefix before the fields contract 5 appended.
pub const STATUS_V4_SIZE: usize = std::mem::offset_of!(Status, frame_interval_us);

/// Size of a `Status` of contract 5: the prefix before the fields contract 6 appended.
pub const STATUS_V5_SIZE: usize = std::mem::offset_of!(Status, hand_state_age_us);

/// Size of a `Status` of contract 6: the prefix before the fields contract 7 appended.
pub const STATUS_V6_SIZE: usize = std::mem::offset_of!(Status, adapt_correction);

/// Size of a `Status` of contracts 7 to 10: the prefix before the fields contract 11 appended.
pub const STATUS_V10_SIZE: usize = std::mem::offset_of!(Status, arm_lag_us);

/// The `Status` payload size a recording of `contract` holds.
pub fn status_size(contract: u32) -> usize {
    match contract {
        ..=4 => STATUS_V4_SIZE,
        5 => STATUS_V5_SIZE,
        6 => STATUS_V6_SIZE,
        7..=10 => STATUS_V10_SIZE,
        _ => std::mem::size_of::<Status>(),
    }
}
use crossbeam_channel::{bounded, RecvTimeoutError, Sender, TrySendError};
use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::mem::{offset_of, size_of};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[cfg(not(target_endian = "little"))]
compile_error!(
    "the recording log is written from the in-memory wire layout: little-endian hosts only"
);

/// The eight bytes every recording starts with: `\x89 H E L \r \n \x1a \n` (a non-ASCII first
/// byte, then line endings and a DOS end-of-file that reveal text-mode mangling).
pub const MAGIC: [u8; 8] = [0x89, b'H', b'E', b'L', b'\r', b'\n', 0x1a, b'\n'];

/// Version of the file format (header and record framing). The payload layouts are versioned
/// separately by the [`CONTRACT_VERSION`] stored in the header.
pub const FORMAT_VERSION: u32 = 1;

/// Size of the fixed part of the header, bytes.
pub const HEADER_FIXED: usize = 48;
/// Size of one entry of the kind table, bytes.
pub const KIND_ENTRY: usize = 48;
/// Bytes of a kind's type name in the kind table (NUL-padded).
pub const TYPE_NAME_LEN: usize = 40;
/// Size of the framing before each record's payload (kind, crc32, receipt time), bytes.
pub const RECORD_HEADER: usize = 16;
/// Most kinds a header may declare.
pub const MAX_KINDS: usize = 64;
/// Longest service prefix a header may hold, bytes.
pub const MAX_PREFIX: usize = 4096;

/// Record kinds.
pub mod kind {
    /// A [`crate::ipc::FeatureSample`] from `features`.
    pub const FEATURES: u32 = 1;
    /// A [`crate::ipc::Command`] from `commands`.
    pub const COMMAND: u32 = 2;
    /// A [`crate::ipc::Status`] from `status`.
    pub const STATUS: u32 = 3;
    /// A [`crate::ipc::GroundTruth`] from `ground_truth`.
    pub const GROUND_TRUTH: u32 = 4;
    /// A [`crate::ipc::Tick`] from `lockstep_tick`.
    pub const TICK: u32 = 5;
    /// The [`super::EndMark`] written last by a recorder that stopped cleanly.
    pub const END: u32 = 6;
    /// A [`crate::ipc::HandState`] from `hand_state` (contract 6; recorded since session 7:
    /// older recordings have none).
    pub const HAND_STATE: u32 = 7;

    /// Short name used in summaries and JSON.
    pub fn name(k: u32) -> &'static str {
        match k {
            FEATURES => "features",
            COMMAND => "commands",
            STATUS => "status",
            GROUND_TRUTH => "ground_truth",
            TICK => "lockstep_tick",
            END => "end",
            HAND_STATE => "hand_state",
            _ => "unknown",
        }
    }
}

/// The payload of the [`kind::END`] record: how the recording ended.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub struct EndMark {
    /// CLOCK_MONOTONIC ns when the recorder stopped.
    pub end_time_ns: u64,
    /// Records written before this one.
    pub records: u64,
    /// Samples the recorder received but could not write (its queue to the writer was full).
    pub dropped: u64,
    /// Zero; reserved.
    pub reserved: u64,
}

/// One recorded sample.
#[derive(Debug, Clone, Copy, PartialEq)]
// Status (408 bytes) is the large variant; records pass by value through the writer's bounded
// channel, and boxing it would allocate per status record.
#[allow(clippy::large_enum_variant)]
pub enum Item {
    /// From `features`.
    Features(FeatureSample),
    /// From `commands`.
    Command(Command),
    /// From `status`.
    Status(Status),
    /// From `ground_truth`.
    GroundTruth(GroundTruth),
    /// From `lockstep_tick`.
    Tick(Tick),
    /// From `hand_state`.
    HandState(HandState),
    /// The end mark.
    End(EndMark),
}

/// A record: a sample and when the recorder received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// CLOCK_MONOTONIC ns at receipt by the recorder.
    pub recv_time_ns: u64,
    /// The sample.
    pub item: Item,
}

/// A field that is stored little-endian at its wire offset.
trait Le: Sized {
    fn put(&self, b: &mut [u8]);
    fn get(b: &[u8]) -> Self;
}

macro_rules! le_int {
    ($t:ty) => {
        impl Le for $t {
            fn put(&self, b: &mut [u8]) {
                b[..size_of::<$t>()].copy_from_slice(&self.to_le_bytes());
            }
            fn get(b: &[u8]) -> Self {
                let mut a = [0u8; size_of::<$t>()];
                a.copy_from_slice(&b[..size_of::<$t>()]);
                <$t>::from_le_bytes(a)
            }
        }
    };
}
le_int!(u32);
le_int!(i32);
le_int!(u64);

impl Le for f64 {
    fn put(&self, b: &mut [u8]) {
        self.to_bits().put(b)
    }
    fn get(b: &[u8]) -> Self {
        f64::from_bits(u64::get(b))
    }
}

impl Le for [u64; 5] {
    fn put(&self, b: &mut [u8]) {
        for (i, v) in self.iter().enumerate() {
            v.put(&mut b[8 * i..]);
        }
    }
    fn get(b: &[u8]) -> Self {
        std::array::from_fn(|i| u64::get(&b[8 * i..]))
    }
}

impl Le for [f64; 9] {
    fn put(&self, b: &mut [u8]) {
        for (i, v) in self.iter().enumerate() {
            v.put(&mut b[8 * i..]);
        }
    }
    fn get(b: &[u8]) -> Self {
        std::array::from_fn(|i| f64::get(&b[8 * i..]))
    }
}

impl Le for [f64; 3] {
    fn put(&self, b: &mut [u8]) {
        for (i, v) in self.iter().enumerate() {
            v.put(&mut b[8 * i..]);
        }
    }
    fn get(b: &[u8]) -> Self {
        [f64::get(b), f64::get(&b[8..]), f64::get(&b[16..])]
    }
}

/// Implements [`Le`] for a wire struct from one list of its fields: each is written and read at
/// its wire offset (`offset_of!`), padding stays zero. Every field must be listed (the struct
/// literal of `get` does not compile otherwise), so a new wire field cannot be forgotten, and
/// the one list serves both directions.
macro_rules! le_struct {
    ($t:ident { $($f:ident),+ $(,)? }) => {
        impl Le for $t {
            fn put(&self, b: &mut [u8]) {
                $( Le::put(&self.$f, &mut b[offset_of!($t, $f)..]); )+
            }
            fn get(b: &[u8]) -> Self {
                $t { $( $f: Le::get(&b[offset_of!($t, $f)..]), )+ }
            }
        }
    };
}

le_struct!(FeatureSample {
    seq,
    capture_time_ns,
    feature,
    valid,
    link_latency_ns
});
le_struct!(Command {
    seq,
    feature_seq,
    feature_capture_time_ns,
    send_time_ns,
    accel,
    mode,
    regime,
    input_seq,
    target,
    target_set,
    hand_seq,
});
le_struct!(Status {
    contract_version,
    mode,
    rest_reason,
    target_set,
    target,
    feature,
    error,
    regime,
    plant_connected,
    feature_age_us,
    cycles,
    deadline_misses,
    rejected_features,
    faults,
    last_accel,
    hand_vel_estimate,
    collected,
    collect_target,
    time_ns,
    rt_flags,
    rt_priority,
    rt_cpu,
    trigger,
    dropped,
    frame_interval_us,
    camera_latency_us,
    freshness_limit_us,
    prediction_sigma,
    feature_noise,
    rejected_by_reason,
    bridging,
    hand_source,
    unit_scale,
    hand_state_age_us,
    hand_states,
    hand_rejected_by_reason,
    dr_drift,
    feature_drift,
    drift_flags,
    extrapolating,
    adapt_correction,
    adapt_gain,
    adapt_updates,
    adapt_refused,
    weights_fingerprint,
    adapt_state,
    loop_speedup_milli,
    iox_files,
    iox_bytes,
    iox_segments,
    iox_segment_bytes,
    iox_leftovers_removed,
    iox_dead_nodes_removed,
    arm_lag_us,
    arm_lag_model,
    ring_cap_milli,
    reserved8,
});
le_struct!(GroundTruth {
    step,
    time_ns,
    hand_pos,
    hand_vel,
    object_pos,
    last_command_seq,
    resting,
    reserved,
});
le_struct!(Tick { step, time_ns });
le_struct!(HandState {
    seq,
    vel_time_ns,
    pos_time_ns,
    vel,
    pos,
    valid,
    reserved,
});
le_struct!(EndMark {
    end_time_ns,
    records,
    dropped,
    reserved
});

/// A known record kind: its number, payload size (= the wire struct's size) and type name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KindInfo {
    /// A [`kind`] value.
    pub kind: u32,
    /// Payload bytes.
    pub size: u32,
    /// Type name (the iceoryx2 `type_name` for wire payloads).
    pub type_name: String,
}

/// The kinds this build writes and reads.
pub fn known_kinds() -> Vec<KindInfo> {
    let k = |kind, size: usize, name: &str| KindInfo {
        kind,
        size: size as u32,
        type_name: name.into(),
    };
    vec![
        k(
            kind::FEATURES,
            size_of::<FeatureSample>(),
            "handeye::FeatureSample",
        ),
        k(kind::COMMAND, size_of::<Command>(), "handeye::Command"),
        k(kind::STATUS, size_of::<Status>(), "handeye::Status"),
        k(
            kind::GROUND_TRUTH,
            size_of::<GroundTruth>(),
            "handeye::GroundTruth",
        ),
        k(kind::TICK, size_of::<Tick>(), "handeye::Tick"),
        k(kind::END, size_of::<EndMark>(), "handeye::reclog::End"),
        k(
            kind::HAND_STATE,
            size_of::<HandState>(),
            "handeye::HandState",
        ),
    ]
}

fn payload_size(k: u32) -> Option<usize> {
    Some(match k {
        kind::FEATURES => size_of::<FeatureSample>(),
        kind::COMMAND => size_of::<Command>(),
        kind::STATUS => size_of::<Status>(),
        kind::GROUND_TRUTH => size_of::<GroundTruth>(),
        kind::TICK => size_of::<Tick>(),
        kind::END => size_of::<EndMark>(),
        kind::HAND_STATE => size_of::<HandState>(),
        _ => return None,
    })
}

impl Item {
    /// The record kind.
    pub fn kind(&self) -> u32 {
        match self {
            Item::Features(_) => kind::FEATURES,
            Item::Command(_) => kind::COMMAND,
            Item::Status(_) => kind::STATUS,
            Item::GroundTruth(_) => kind::GROUND_TRUTH,
            Item::Tick(_) => kind::TICK,
            Item::HandState(_) => kind::HAND_STATE,
            Item::End(_) => kind::END,
        }
    }

    /// Appends the payload bytes (the wire layout, little-endian, padding zero).
    fn encode(&self, out: &mut Vec<u8>) {
        let start = out.len();
        let size = payload_size(self.kind()).expect("known kind");
        out.resize(start + size, 0);
        let b = &mut out[start..];
        match self {
            Item::Features(v) => v.put(b),
            Item::Command(v) => v.put(b),
            Item::Status(v) => v.put(b),
            Item::GroundTruth(v) => v.put(b),
            Item::Tick(v) => v.put(b),
            Item::HandState(v) => v.put(b),
            Item::End(v) => v.put(b),
        }
    }

    /// Decodes a payload of kind `k`; `b` holds exactly its bytes.
    fn decode(k: u32, b: &[u8]) -> Option<Self> {
        Some(match k {
            kind::FEATURES => Item::Features(Le::get(b)),
            kind::COMMAND => Item::Command(Le::get(b)),
            kind::STATUS => {
                // An older, shorter Status: the appended fields read as zero.
                let mut full = [0u8; size_of::<Status>()];
                let n = b.len().min(full.len());
                full[..n].copy_from_slice(&b[..n]);
                Item::Status(Le::get(&full))
            }
            kind::GROUND_TRUTH => Item::GroundTruth(Le::get(b)),
            kind::TICK => Item::Tick(Le::get(b)),
            kind::HAND_STATE => Item::HandState(Le::get(b)),
            kind::END => Item::End(Le::get(b)),
            _ => return None,
        })
    }
}

/// CRC-32 (IEEE 802.3, as zlib's `crc32`) continued from `crc` (start with 0), computed by
/// `crc32fast` (table-driven or SIMD, whichever the CPU has; the same values).
pub fn crc32(crc: u32, bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new_with_initial(crc);
    h.update(bytes);
    h.finalize()
}

/// The checksum of a record: CRC-32 over its kind (4 bytes), receipt time (8 bytes) and
/// payload, in that order (the framing without the checksum field itself).
fn record_crc(frame: &[u8]) -> u32 {
    let c = crc32(0, &frame[0..4]);
    crc32(c, &frame[8..])
}

/// Errors reading or writing a recording. Every message names the file; those about the
/// content also give the byte offset where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, created, read or written.
    #[error("{file}: cannot {what}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with [`MAGIC`].
    #[error(
        "{file}: offset 0: not a handeye recording (bad magic; expected a file written by \
         `handeyectl record`)"
    )]
    NotARecording {
        /// The file.
        file: PathBuf,
    },
    /// The header's format version is not [`FORMAT_VERSION`].
    #[error(
        "{file}: offset 8: recording format version {found} is not supported (this build reads \
         version {FORMAT_VERSION})"
    )]
    UnsupportedFormat {
        /// The file.
        file: PathBuf,
        /// Version found.
        found: u32,
    },
    /// The recording was made under another wire contract, whose layouts this build cannot
    /// decode.
    #[error(
        "{file}: offset 12: recorded under wire contract version {found}; this build uses \
         version {expected} and cannot decode its records"
    )]
    ContractMismatch {
        /// The file.
        file: PathBuf,
        /// Version found.
        found: u32,
        /// This build's [`CONTRACT_VERSION`].
        expected: u32,
    },
    /// The file ends inside its header.
    #[error("{file}: offset {offset}: truncated: {reason}")]
    Truncated {
        /// The file.
        file: PathBuf,
        /// Where the data ends.
        offset: u64,
        /// What is missing.
        reason: String,
    },
    /// The header or a record is malformed (bad checksum, unknown kind, inconsistent sizes).
    #[error("{file}: offset {offset}: corrupt: {reason}")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// Offset of the header field or record.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
}

/// The header of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// [`FORMAT_VERSION`] of the file.
    pub format_version: u32,
    /// Wire [`CONTRACT_VERSION`] of the payloads.
    pub contract_version: u32,
    /// CLOCK_MONOTONIC ns when the recording started (same time line as every payload).
    pub start_time_ns: u64,
    /// CLOCK_REALTIME ns (Unix time) when the recording started, for humans.
    pub start_unix_ns: u64,
    /// The service prefix recorded.
    pub service_prefix: String,
    /// The record kinds declared by the writer.
    pub kinds: Vec<KindInfo>,
}

impl Header {
    /// A header for a recording by this build, starting now.
    pub fn new(service_prefix: &str, start_time_ns: u64) -> Self {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        Self {
            format_version: FORMAT_VERSION,
            contract_version: CONTRACT_VERSION,
            start_time_ns,
            start_unix_ns: unix,
            service_prefix: service_prefix.into(),
            kinds: known_kinds(),
        }
    }

    /// Length of the encoded header, bytes (a multiple of 8).
    pub fn len(&self) -> usize {
        HEADER_FIXED + KIND_ENTRY * self.kinds.len() + self.service_prefix.len().next_multiple_of(8)
    }

    /// Always false (a header is never empty); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        false
    }

    fn encode(&self) -> Vec<u8> {
        let mut b = vec![0u8; self.len()];
        b[0..8].copy_from_slice(&MAGIC);
        self.format_version.put(&mut b[8..]);
        self.contract_version.put(&mut b[12..]);
        (self.len() as u32).put(&mut b[16..]);
        (self.kinds.len() as u32).put(&mut b[20..]);
        self.start_time_ns.put(&mut b[24..]);
        self.start_unix_ns.put(&mut b[32..]);
        (self.service_prefix.len() as u32).put(&mut b[40..]);
        for (i, k) in self.kinds.iter().enumerate() {
            let e = &mut b[HEADER_FIXED + KIND_ENTRY * i..];
            k.kind.put(e);
            k.size.put(&mut e[4..]);
            let name = k.type_name.as_bytes();
            let n = name.len().min(TYPE_NAME_LEN - 1);
            e[8..8 + n].copy_from_slice(&name[..n]);
        }
        let p = HEADER_FIXED + KIND_ENTRY * self.kinds.len();
        b[p..p + self.service_prefix.len()].copy_from_slice(self.service_prefix.as_bytes());
        b
    }
}

mod reader;
mod writer;
pub use reader::{read_all, Ending, LogReader, Recording};
pub use writer::{spawn_writer, LogWriter, RecordSender, WriterStats};

#[cfg(test)]
mod tests;

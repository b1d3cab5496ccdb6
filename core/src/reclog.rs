//! The recording log: the compact, versioned binary file that `handeyectl record` writes and
//! `handeyectl log` and `sim-plant replay` read. It holds the wire payloads of the `features`,
//! `commands`, `status`, `ground_truth` and `lockstep_tick` streams, each with the recorder's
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

use crate::ipc::{Command, FeatureSample, GroundTruth, Status, Tick, CONTRACT_VERSION};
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

    /// Short name used in summaries and JSON.
    pub fn name(k: u32) -> &'static str {
        match k {
            FEATURES => "features",
            COMMAND => "commands",
            STATUS => "status",
            GROUND_TRUTH => "ground_truth",
            TICK => "lockstep_tick",
            END => "end",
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

/// Writes the listed fields of `$v` (of type `$t`) at their wire offsets into `$b`.
macro_rules! put_fields {
    ($b:expr, $t:ty, $v:expr, $($f:ident),+ $(,)?) => {
        {
            $( Le::put(&$v.$f, &mut $b[offset_of!($t, $f)..]); )+
        }
    };
}

/// Builds a `$t` from its fields read at their wire offsets in `$b`. Every field must be
/// listed (the struct literal does not compile otherwise), so a new wire field cannot be
/// forgotten here.
macro_rules! get_fields {
    ($b:expr, $t:ident, $($f:ident),+ $(,)?) => {
        $t { $( $f: Le::get(&$b[offset_of!($t, $f)..]), )+ }
    };
}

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
            Item::Features(v) => put_fields!(
                b,
                FeatureSample,
                v,
                seq,
                capture_time_ns,
                feature,
                valid,
                reserved
            ),
            Item::Command(v) => put_fields!(
                b,
                Command,
                v,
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
                reserved
            ),
            Item::Status(v) => put_fields!(
                b,
                Status,
                v,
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
                dropped
            ),
            Item::GroundTruth(v) => put_fields!(
                b,
                GroundTruth,
                v,
                step,
                time_ns,
                hand_pos,
                hand_vel,
                object_pos,
                last_command_seq,
                resting,
                reserved
            ),
            Item::Tick(v) => put_fields!(b, Tick, v, step, time_ns),
            Item::End(v) => put_fields!(b, EndMark, v, end_time_ns, records, dropped, reserved),
        }
    }

    /// Decodes a payload of kind `k`; `b` holds exactly its bytes.
    fn decode(k: u32, b: &[u8]) -> Option<Self> {
        Some(match k {
            kind::FEATURES => Item::Features(get_fields!(
                b,
                FeatureSample,
                seq,
                capture_time_ns,
                feature,
                valid,
                reserved
            )),
            kind::COMMAND => Item::Command(get_fields!(
                b,
                Command,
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
                reserved
            )),
            kind::STATUS => Item::Status(get_fields!(
                b,
                Status,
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
                dropped
            )),
            kind::GROUND_TRUTH => Item::GroundTruth(get_fields!(
                b,
                GroundTruth,
                step,
                time_ns,
                hand_pos,
                hand_vel,
                object_pos,
                last_command_seq,
                resting,
                reserved
            )),
            kind::TICK => Item::Tick(get_fields!(b, Tick, step, time_ns)),
            kind::END => Item::End(get_fields!(
                b,
                EndMark,
                end_time_ns,
                records,
                dropped,
                reserved
            )),
            _ => return None,
        })
    }
}

const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-32 (IEEE 802.3, as zlib's `crc32`) continued from `crc` (start with 0).
pub fn crc32(crc: u32, bytes: &[u8]) -> u32 {
    let mut c = !crc;
    for &b in bytes {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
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

/// Writes a recording. Records are encoded into a buffer by [`LogWriter::push`] and written,
/// whole, by [`LogWriter::flush`]; the file therefore only ever grows by whole records.
pub struct LogWriter {
    file: File,
    path: PathBuf,
    buf: Vec<u8>,
    records: u64,
    bytes: u64,
}

impl LogWriter {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path, header: &Header) -> Result<Self, LogError> {
        let io = |what| {
            let file = path.to_path_buf();
            move |source| LogError::Io { file, what, source }
        };
        let mut file = File::create(path).map_err(io("create the recording"))?;
        let h = header.encode();
        file.write_all(&h).map_err(io("write the header"))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(1 << 16),
            records: 0,
            bytes: h.len() as u64,
        })
    }

    /// Appends one record to the buffer (nothing reaches the file before [`Self::flush`]).
    pub fn push(&mut self, rec: &Record) {
        let start = self.buf.len();
        self.buf.extend_from_slice(&rec.item.kind().to_le_bytes());
        self.buf.extend_from_slice(&[0; 4]);
        self.buf.extend_from_slice(&rec.recv_time_ns.to_le_bytes());
        rec.item.encode(&mut self.buf);
        let crc = record_crc(&self.buf[start..]);
        self.buf[start + 4..start + 8].copy_from_slice(&crc.to_le_bytes());
        self.records += 1;
    }

    /// Bytes buffered but not yet written.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Records pushed so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Writes the buffered records to the file (one `write_all` of whole records).
    pub fn flush(&mut self) -> Result<(), LogError> {
        if self.buf.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(&self.buf)
            .map_err(|source| LogError::Io {
                file: self.path.clone(),
                what: "write records",
                source,
            })?;
        self.bytes += self.buf.len() as u64;
        self.buf.clear();
        Ok(())
    }

    /// Writes the end mark, flushes and syncs the file to disk. Returns the end mark and the
    /// file's length.
    pub fn finish(mut self, end_time_ns: u64, dropped: u64) -> Result<(EndMark, u64), LogError> {
        let end = EndMark {
            end_time_ns,
            records: self.records,
            dropped,
            reserved: 0,
        };
        self.push(&Record {
            recv_time_ns: end_time_ns,
            item: Item::End(end),
        });
        self.flush()?;
        self.file.sync_all().map_err(|source| LogError::Io {
            file: self.path.clone(),
            what: "sync the recording to disk",
            source,
        })?;
        Ok((end, self.bytes))
    }
}

/// What the background writer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterStats {
    /// Records written, the end mark not counted.
    pub records: u64,
    /// Records dropped because the queue was full.
    pub dropped: u64,
    /// File length, bytes.
    pub bytes: u64,
    /// True when the end mark was written (a [`RecordSender::finish`]).
    pub clean: bool,
}

// Records travel by value: boxing them would allocate once per sample.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Record(Record),
    Finish(u64),
}

/// The receiving side's handle on a background writer thread ([`spawn_writer`]).
pub struct RecordSender {
    tx: Option<Sender<Msg>>,
    dropped: u64,
    handle: Option<std::thread::JoinHandle<Result<WriterStats, LogError>>>,
}

/// Starts a thread that writes records handed to it through a bounded channel of `capacity`
/// records, flushing every `flush_every` (and whenever 1 MiB is pending). The caller never
/// blocks: a record offered to a full channel is dropped and counted.
pub fn spawn_writer(
    mut writer: LogWriter,
    capacity: usize,
    flush_every: Duration,
) -> std::io::Result<RecordSender> {
    let (tx, rx) = bounded::<Msg>(capacity);
    let handle = std::thread::Builder::new()
        .name("reclog-writer".into())
        .spawn(move || -> Result<WriterStats, LogError> {
            let mut next_flush = Instant::now() + flush_every;
            loop {
                let msg = rx.recv_deadline(next_flush);
                match msg {
                    Ok(Msg::Record(r)) => {
                        writer.push(&r);
                        if writer.pending() >= 1 << 20 {
                            writer.flush()?;
                        }
                    }
                    Ok(Msg::Finish(dropped)) => {
                        let records = writer.records();
                        let end_ns = crate::clock::monotonic_ns();
                        let (_, bytes) = writer.finish(end_ns, dropped)?;
                        return Ok(WriterStats {
                            records,
                            dropped,
                            bytes,
                            clean: true,
                        });
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => {
                        writer.flush()?;
                        return Ok(WriterStats {
                            records: writer.records(),
                            dropped: 0,
                            bytes: writer.bytes,
                            clean: false,
                        });
                    }
                }
                let now = Instant::now();
                if now >= next_flush {
                    writer.flush()?;
                    next_flush = now + flush_every;
                }
            }
        })?;
    Ok(RecordSender {
        tx: Some(tx),
        dropped: 0,
        handle: Some(handle),
    })
}

impl RecordSender {
    /// Hands a record to the writer without waiting. Returns false when the writer has
    /// stopped (a write failed: [`Self::finish`] returns the error); a full queue drops the
    /// record, counts it and returns true.
    pub fn offer(&mut self, rec: Record) -> bool {
        let Some(tx) = &self.tx else { return false };
        match tx.try_send(Msg::Record(rec)) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Waits for the writer to write everything queued and the end mark, flush and sync.
    pub fn finish(mut self) -> Result<WriterStats, LogError> {
        if let Some(tx) = self.tx.take() {
            // Blocking: the writer is draining the queue, so there is room soon.
            let _ = tx.send(Msg::Finish(self.dropped));
        }
        let h = self.handle.take().expect("joined once");
        match h.join() {
            Ok(r) => r.map(|mut s| {
                s.dropped = self.dropped;
                s
            }),
            Err(_) => panic!("the recording writer thread panicked"),
        }
    }
}

impl Drop for RecordSender {
    fn drop(&mut self) {
        // Without finish(): let the writer flush what it has and stop, without an end mark.
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// How a recording ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Not known yet (the reader has not reached the end).
    Unread,
    /// The end mark is the last record: the recorder stopped cleanly.
    Clean(EndMark),
    /// The file ends after a whole record but without the end mark (recorder killed, or
    /// still running).
    NoEndMark,
    /// The file ends inside a record: `bytes` bytes from `offset` were skipped.
    TornTail {
        /// Offset of the incomplete record.
        offset: u64,
        /// Its bytes present in the file.
        bytes: u64,
    },
}

impl Ending {
    /// True for [`Ending::Clean`].
    pub fn is_clean(&self) -> bool {
        matches!(self, Ending::Clean(_))
    }

    /// A one-line description.
    pub fn describe(&self) -> String {
        match self {
            Ending::Unread => "not read to the end".into(),
            Ending::Clean(e) => format!(
                "cleanly (end record: {} records, {} dropped by the recorder)",
                e.records, e.dropped
            ),
            Ending::NoEndMark => {
                "without an end record (the recorder was killed or is still running)".into()
            }
            Ending::TornTail { offset, bytes } => format!(
                "with a torn record at offset {offset} ({bytes} bytes skipped; the recorder was killed while writing)"
            ),
        }
    }
}

/// Reads a recording record by record.
pub struct LogReader {
    input: BufReader<File>,
    path: PathBuf,
    header: Header,
    sizes: Vec<(u32, usize)>,
    offset: u64,
    ending: Ending,
    buf: Vec<u8>,
}

/// Reads into `buf` until it is full or the input ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl LogReader {
    /// Opens `path` and reads and checks its header.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let file = File::open(path).map_err(|source| LogError::Io {
            file: path.to_path_buf(),
            what: "open the recording",
            source,
        })?;
        let mut input = BufReader::with_capacity(1 << 16, file);
        let p = || path.to_path_buf();
        let io = |source| LogError::Io {
            file: path.to_path_buf(),
            what: "read the recording",
            source,
        };
        let mut fixed = [0u8; HEADER_FIXED];
        let n = read_full(&mut input, &mut fixed).map_err(io)?;
        if n >= 8 && fixed[0..8] != MAGIC || n < 8 && fixed[..n] != MAGIC[..n] {
            return Err(LogError::NotARecording { file: p() });
        }
        if n < HEADER_FIXED {
            return Err(LogError::Truncated {
                file: p(),
                offset: n as u64,
                reason: format!(
                    "the file ends inside the header ({n} of {HEADER_FIXED} bytes of its fixed part)"
                ),
            });
        }
        let format_version = u32::get(&fixed[8..]);
        if format_version != FORMAT_VERSION {
            return Err(LogError::UnsupportedFormat {
                file: p(),
                found: format_version,
            });
        }
        let contract_version = u32::get(&fixed[12..]);
        if contract_version != CONTRACT_VERSION {
            return Err(LogError::ContractMismatch {
                file: p(),
                found: contract_version,
                expected: CONTRACT_VERSION,
            });
        }
        let header_len = u32::get(&fixed[16..]) as usize;
        let kind_count = u32::get(&fixed[20..]) as usize;
        let prefix_len = u32::get(&fixed[40..]) as usize;
        let corrupt = |offset: u64, reason: String| LogError::Corrupt {
            file: p(),
            offset,
            reason,
        };
        if kind_count > MAX_KINDS {
            return Err(corrupt(
                20,
                format!("{kind_count} record kinds declared (at most {MAX_KINDS})"),
            ));
        }
        if prefix_len > MAX_PREFIX {
            return Err(corrupt(
                40,
                format!("service prefix of {prefix_len} bytes (at most {MAX_PREFIX})"),
            ));
        }
        let expect = HEADER_FIXED + KIND_ENTRY * kind_count + prefix_len.next_multiple_of(8);
        if header_len != expect {
            return Err(corrupt(
                16,
                format!(
                    "header length {header_len} does not match its {kind_count} kinds and \
                     {prefix_len}-byte prefix ({expect} expected)"
                ),
            ));
        }
        let mut rest = vec![0u8; header_len - HEADER_FIXED];
        let m = read_full(&mut input, &mut rest).map_err(io)?;
        if m < rest.len() {
            return Err(LogError::Truncated {
                file: p(),
                offset: (HEADER_FIXED + m) as u64,
                reason: format!(
                    "the file ends inside the header ({} of {header_len} bytes)",
                    HEADER_FIXED + m
                ),
            });
        }
        let mut kinds = Vec::with_capacity(kind_count);
        let mut sizes = Vec::with_capacity(kind_count);
        for i in 0..kind_count {
            let e = &rest[KIND_ENTRY * i..KIND_ENTRY * (i + 1)];
            let off = (HEADER_FIXED + KIND_ENTRY * i) as u64;
            let k = u32::get(e);
            let size = u32::get(&e[4..]);
            let name_bytes = &e[8..8 + TYPE_NAME_LEN];
            // The writer stores at most TYPE_NAME_LEN - 1 bytes of UTF-8 and a NUL after them.
            let Some(name_end) = name_bytes.iter().position(|&c| c == 0) else {
                return Err(corrupt(
                    off,
                    format!("record kind {k}: the type name has no terminating NUL"),
                ));
            };
            let Ok(type_name) = std::str::from_utf8(&name_bytes[..name_end]).map(str::to_owned)
            else {
                return Err(corrupt(
                    off,
                    format!("record kind {k}: the type name is not UTF-8"),
                ));
            };
            if let Some(ours) = known_kinds().into_iter().find(|x| x.kind == k) {
                if ours.type_name != type_name {
                    return Err(corrupt(
                        off,
                        format!(
                            "record kind {k} declared as {type_name:?}; this build's kind {k} is \
                             {:?}",
                            ours.type_name
                        ),
                    ));
                }
            }
            if let Some(ours) = payload_size(k) {
                if size as usize != ours {
                    return Err(corrupt(
                        off,
                        format!(
                            "record kind {k} ({type_name}) declared with {size}-byte payloads; \
                             this build's layout has {ours} bytes"
                        ),
                    ));
                }
            }
            if size == 0 || size % 8 != 0 || size > 1 << 20 {
                return Err(corrupt(
                    off,
                    format!("record kind {k} ({type_name}) has an invalid payload size {size}"),
                ));
            }
            if sizes.iter().any(|&(kk, _)| kk == k) {
                return Err(corrupt(off, format!("record kind {k} declared twice")));
            }
            sizes.push((k, size as usize));
            kinds.push(KindInfo {
                kind: k,
                size,
                type_name,
            });
        }
        let pstart = KIND_ENTRY * kind_count;
        let service_prefix = String::from_utf8(rest[pstart..pstart + prefix_len].to_vec())
            .map_err(|_| {
                corrupt(
                    (HEADER_FIXED + pstart) as u64,
                    "the service prefix is not UTF-8".into(),
                )
            })?;
        let header = Header {
            format_version,
            contract_version,
            start_time_ns: u64::get(&fixed[24..]),
            start_unix_ns: u64::get(&fixed[32..]),
            service_prefix,
            kinds,
        };
        Ok(Self {
            input,
            path: path.to_path_buf(),
            header,
            sizes,
            offset: header_len as u64,
            ending: Ending::Unread,
            buf: Vec::with_capacity(256),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How the file ended; [`Ending::Unread`] until [`Self::next_record`] returned `None`.
    pub fn ending(&self) -> Ending {
        self.ending
    }

    /// Offset of the next record.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The next record with its offset, or `None` at the end of the file (see
    /// [`Self::ending`]). Records of kinds declared in the header but unknown to this build
    /// are skipped.
    pub fn next_record(&mut self) -> Result<Option<(u64, Record)>, LogError> {
        loop {
            if self.ending != Ending::Unread {
                return Ok(None);
            }
            let at = self.offset;
            let io = |source| LogError::Io {
                file: self.path.clone(),
                what: "read the recording",
                source,
            };
            let mut head = [0u8; RECORD_HEADER];
            let n = read_full(&mut self.input, &mut head).map_err(io)?;
            if n == 0 {
                self.ending = Ending::NoEndMark;
                return Ok(None);
            }
            if n < RECORD_HEADER {
                self.ending = Ending::TornTail {
                    offset: at,
                    bytes: n as u64,
                };
                return Ok(None);
            }
            let k = u32::get(&head);
            let Some(&(_, size)) = self.sizes.iter().find(|&&(kk, _)| kk == k) else {
                return Err(LogError::Corrupt {
                    file: self.path.clone(),
                    offset: at,
                    reason: format!("record of kind {k}, which the header does not declare"),
                });
            };
            self.buf.clear();
            self.buf.extend_from_slice(&head);
            self.buf.resize(RECORD_HEADER + size, 0);
            let m = read_full(&mut self.input, &mut self.buf[RECORD_HEADER..]).map_err(io)?;
            if m < size {
                self.ending = Ending::TornTail {
                    offset: at,
                    bytes: (RECORD_HEADER + m) as u64,
                };
                return Ok(None);
            }
            let stored = u32::get(&head[4..]);
            let computed = record_crc(&self.buf);
            if stored != computed {
                return Err(LogError::Corrupt {
                    file: self.path.clone(),
                    offset: at,
                    reason: format!(
                        "checksum mismatch in a {} record (stored {stored:#010x}, computed \
                         {computed:#010x})",
                        kind::name(k)
                    ),
                });
            }
            self.offset += (RECORD_HEADER + size) as u64;
            let recv_time_ns = u64::get(&head[8..]);
            let Some(item) = Item::decode(k, &self.buf[RECORD_HEADER..]) else {
                continue; // a kind this build does not know: skipped
            };
            if let Item::End(e) = item {
                // The end mark must be the last record.
                let mut probe = [0u8; 1];
                let extra =
                    read_full(&mut self.input, &mut probe).map_err(|source| LogError::Io {
                        file: self.path.clone(),
                        what: "read the recording",
                        source,
                    })?;
                if extra != 0 {
                    return Err(LogError::Corrupt {
                        file: self.path.clone(),
                        offset: self.offset,
                        reason: "data after the end record".into(),
                    });
                }
                self.ending = Ending::Clean(e);
            }
            return Ok(Some((at, Record { recv_time_ns, item })));
        }
    }
}

/// A whole recording in memory.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The header.
    pub header: Header,
    /// Every record, in file order (the end mark included when present).
    pub records: Vec<Record>,
    /// How the file ended.
    pub ending: Ending,
}

/// Reads a whole recording.
pub fn read_all(path: &Path) -> Result<Recording, LogError> {
    let mut r = LogReader::open(path)?;
    let mut records = Vec::new();
    while let Some((_, rec)) = r.next_record()? {
        records.push(rec);
    }
    Ok(Recording {
        header: r.header().clone(),
        records,
        ending: r.ending(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("reclog-test-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    fn items() -> Vec<Item> {
        let f = FeatureSample {
            seq: 7,
            capture_time_ns: 123_456_789,
            feature: [0.1, -0.2, 0.30000000000000004],
            valid: 1,
            reserved: 0,
        };
        let c = Command {
            seq: 1,
            feature_seq: 6,
            feature_capture_time_ns: 99,
            send_time_ns: 1000,
            accel: [1e-300, -0.0, f64::MIN_POSITIVE],
            mode: 1,
            regime: 3,
            input_seq: 7,
            target: [0.0, 0.01, 0.1],
            target_set: 1,
            reserved: 0,
        };
        let s = Status {
            contract_version: CONTRACT_VERSION,
            mode: 1,
            rest_reason: 2,
            target_set: 1,
            target: [1.0, 2.0, 3.0],
            feature: [4.0, 5.0, 6.0],
            error: 7.0,
            regime: 3,
            plant_connected: 1,
            feature_age_us: u64::MAX,
            cycles: 10,
            deadline_misses: 11,
            rejected_features: 12,
            faults: 13,
            last_accel: [14.0, 15.0, 16.0],
            hand_vel_estimate: [17.0, 18.0, 19.0],
            collected: 20,
            collect_target: 21,
            time_ns: 22,
            rt_flags: 23,
            rt_priority: 24,
            rt_cpu: -1,
            trigger: 3,
            dropped: 27,
        };
        let g = GroundTruth {
            step: 1,
            time_ns: 2,
            hand_pos: [3.0, 4.0, 5.0],
            hand_vel: [6.0, 7.0, 8.0],
            object_pos: [9.0, 10.0, 11.0],
            last_command_seq: 12,
            resting: 1,
            reserved: 0,
        };
        vec![
            Item::Features(f),
            Item::Command(c),
            Item::Status(s),
            Item::GroundTruth(g),
            Item::Tick(Tick {
                step: 5,
                time_ns: 6,
            }),
        ]
    }

    #[test]
    fn kind_sizes_are_those_of_docs_ipc_md_section_8() {
        let sizes: Vec<(u32, u32)> = known_kinds().iter().map(|k| (k.kind, k.size)).collect();
        assert_eq!(
            sizes,
            vec![(1, 48), (2, 104), (3, 216), (4, 104), (5, 16), (6, 32)]
        );
        assert_eq!(Header::new("abc/", 0).len(), 48 + 6 * 48 + 8);
    }

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32(0, b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(crc32(0, b"1234"), b"56789"), 0xCBF4_3926);
    }

    #[test]
    fn payloads_are_the_wire_layout_and_round_trip_bit_exact() {
        for item in items() {
            let mut b = Vec::new();
            item.encode(&mut b);
            assert_eq!(b.len(), payload_size(item.kind()).unwrap());
            let back = Item::decode(item.kind(), &b).unwrap();
            // Bitwise: -0.0 and subnormals survive.
            assert_eq!(format!("{back:?}"), format!("{item:?}"));
            if let (Item::Command(a), Item::Command(c)) = (back, item) {
                assert_eq!(a.accel[1].to_bits(), c.accel[1].to_bits());
            }
        }
        // A command's bytes are its documented offsets.
        let mut b = Vec::new();
        items()[1].encode(&mut b);
        assert_eq!(u64::get(&b[24..]), 1000, "send_time_ns at 24");
        assert_eq!(u32::get(&b[60..]), 3, "regime at 60");
        assert_eq!(u64::get(&b[64..]), 7, "input_seq at 64");
        assert_eq!(f64::get(&b[80..]), 0.01, "target[1] at 80");
    }

    fn write_sample(path: &Path, clean: bool) -> Vec<Record> {
        let mut w = LogWriter::create(path, &Header::new("it/", 1000)).unwrap();
        let recs: Vec<Record> = items()
            .into_iter()
            .enumerate()
            .map(|(i, item)| Record {
                recv_time_ns: 2000 + i as u64,
                item,
            })
            .collect();
        for r in &recs {
            w.push(r);
        }
        w.flush().unwrap();
        if clean {
            w.finish(5000, 3).unwrap();
        }
        recs
    }

    #[test]
    fn writes_and_reads_back_with_a_clean_end() {
        let p = tmp("clean.hel");
        let recs = write_sample(&p, true);
        let all = read_all(&p).unwrap();
        assert_eq!(all.header.service_prefix, "it/");
        assert_eq!(all.header.start_time_ns, 1000);
        assert_eq!(all.header.contract_version, CONTRACT_VERSION);
        assert_eq!(all.records.len(), recs.len() + 1);
        assert_eq!(&all.records[..recs.len()], &recs[..]);
        match all.ending {
            Ending::Clean(e) => {
                assert_eq!((e.records, e.dropped, e.end_time_ns), (5, 3, 5000));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_file_without_end_mark_reads_and_says_so() {
        let p = tmp("noend.hel");
        let recs = write_sample(&p, false);
        let all = read_all(&p).unwrap();
        assert_eq!(all.records, recs);
        assert_eq!(all.ending, Ending::NoEndMark);
    }

    #[test]
    fn every_truncation_inside_the_records_is_a_torn_tail_never_an_error() {
        let p = tmp("full.hel");
        write_sample(&p, true);
        let full = std::fs::read(&p).unwrap();
        let header_len = Header::new("it/", 0).len();
        let q = tmp("cut.hel");
        for cut in header_len..full.len() {
            std::fs::write(&q, &full[..cut]).unwrap();
            let all = read_all(&q).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
            match all.ending {
                Ending::NoEndMark => {}
                Ending::TornTail { offset, bytes } => {
                    assert_eq!(offset + bytes, cut as u64);
                }
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_files_give_errors_naming_file_offset_and_reason() {
        let p = tmp("bad-src.hel");
        write_sample(&p, true);
        let full = std::fs::read(&p).unwrap();
        let q = tmp("bad.hel");
        let err = |bytes: &[u8]| -> String {
            std::fs::write(&q, bytes).unwrap();
            let e = read_all(&q).unwrap_err().to_string();
            assert!(e.contains(&q.display().to_string()), "{e}");
            e
        };
        let e = err(b"time,x,y,z\n1,2,3,4\n");
        assert!(
            e.contains("offset 0") && e.contains("not a handeye recording"),
            "{e}"
        );
        let e = err(&full[..20]);
        assert!(e.contains("offset 20") && e.contains("truncated"), "{e}");
        let e = err(&full[..60]);
        assert!(e.contains("truncated") && e.contains("header"), "{e}");
        let mut v = full.clone();
        v[8] = 9;
        let e = err(&v);
        assert!(e.contains("format version 9"), "{e}");
        let mut v = full.clone();
        v[12] = 2;
        let e = err(&v);
        assert!(e.contains("contract version 2"), "{e}");
        // The kind table (found by the fuzz target `recording`: a name filling all 40 bytes was
        // read without its NUL and written back shorter): no NUL, and a known kind renamed.
        let first_name = HEADER_FIXED + 8;
        let mut v = full.clone();
        v[first_name..first_name + TYPE_NAME_LEN].fill(b'a');
        let e = err(&v);
        assert!(e.contains("no terminating NUL"), "{e}");
        let mut v = full.clone();
        v[first_name + 9] = b'B';
        let e = err(&v);
        assert!(e.contains("declared as \"handeye::BeatureSample\""), "{e}");
        // A flipped bit in the second record's payload.
        let h = Header::new("it/", 0).len();
        let second = h + RECORD_HEADER + size_of::<FeatureSample>();
        let mut v = full.clone();
        v[second + RECORD_HEADER + 3] ^= 0x10;
        let e = err(&v);
        assert!(
            e.contains(&format!("offset {second}")) && e.contains("checksum mismatch"),
            "{e}"
        );
        // An undeclared kind.
        let mut v = full.clone();
        v[second] = 99;
        let e = err(&v);
        assert!(e.contains("kind 99"), "{e}");
        // Data after the end mark.
        let mut v = full.clone();
        v.extend_from_slice(&[0; 16]);
        let e = err(&v);
        assert!(e.contains("after the end record"), "{e}");
        // Missing file.
        let e = read_all(Path::new("/nonexistent/x.hel"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/x.hel") && e.contains("cannot open"),
            "{e}"
        );
    }

    #[test]
    fn background_writer_flushes_periodically_and_finishes_cleanly() {
        let p = tmp("bg.hel");
        let w = LogWriter::create(&p, &Header::new("bg/", 0)).unwrap();
        let mut s = spawn_writer(w, 4, Duration::from_millis(20)).unwrap();
        for (i, item) in items().into_iter().enumerate() {
            assert!(s.offer(Record {
                recv_time_ns: i as u64,
                item
            }));
        }
        // Flushed within a few intervals without finish().
        let mut seen = 0;
        for _ in 0..100 {
            std::thread::sleep(Duration::from_millis(10));
            seen = read_all(&p).unwrap().records.len();
            if seen >= 4 {
                break;
            }
        }
        assert!(seen >= 4, "records flushed: {seen}");
        let st = s.finish().unwrap();
        assert!(st.clean);
        assert_eq!(st.records + st.dropped, 5);
        let all = read_all(&p).unwrap();
        assert!(all.ending.is_clean());
    }
}

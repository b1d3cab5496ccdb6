//! The envelope every message carries on Zenoh: contract version, type name and payload size in
//! front of the wire struct's own bytes, so that a bridge refuses what it does not understand
//! instead of forwarding it.
//!
//! This module is pure (no I/O, no Zenoh): [`encode`] writes an envelope into a caller's buffer,
//! [`decode`] checks one and returns the payload, checked for non-finite fields. Everything that
//! arrives from the network is untrusted; every way a decode can fail is a [`DropReason`], which
//! the bridge counts and shows in its status.
//!
//! The payload types are the contract's own (`handeye_contract::ipc`), used generically: the
//! size is `size_of::<T>()`, the type name is the iceoryx2 `type_name` of the struct and the
//! version is [`CONTRACT_VERSION`], so a field appended to a contract type needs no change here.
//! What is type specific, and listed per type in [`Wire`], is which fields are floats (checked
//! for finiteness) and which are CLOCK_MONOTONIC time stamps (mapped into the receiver's clock).
//!
//! Layout (all integers little-endian; `docs/ipc.md`, "Bridge"):
//!
//! | Offset | Field | Type |
//! |---|---|---|
//! | 0 | magic `HEZB` | `u8[4]` |
//! | 4 | envelope format ([`FORMAT`]) | `u16` |
//! | 6 | type name length `n` (1..=[`MAX_TYPE_NAME`]) | `u16` |
//! | 8 | contract version | `u32` |
//! | 12 | payload size | `u32` |
//! | 16 | sender's CLOCK_MONOTONIC ns when it sent the envelope | `u64` |
//! | 24 | sender's sequence number on this key (1, 2, ...) | `u64` |
//! | 32 | type name (UTF-8, no terminator) | `u8[n]` |
//! | 32 + n | payload: the wire struct's bytes | `u8[size]` |

use handeye_contract::ipc::{
    Command, FeatureSample, GroundTruth, HandState, PlantLatency, ReportRequest, ReportResponse,
    ReportScope, Request, Response, Status, CONTRACT_VERSION,
};
use iceoryx2::prelude::ZeroCopySend;

/// The magic bytes that open an envelope.
pub const MAGIC: [u8; 4] = *b"HEZB";
/// The envelope's own format version (the framing, not the payloads).
pub const FORMAT: u16 = 1;
/// Bytes before the type name.
pub const FIXED_HEADER: usize = 32;
/// Longest type name accepted.
pub const MAX_TYPE_NAME: usize = 64;

/// Why a received envelope was dropped. The bridge counts each reason ([`DropReason::ALL`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DropReason {
    /// Shorter than its header, a bad magic, a type-name length out of range, or a total length
    /// that disagrees with the header.
    #[error("malformed envelope")]
    Malformed,
    /// Another envelope format version.
    #[error("envelope format {0}, this bridge reads {FORMAT}")]
    Format(u16),
    /// The peer speaks another contract version.
    #[error("peer speaks contract version {peer}, this bridge speaks {ours}")]
    ContractVersion {
        /// The peer's version.
        peer: u32,
        /// Ours ([`CONTRACT_VERSION`]).
        ours: u32,
    },
    /// Another payload type than this key carries.
    #[error("type name is not the one this key carries")]
    TypeName,
    /// The payload size differs from this build's layout of the type.
    #[error("payload of {got} bytes, the type has {want}")]
    Size {
        /// Declared (and present) payload bytes.
        got: u32,
        /// `size_of` the type in this build.
        want: u32,
    },
    /// A float field of the payload is NaN or infinite.
    #[error("payload has a non-finite field")]
    NonFinite,
}

impl DropReason {
    /// The reasons' names, in the order of [`DropReason::index`] (status keys).
    pub const ALL: [&'static str; 6] = [
        "malformed",
        "format",
        "contract_version",
        "type_name",
        "size",
        "non_finite",
    ];

    /// Index of this reason in [`DropReason::ALL`].
    pub fn index(&self) -> usize {
        match self {
            Self::Malformed => 0,
            Self::Format(_) => 1,
            Self::ContractVersion { .. } => 2,
            Self::TypeName => 3,
            Self::Size { .. } => 4,
            Self::NonFinite => 5,
        }
    }
}

/// A contract payload the bridge may carry.
///
/// # Safety
///
/// The implementor must be a `#[repr(C)]` struct without padding whose every bit pattern is a
/// valid value (integers, floats and arrays of them only), as the contract types are: its bytes
/// are read as `[u8]` and written from `[u8]`.
pub unsafe trait Wire: Copy + ZeroCopySend + core::fmt::Debug + 'static {
    /// True when every float field is finite.
    fn finite(&self) -> bool;
    /// Replaces every non-zero CLOCK_MONOTONIC time stamp `t` with `f(t)` (0 means "none" on the
    /// wire and stays 0).
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64);
    /// Adds the latency a bridge link added to this message, ns, where the type carries it
    /// (`FeatureSample.link_latency_ns`, contract 9); nothing for the others.
    fn add_link_latency(&mut self, _ns: u64) {}
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn map(t: &mut u64, f: &dyn Fn(u64) -> u64) {
    if *t != 0 {
        *t = f(*t);
    }
}

unsafe impl Wire for FeatureSample {
    fn finite(&self) -> bool {
        all_finite(&self.feature)
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.capture_time_ns, f);
    }
    fn add_link_latency(&mut self, ns: u64) {
        // At least 1: 0 means "not bridged". Saturates at u32::MAX ns (4.29 s), adding to an
        // earlier hop's.
        let ns = u32::try_from(ns.max(1)).unwrap_or(u32::MAX);
        self.link_latency_ns = self.link_latency_ns.saturating_add(ns);
    }
}

unsafe impl Wire for Command {
    fn finite(&self) -> bool {
        all_finite(&self.accel) && all_finite(&self.target)
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.feature_capture_time_ns, f);
        map(&mut self.send_time_ns, f);
    }
}

unsafe impl Wire for HandState {
    fn finite(&self) -> bool {
        all_finite(&self.vel) && all_finite(&self.pos)
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.vel_time_ns, f);
        map(&mut self.pos_time_ns, f);
    }
}

unsafe impl Wire for GroundTruth {
    fn finite(&self) -> bool {
        all_finite(&self.hand_pos) && all_finite(&self.hand_vel) && all_finite(&self.object_pos)
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.time_ns, f);
    }
}

unsafe impl Wire for Status {
    fn finite(&self) -> bool {
        all_finite(&self.target)
            && all_finite(&self.feature)
            && all_finite(&self.last_accel)
            && all_finite(&self.hand_vel_estimate)
            && all_finite(&self.feature_noise)
            && all_finite(&self.adapt_gain)
            && all_finite(&[
                self.error,
                self.prediction_sigma,
                self.unit_scale,
                self.dr_drift,
                self.feature_drift,
                self.adapt_correction,
            ])
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.time_ns, f);
    }
}

unsafe impl Wire for Request {
    fn finite(&self) -> bool {
        all_finite(&self.target)
    }
    fn map_times(&mut self, _: &dyn Fn(u64) -> u64) {}
}

unsafe impl Wire for Response {
    fn finite(&self) -> bool {
        self.status.finite()
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        self.status.map_times(f);
    }
}

unsafe impl Wire for ReportRequest {
    fn finite(&self) -> bool {
        true
    }
    fn map_times(&mut self, _: &dyn Fn(u64) -> u64) {}
}

fn scope_finite(s: &ReportScope) -> bool {
    s.histograms.iter().all(|h| h.mean_ns.is_finite())
}

unsafe impl Wire for ReportResponse {
    fn finite(&self) -> bool {
        scope_finite(&self.since_start) && scope_finite(&self.last_interval)
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        for s in [&mut self.since_start, &mut self.last_interval] {
            map(&mut s.start_time_ns, f);
            map(&mut s.end_time_ns, f);
        }
    }
}

unsafe impl Wire for PlantLatency {
    fn finite(&self) -> bool {
        // No floats. The histogram's bytes are durations in the plant's clock (capture to
        // command receipt, both plant time), so they cross unchanged; a `len` beyond the blob
        // is the daemon's to refuse, as from a local plant.
        true
    }
    fn map_times(&mut self, f: &dyn Fn(u64) -> u64) {
        map(&mut self.start_time_ns, f);
        map(&mut self.end_time_ns, f);
    }
}

/// The contract type name of `T` (its iceoryx2 `type_name`, e.g. `handeye::Command`).
pub fn type_name<T: Wire>() -> &'static str {
    // SAFETY: reading the name has no precondition; the trait's safety contract concerns
    // implementing it, which the contract crate does through its derive.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// Bytes of an envelope carrying a `T`.
pub fn envelope_len<T: Wire>() -> usize {
    FIXED_HEADER + type_name::<T>().len() + core::mem::size_of::<T>()
}

/// What [`decode`] found besides the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Meta {
    /// The sender's CLOCK_MONOTONIC ns at sending.
    pub send_time_ns: u64,
    /// The sender's sequence number on the key.
    pub seq: u64,
}

/// Writes the envelope of `value` into `out` (cleared first); `send_time_ns` and `seq` as in
/// [`Meta`]. `out` keeps its capacity, so a reused buffer does not allocate.
pub fn encode<T: Wire>(value: &T, send_time_ns: u64, seq: u64, out: &mut Vec<u8>) {
    let name = type_name::<T>().as_bytes();
    let size = core::mem::size_of::<T>();
    out.clear();
    out.reserve(FIXED_HEADER + name.len() + size);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT.to_le_bytes());
    out.extend_from_slice(&(name.len() as u16).to_le_bytes());
    out.extend_from_slice(&CONTRACT_VERSION.to_le_bytes());
    out.extend_from_slice(&(size as u32).to_le_bytes());
    out.extend_from_slice(&send_time_ns.to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(name);
    // SAFETY: `Wire` types are padding-free plain data (the trait's safety contract), so all
    // `size` bytes are initialised.
    let bytes = unsafe { core::slice::from_raw_parts(value as *const T as *const u8, size) };
    out.extend_from_slice(bytes);
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// The contract version an envelope declares, if it is long enough and has the magic; for a
/// clear error about a peer of another version before anything else is checked.
pub fn peer_contract_version(bytes: &[u8]) -> Option<u32> {
    (bytes.len() >= FIXED_HEADER && bytes[0..4] == MAGIC).then(|| u32_at(bytes, 8))
}

/// Checks an envelope that should carry a `T` and returns the payload and its [`Meta`]. The
/// checks, in order: framing ([`DropReason::Malformed`]), envelope format, contract version,
/// type name, payload size, then the payload's floats.
pub fn decode<T: Wire>(bytes: &[u8]) -> Result<(T, Meta), DropReason> {
    if bytes.len() < FIXED_HEADER || bytes[0..4] != MAGIC {
        return Err(DropReason::Malformed);
    }
    let format = u16_at(bytes, 4);
    if format != FORMAT {
        return Err(DropReason::Format(format));
    }
    let version = u32_at(bytes, 8);
    if version != CONTRACT_VERSION {
        return Err(DropReason::ContractVersion {
            peer: version,
            ours: CONTRACT_VERSION,
        });
    }
    let name_len = u16_at(bytes, 6) as usize;
    if name_len == 0 || name_len > MAX_TYPE_NAME || bytes.len() < FIXED_HEADER + name_len {
        return Err(DropReason::Malformed);
    }
    let size = u32_at(bytes, 12);
    if bytes.len() as u64 != (FIXED_HEADER + name_len) as u64 + size as u64 {
        return Err(DropReason::Malformed);
    }
    if &bytes[FIXED_HEADER..FIXED_HEADER + name_len] != type_name::<T>().as_bytes() {
        return Err(DropReason::TypeName);
    }
    let want = core::mem::size_of::<T>();
    if size as usize != want {
        return Err(DropReason::Size {
            got: size,
            want: want as u32,
        });
    }
    let payload = &bytes[FIXED_HEADER + name_len..];
    let mut value = core::mem::MaybeUninit::<T>::zeroed();
    // SAFETY: `payload` has exactly `size_of::<T>()` bytes (checked above), the destination is
    // a distinct, properly aligned `T`, and every bit pattern is a valid `T` (the `Wire`
    // safety contract).
    let value = unsafe {
        core::ptr::copy_nonoverlapping(payload.as_ptr(), value.as_mut_ptr() as *mut u8, want);
        value.assume_init()
    };
    if !value.finite() {
        return Err(DropReason::NonFinite);
    }
    Ok((
        value,
        Meta {
            send_time_ns: u64_at(bytes, 16),
            seq: u64_at(bytes, 24),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feature() -> FeatureSample {
        FeatureSample {
            seq: 7,
            capture_time_ns: 1_000_000,
            feature: [0.1, -0.2, 0.3],
            valid: 1,
            link_latency_ns: 0,
        }
    }

    #[test]
    fn a_sample_round_trips_with_its_meta() {
        let mut buf = Vec::new();
        encode(&feature(), 42, 3, &mut buf);
        assert_eq!(buf.len(), envelope_len::<FeatureSample>());
        let (back, meta) = decode::<FeatureSample>(&buf).unwrap();
        assert_eq!(back, feature());
        assert_eq!(
            meta,
            Meta {
                send_time_ns: 42,
                seq: 3
            }
        );
    }

    #[test]
    fn a_feature_carries_the_link_latency_of_every_hop() {
        let mut f = feature();
        f.add_link_latency(150_000);
        assert_eq!(f.link_latency_ns, 150_000);
        // A second bridge adds its own hop.
        f.add_link_latency(50_000);
        assert_eq!(f.link_latency_ns, 200_000);
        // Never 0 ("not bridged"), saturating at u32::MAX ns.
        let mut g = feature();
        g.add_link_latency(0);
        assert_eq!(g.link_latency_ns, 1);
        g.add_link_latency(u64::MAX);
        assert_eq!(g.link_latency_ns, u32::MAX);
        // Other types carry none.
        let mut c = Command::default();
        c.add_link_latency(5);
        assert_eq!(c, Command::default());
    }

    #[test]
    fn the_header_carries_version_type_name_and_size() {
        let mut buf = Vec::new();
        encode(&feature(), 0, 1, &mut buf);
        assert_eq!(&buf[0..4], b"HEZB");
        assert_eq!(peer_contract_version(&buf), Some(CONTRACT_VERSION));
        let n = u16_at(&buf, 6) as usize;
        assert_eq!(
            &buf[FIXED_HEADER..FIXED_HEADER + n],
            b"handeye::FeatureSample"
        );
        assert_eq!(
            u32_at(&buf, 12) as usize,
            core::mem::size_of::<FeatureSample>()
        );
    }

    #[test]
    fn another_contract_version_is_refused_by_name() {
        let mut buf = Vec::new();
        encode(&feature(), 0, 1, &mut buf);
        buf[8..12].copy_from_slice(&(CONTRACT_VERSION + 1).to_le_bytes());
        let e = decode::<FeatureSample>(&buf).unwrap_err();
        assert_eq!(
            e,
            DropReason::ContractVersion {
                peer: CONTRACT_VERSION + 1,
                ours: CONTRACT_VERSION
            }
        );
        assert!(e.to_string().contains("contract version"), "{e}");
    }

    #[test]
    fn another_type_is_refused() {
        let mut buf = Vec::new();
        encode(&feature(), 0, 1, &mut buf);
        assert_eq!(decode::<HandState>(&buf).unwrap_err(), DropReason::TypeName);
    }

    #[test]
    fn a_wrong_size_is_refused() {
        let mut buf = Vec::new();
        encode(&feature(), 0, 1, &mut buf);
        // Declared and present size both one byte short: the framing agrees, the layout not.
        buf.pop();
        let size = u32_at(&buf, 12) - 1;
        buf[12..16].copy_from_slice(&size.to_le_bytes());
        assert_eq!(
            decode::<FeatureSample>(&buf).unwrap_err(),
            DropReason::Size {
                got: size,
                want: 48
            }
        );
        // Declared size disagreeing with the bytes present is malformed.
        buf.push(0);
        assert_eq!(
            decode::<FeatureSample>(&buf).unwrap_err(),
            DropReason::Malformed
        );
    }

    #[test]
    fn truncation_bad_magic_and_format_are_refused() {
        let mut buf = Vec::new();
        encode(&feature(), 0, 1, &mut buf);
        for cut in [0, 3, FIXED_HEADER - 1, FIXED_HEADER + 5, buf.len() - 1] {
            assert_eq!(
                decode::<FeatureSample>(&buf[..cut]).unwrap_err(),
                DropReason::Malformed,
                "cut at {cut}"
            );
        }
        let mut bad = buf.clone();
        bad[0] = b'X';
        assert_eq!(
            decode::<FeatureSample>(&bad).unwrap_err(),
            DropReason::Malformed
        );
        let mut bad = buf.clone();
        bad[4] = 9;
        assert_eq!(
            decode::<FeatureSample>(&bad).unwrap_err(),
            DropReason::Format(9)
        );
    }

    #[test]
    fn non_finite_fields_are_refused() {
        let mut buf = Vec::new();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut f = feature();
            f.feature[1] = bad;
            encode(&f, 0, 1, &mut buf);
            assert_eq!(
                decode::<FeatureSample>(&buf).unwrap_err(),
                DropReason::NonFinite
            );
            let c = Command {
                accel: [0.0, 0.0, bad],
                ..Default::default()
            };
            encode(&c, 0, 1, &mut buf);
            assert_eq!(decode::<Command>(&buf).unwrap_err(), DropReason::NonFinite);
            let s = Response {
                status: Status {
                    adapt_gain: [bad; 9],
                    ..Default::default()
                },
                ..Default::default()
            };
            encode(&s, 0, 1, &mut buf);
            assert_eq!(decode::<Response>(&buf).unwrap_err(), DropReason::NonFinite);
        }
    }

    #[test]
    fn time_stamps_map_and_zero_stays_none() {
        let mut c = Command {
            feature_capture_time_ns: 1_000,
            send_time_ns: 0,
            ..Default::default()
        };
        c.map_times(&|t| t + 5);
        assert_eq!((c.feature_capture_time_ns, c.send_time_ns), (1_005, 0));
        let mut h = HandState {
            vel_time_ns: 10,
            pos_time_ns: 20,
            ..Default::default()
        };
        h.map_times(&|t| t - 3);
        assert_eq!((h.vel_time_ns, h.pos_time_ns), (7, 17));
        // The plant's end-to-end report: its interval is mapped, its histogram (durations) is
        // not touched.
        let mut p = PlantLatency {
            start_time_ns: 100,
            end_time_ns: 200,
            len: 3,
            ..Default::default()
        };
        p.data[..3].copy_from_slice(&[1, 2, 3]);
        let before = p;
        p.map_times(&|t| t + 7);
        assert_eq!((p.start_time_ns, p.end_time_ns), (107, 207));
        assert_eq!((p.len, p.data), (before.len, before.data));
    }

    #[test]
    fn every_bridged_type_round_trips() {
        fn rt<T: Wire + PartialEq>(v: T) {
            let mut buf = Vec::new();
            encode(&v, 1, 2, &mut buf);
            assert_eq!(decode::<T>(&buf).unwrap().0, v, "{}", type_name::<T>());
        }
        let mut p = PlantLatency {
            seq: 4,
            start_time_ns: 10,
            end_time_ns: 20,
            count: 5,
            len: 2,
            ..Default::default()
        };
        p.data[..2].copy_from_slice(&[0x1c, 0x84]);
        rt(p);
        rt(Command {
            seq: 9,
            accel: [0.5, -0.5, 0.25],
            ..Default::default()
        });
        rt(HandState {
            seq: 1,
            vel: [1.0, 2.0, 3.0],
            ..Default::default()
        });
        rt(GroundTruth {
            step: 4,
            ..Default::default()
        });
        rt(Request {
            kind: 2,
            target: [0.0, 0.0, 0.1],
            ..Default::default()
        });
        rt(ReportRequest {
            kind: 2,
            offset: 99,
            ..Default::default()
        });
        let mut r = Response::default();
        r.status.time_ns = 5;
        rt(r);
    }
}

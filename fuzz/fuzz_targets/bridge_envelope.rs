//! The bridge's envelope decoder (`handeye_bridge::envelope`): whatever arrives from the network
//! decodes to a payload or to a drop reason, never a panic; a decoded payload is finite and
//! encodes back to the same bytes; and any payload encodes to an envelope that decodes back to
//! it exactly, unless it has a non-finite field.
//!
//! Input: the first byte picks the payload type; the rest is used twice, as a received envelope
//! and as the bytes of a payload to send.

#![no_main]

use handeye_bridge::envelope::{decode, encode, DropReason, Wire};
use handeye_contract::ipc::{
    Command, FeatureSample, GroundTruth, HandState, PlantLatency, ReportRequest, ReportResponse,
    Request, Response, Status,
};
use libfuzzer_sys::fuzz_target;

fn bytes_of<T: Wire>(v: &T) -> &[u8] {
    // SAFETY: `Wire` types are padding-free plain data.
    unsafe { std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()) }
}

fn check<T: Wire>(data: &[u8]) {
    // As received.
    match decode::<T>(data) {
        Ok((v, meta)) => {
            assert!(v.finite());
            let mut again = Vec::new();
            encode(&v, meta.send_time_ns, meta.seq, &mut again);
            assert_eq!(again, data, "a decoded envelope re-encodes to its bytes");
        }
        Err(DropReason::NonFinite) => {}
        Err(_) => {}
    }
    // As a payload to send.
    let size = std::mem::size_of::<T>();
    if data.len() >= size {
        let mut v = std::mem::MaybeUninit::<T>::zeroed();
        // SAFETY: `size` bytes into a `T`, any bit pattern valid (the `Wire` contract).
        let v = unsafe {
            std::ptr::copy_nonoverlapping(data.as_ptr(), v.as_mut_ptr() as *mut u8, size);
            v.assume_init()
        };
        let mut buf = Vec::new();
        encode(&v, 1, 2, &mut buf);
        match decode::<T>(&buf) {
            Ok((back, meta)) => {
                assert!(v.finite());
                assert_eq!(bytes_of(&back), bytes_of(&v));
                assert_eq!((meta.send_time_ns, meta.seq), (1, 2));
            }
            Err(r) => {
                assert_eq!(r, DropReason::NonFinite);
                assert!(!v.finite());
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    match pick % 10 {
        0 => check::<FeatureSample>(rest),
        1 => check::<Command>(rest),
        2 => check::<HandState>(rest),
        3 => check::<GroundTruth>(rest),
        4 => check::<Status>(rest),
        5 => check::<Request>(rest),
        6 => check::<Response>(rest),
        7 => check::<ReportRequest>(rest),
        8 => check::<ReportResponse>(rest),
        _ => check::<PlantLatency>(rest),
    }
});

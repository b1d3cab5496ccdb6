//! Client request decoding and validation (`handeye_contract::request`): any 48 bytes a client can
//! write into the control service decode to a request, encode back to the same bytes, and get an
//! answer; an accepted request has every field it uses within the configured range.

#![no_main]

use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{result, Mode, Status};
use handeye_contract::request::{decode, encode, validate, Valid, REQUEST_SIZE};
use handeye_contract::vec3::is_finite;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn config() -> &'static DaemonConfig {
    static CFG: OnceLock<DaemonConfig> = OnceLock::new();
    CFG.get_or_init(|| DaemonConfig::load(None, &IpcOverrides::default()).unwrap())
}

fuzz_target!(|data: &[u8]| {
    if data.len() < REQUEST_SIZE + 1 {
        return;
    }
    let req = decode(&data[..REQUEST_SIZE]).expect("any 48 bytes are a request");
    assert_eq!(encode(&req)[..], data[..REQUEST_SIZE]);
    let flags = data[REQUEST_SIZE];
    let policy = config().policy(flags & 1 != 0);
    let status = Status {
        mode: u32::from(flags >> 1) % 4,
        ..Default::default()
    };
    match validate(&req, &policy, &status) {
        Ok(Valid::Status) => assert_eq!(req.kind, 0),
        Ok(Valid::SetTarget(t)) => {
            assert_eq!(req.kind, 1);
            assert!(is_finite(t) && policy.target_in_range(t) && policy.has_network);
            assert_eq!(t.map(f64::to_bits), req.target.map(f64::to_bits));
        }
        Ok(Valid::Stop) => assert_eq!(req.kind, 2),
        Ok(Valid::ResetAdaptation) => {
            assert_eq!(req.kind, 4);
            assert!(policy.adaptive);
        }
        Ok(Valid::Collect { count, seed }) => {
            assert_eq!(req.kind, 3);
            assert!(count >= 1 && count <= policy.max_samples);
            assert_ne!(status.mode, Mode::Collect as u32);
            assert_eq!((count, seed), (req.count, req.seed));
        }
        Err(code) => {
            assert!(
                matches!(
                    code,
                    result::UNKNOWN_REQUEST
                        | result::TARGET_NOT_FINITE
                        | result::TARGET_OUT_OF_RANGE
                        | result::BAD_COUNT
                        | result::COLLECTING
                        | result::NO_NETWORK
                        | result::NOT_ADAPTIVE
                ),
                "code {code}"
            );
            if req.kind > 3 {
                assert_eq!(code, result::UNKNOWN_REQUEST);
            }
        }
    }
});

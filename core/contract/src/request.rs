//! Client requests, decoded and validated field by field before anything reaches the servo
//! loop. A pure function of the request, the daemon's configuration and its newest status, so
//! that it can be unit-tested and fuzzed apart from the daemon (`handeyed`'s control thread
//! calls [`validate`] for every request it receives).
//!
//! A [`Request`] arrives as 48 bytes of plain data in shared memory written by any process that
//! can open the control service: every bit pattern must be answered with a result code, never a
//! panic, and only a request whose every field is acceptable is accepted.

use crate::ipc::{result, Mode, Request, RequestKind, Status};
use crate::vec3::{is_finite, V3};

/// What an accepted request asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Valid {
    /// Answer with the status; nothing changes.
    Status,
    /// Track this target (finite, inside the configured range).
    SetTarget(V3),
    /// Clear the target and rest.
    Stop,
    /// Collect `count` samples (1..=`collect.max_samples`) with exploration seed `seed`.
    Collect {
        /// Samples requested.
        count: u64,
        /// Exploration seed (any value).
        seed: u64,
    },
    /// Drop the online correction of `network-adaptive` (back to the trained network).
    ResetAdaptation,
}

/// The daemon's facts that validation depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Policy {
    /// `features.target_min`.
    pub target_min: V3,
    /// `features.target_max`.
    pub target_max: V3,
    /// `collect.max_samples`.
    pub max_samples: u64,
    /// A network is loaded (tracking possible).
    pub has_network: bool,
    /// The mapping refines itself online (`network-adaptive`): its correction can be reset.
    pub adaptive: bool,
}

impl Policy {
    /// True when every component of `t` lies in [target_min, target_max] (NaN never does).
    pub fn target_in_range(&self, t: V3) -> bool {
        (0..3).all(|i| t[i] >= self.target_min[i] && t[i] <= self.target_max[i])
    }
}

/// Size of a [`Request`] on the wire, bytes.
pub const REQUEST_SIZE: usize = core::mem::size_of::<Request>();

/// Reads a [`Request`] from its wire bytes (host byte order, `docs/ipc.md` §3): what a server
/// sees of whatever a client wrote. Any 48 bytes are a request; `None` only for a wrong length.
pub fn decode(bytes: &[u8]) -> Option<Request> {
    if bytes.len() != REQUEST_SIZE {
        return None;
    }
    let u32_at = |o: usize| u32::from_ne_bytes(bytes[o..o + 4].try_into().unwrap_or_default());
    let u64_at = |o: usize| u64::from_ne_bytes(bytes[o..o + 8].try_into().unwrap_or_default());
    Some(Request {
        kind: u32_at(0),
        reserved: u32_at(4),
        target: [
            f64::from_bits(u64_at(8)),
            f64::from_bits(u64_at(16)),
            f64::from_bits(u64_at(24)),
        ],
        count: u64_at(32),
        seed: u64_at(40),
    })
}

/// The wire bytes of a request (inverse of [`decode`]).
pub fn encode(r: &Request) -> [u8; REQUEST_SIZE] {
    let mut b = [0u8; REQUEST_SIZE];
    b[0..4].copy_from_slice(&r.kind.to_ne_bytes());
    b[4..8].copy_from_slice(&r.reserved.to_ne_bytes());
    for i in 0..3 {
        b[8 + 8 * i..16 + 8 * i].copy_from_slice(&r.target[i].to_bits().to_ne_bytes());
    }
    b[32..40].copy_from_slice(&r.count.to_ne_bytes());
    b[40..48].copy_from_slice(&r.seed.to_ne_bytes());
    b
}

/// Validates `req` field by field against `policy` and the daemon's newest `status`, in the
/// order of `docs/ipc.md` §5.2; `Err` carries the [`result`] code to answer with. Fields a kind
/// does not use (and `reserved`) are ignored, as the contract says.
pub fn validate(req: &Request, policy: &Policy, status: &Status) -> Result<Valid, u32> {
    match RequestKind::from_u32(req.kind) {
        Some(RequestKind::Status) => Ok(Valid::Status),
        Some(RequestKind::SetTarget) => {
            if !is_finite(req.target) {
                return Err(result::TARGET_NOT_FINITE);
            }
            if !policy.target_in_range(req.target) {
                return Err(result::TARGET_OUT_OF_RANGE);
            }
            if !policy.has_network {
                return Err(result::NO_NETWORK);
            }
            Ok(Valid::SetTarget(req.target))
        }
        Some(RequestKind::Stop) => Ok(Valid::Stop),
        Some(RequestKind::ResetAdaptation) => {
            if !policy.adaptive {
                return Err(result::NOT_ADAPTIVE);
            }
            Ok(Valid::ResetAdaptation)
        }
        Some(RequestKind::Collect) => {
            if req.count == 0 || req.count > policy.max_samples {
                return Err(result::BAD_COUNT);
            }
            if status.mode == Mode::Collect as u32 {
                return Err(result::COLLECTING);
            }
            Ok(Valid::Collect {
                count: req.count,
                seed: req.seed,
            })
        }
        None => Err(result::UNKNOWN_REQUEST),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default daemon config's policy (the `[features]` and `[collect]` defaults; `handeye-config` builds it from a `DaemonConfig`).
    fn policy() -> Policy {
        Policy {
            target_min: [-0.8, -0.8, 0.02],
            target_max: [0.8, 0.8, 0.5],
            max_samples: 1_000_000,
            has_network: true,
            adaptive: false,
        }
    }

    fn req(kind: RequestKind) -> Request {
        Request {
            kind: kind as u32,
            target: [0.0, 0.0, 0.1],
            count: 10,
            seed: 3,
            ..Default::default()
        }
    }

    fn check(r: &Request) -> Result<Valid, u32> {
        validate(r, &policy(), &Status::default())
    }

    #[test]
    fn good_requests_are_accepted() {
        assert_eq!(check(&req(RequestKind::Status)), Ok(Valid::Status));
        assert_eq!(check(&req(RequestKind::Stop)), Ok(Valid::Stop));
        assert_eq!(
            check(&req(RequestKind::SetTarget)),
            Ok(Valid::SetTarget([0.0, 0.0, 0.1]))
        );
        assert_eq!(
            check(&req(RequestKind::Collect)),
            Ok(Valid::Collect { count: 10, seed: 3 })
        );
    }

    #[test]
    fn unknown_kinds_are_refused() {
        for kind in [5, 6, 99, u32::MAX] {
            let r = Request {
                kind,
                ..req(RequestKind::SetTarget)
            };
            assert_eq!(check(&r), Err(result::UNKNOWN_REQUEST), "kind {kind}");
        }
    }

    #[test]
    fn every_target_component_is_checked() {
        let p = policy();
        for i in 0..3 {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN] {
                let mut r = req(RequestKind::SetTarget);
                r.target[i] = bad;
                assert_eq!(check(&r), Err(result::TARGET_NOT_FINITE), "[{i}] = {bad}");
            }
            let below = p.target_min[i] - 1e-9;
            let above = p.target_max[i] + 1e-9;
            for bad in [below, above, 1e300, -1e300, f64::MAX, f64::MIN] {
                let mut r = req(RequestKind::SetTarget);
                r.target[i] = bad;
                assert_eq!(check(&r), Err(result::TARGET_OUT_OF_RANGE), "[{i}] = {bad}");
            }
            // The range is inclusive.
            for edge in [p.target_min[i], p.target_max[i]] {
                let mut r = req(RequestKind::SetTarget);
                r.target[i] = edge;
                assert!(check(&r).is_ok(), "[{i}] = {edge}");
            }
        }
    }

    #[test]
    fn reset_adaptation_needs_an_adaptive_mapping() {
        let st = Status::default();
        let r = req(RequestKind::ResetAdaptation);
        assert_eq!(validate(&r, &policy(), &st), Err(result::NOT_ADAPTIVE));
        let p = Policy {
            adaptive: true,
            ..policy()
        };
        assert_eq!(validate(&r, &p, &st), Ok(Valid::ResetAdaptation));
    }

    #[test]
    fn no_network_refuses_only_targets() {
        let p = Policy {
            has_network: false,
            ..policy()
        };
        let st = Status::default();
        assert_eq!(
            validate(&req(RequestKind::SetTarget), &p, &st),
            Err(result::NO_NETWORK)
        );
        // A bad target is reported as such before the missing network.
        let mut r = req(RequestKind::SetTarget);
        r.target[0] = f64::NAN;
        assert_eq!(validate(&r, &p, &st), Err(result::TARGET_NOT_FINITE));
        assert!(validate(&req(RequestKind::Collect), &p, &st).is_ok());
        assert!(validate(&req(RequestKind::Stop), &p, &st).is_ok());
    }

    #[test]
    fn collect_count_and_state_are_checked() {
        let p = policy();
        for (count, ok) in [
            (0, false),
            (1, true),
            (p.max_samples, true),
            (p.max_samples + 1, false),
            (u64::MAX, false),
        ] {
            let r = Request {
                count,
                ..req(RequestKind::Collect)
            };
            let got = check(&r);
            if ok {
                assert!(got.is_ok(), "count {count}: {got:?}");
            } else {
                assert_eq!(got, Err(result::BAD_COUNT), "count {count}");
            }
        }
        let collecting = Status {
            mode: Mode::Collect as u32,
            ..Default::default()
        };
        assert_eq!(
            validate(&req(RequestKind::Collect), &p, &collecting),
            Err(result::COLLECTING)
        );
        // Any seed is fine; unused fields and `reserved` are ignored.
        let r = Request {
            seed: u64::MAX,
            reserved: 0xdead_beef,
            target: [f64::NAN; 3],
            ..req(RequestKind::Collect)
        };
        assert!(check(&r).is_ok());
        let r = Request {
            reserved: u32::MAX,
            count: 0,
            ..req(RequestKind::Stop)
        };
        assert_eq!(check(&r), Ok(Valid::Stop));
    }

    #[test]
    fn decode_reads_every_field_and_round_trips() {
        let r = Request {
            kind: 3,
            reserved: 9,
            target: [1.5, -2.0, f64::INFINITY],
            count: 77,
            seed: u64::MAX - 1,
        };
        let b = encode(&r);
        let back = decode(&b).unwrap();
        assert_eq!(encode(&back), b);
        assert_eq!(back.kind, 3);
        assert_eq!(back.target[1], -2.0);
        assert_eq!(back.seed, u64::MAX - 1);
        assert_eq!(decode(&b[..47]), None);
        // The decoder agrees with the in-memory layout of the wire type.
        // SAFETY: Request is repr(C) plain data of exactly REQUEST_SIZE bytes, no padding.
        let raw: [u8; REQUEST_SIZE] = unsafe { core::mem::transmute(r) };
        assert_eq!(raw, b);
    }
}

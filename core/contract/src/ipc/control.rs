//! The `control` service (client ⇄ daemon, request-response): the request kinds, the request,
//! its result codes and the response, which carries a status snapshot.

use iceoryx2::prelude::*;

use super::Status;

/// Kinds of client request ([`Request::kind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RequestKind {
    /// Read the status; never disturbs the loop.
    Status = 0,
    /// Set the desired feature to [`Request::target`] and track.
    SetTarget = 1,
    /// Clear the target and bring the arm to rest.
    Stop = 2,
    /// Start collecting [`Request::count`] samples with random seed [`Request::seed`].
    Collect = 3,
    /// Drop the online correction of a `network-adaptive` mapping (contract 7).
    ResetAdaptation = 4,
}

impl RequestKind {
    /// Decodes a wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Status),
            1 => Some(Self::SetTarget),
            2 => Some(Self::Stop),
            3 => Some(Self::Collect),
            4 => Some(Self::ResetAdaptation),
            _ => None,
        }
    }
}

/// A client request to the daemon.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Request")]
pub struct Request {
    /// A [`RequestKind`] value.
    pub kind: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// Desired feature [x*, y*, z*] for `SetTarget`, normalised image units.
    pub target: [f64; 3],
    /// Number of samples for `Collect`.
    pub count: u64,
    /// Random seed for `Collect`.
    pub seed: u64,
}

/// Result codes of a [`Response`].
pub mod result {
    /// Done.
    pub const OK: u32 = 0;
    /// Unknown request kind.
    pub const UNKNOWN_REQUEST: u32 = 1;
    /// A target component is not finite.
    pub const TARGET_NOT_FINITE: u32 = 2;
    /// A target component lies outside the configured feature range.
    pub const TARGET_OUT_OF_RANGE: u32 = 3;
    /// Collect requested with count 0 or above the configured maximum.
    pub const BAD_COUNT: u32 = 4;
    /// The servo loop's command queue is full; try again.
    pub const BUSY: u32 = 5;
    /// A collect run is in progress; stop it first.
    pub const COLLECTING: u32 = 6;
    /// Tracking requested but the daemon runs without a network (`mapping.weights = "none"`).
    pub const NO_NETWORK: u32 = 7;
    /// `ResetAdaptation` asked of a daemon whose mapping does not adapt (contract 7).
    pub const NOT_ADAPTIVE: u32 = 8;
}

/// The daemon's answer to a [`Request`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Response")]
pub struct Response {
    /// A [`result`] code.
    pub result: u32,
    /// Zero; reserved.
    pub reserved: u32,
    /// The newest status snapshot, taken before the request is applied (poll `Status` to see
    /// its effect).
    pub status: Status,
}

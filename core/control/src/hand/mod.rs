//! The hand's measured state (contract 6, `docs/ipc.md` §4.6): the gate for the plant's
//! [`handeye_contract::ipc::HandState`]s ([`gate`]), the selector of the hand velocity and
//! position the controller uses, measured or dead-reckoned, with its cross-fade and the
//! dead-reckoning drift against the measurement ([`source`]), and the drift that the features
//! reveal when there is no hand state ([`drift`]), and the arm's lag measured from its hand state
//! ([`lag`]).
//!
//! The controller calls it at four points of a cycle only (offer, update, exploration
//! correction, the lag meter's cycle and measurement), so that its own logic stays as it was.
//! Pure arithmetic, no allocation after construction.

pub mod drift;
pub mod gate;
pub mod lag;
pub mod source;

pub use drift::{FeatureDrift, FeatureDriftParams};
pub use gate::{HandGate, HandGateParams, HandRejection};
pub use lag::{LagEstimate, LagMeter};
pub use source::{HandCycle, HandEstimate, HandParams, HandSource};

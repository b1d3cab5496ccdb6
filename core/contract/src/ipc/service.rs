//! Service name suffixes, appended to the configured prefix.

/// plant → daemon: [`super::FeatureSample`], publish-subscribe.
pub const FEATURES: &str = "features";
/// daemon → plant: [`super::Command`], publish-subscribe.
pub const COMMANDS: &str = "commands";
/// plant → observers: [`super::GroundTruth`], publish-subscribe. The controller never reads it.
pub const GROUND_TRUTH: &str = "ground_truth";
/// daemon → observers: [`super::Status`], publish-subscribe, 20 Hz.
pub const STATUS: &str = "status";
/// daemon → client during collect: [`super::TrainingSample`], publish-subscribe.
pub const SAMPLES: &str = "samples";
/// client ⇄ daemon: [`super::Request`] / [`super::Response`], request-response.
pub const CONTROL: &str = "control";
/// plant → daemon: event (no payload), notified after every [`super::FeatureSample`]; wakes
/// the servo loop in `servo.trigger = "frame"`, `frame_wait = "event"`.
pub const FRAME_EVENT: &str = "frame_event";
/// plant → daemon: [`super::PlantLatency`], publish-subscribe: end-to-end latency
/// histograms (capture → command received), one per reporting interval.
pub const PLANT_LATENCY: &str = "plant_latency";
/// client ⇄ daemon: [`super::ReportRequest`] / [`super::ReportResponse`], request-response:
/// latency reports.
pub const REPORT: &str = "report";
/// Lockstep only, plant → daemon: [`super::Tick`], publish-subscribe. The plant waits for the
/// [`super::Command`] answering each tick before it simulates the step.
pub const LOCKSTEP_TICK: &str = "lockstep_tick";
/// Lockstep only, driver → plant: [`super::Permit`], publish-subscribe: the plant may run
/// steps below `until_step`.
pub const LOCKSTEP_PERMIT: &str = "lockstep_permit";
/// Lockstep only, plant → driver: [`super::Permit`], publish-subscribe: every step below
/// `until_step` is done (its command applied, its frames and ground truth published).
pub const LOCKSTEP_DONE: &str = "lockstep_done";
/// plant → daemon (optional, contract 6): [`super::HandState`], publish-subscribe: the hand's
/// measured velocity and position. A plant that publishes none is dead-reckoned.
pub const HAND_STATE: &str = "hand_state";

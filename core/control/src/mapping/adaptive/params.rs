//! The parameters of the online correction ([`AdaptiveParams`], validated by the config
//! layer from `mapping.adapt_*`) with their defaults, and the fixed constants of its gates:
//! the excitation of the first-difference model ([`MIN_SNR`]), its innovation gate
//! ([`NIS_GATE`]), and the persistence after which the second-difference model admits a pair
//! over its gate ([`GATE_PERSISTENCE`]).

/// Parameters of the online correction (validated by the config layer, `mapping.adapt_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveParams {
    /// Hand displacement over a baseline needed before it updates the correction, m.
    pub min_motion_m: f64,
    /// A baseline that has not reached `min_motion_m` within this time is restarted, s.
    pub max_baseline_s: f64,
    /// Prior standard deviation of each entry of H = G⁻¹ (dimensionless).
    pub prior_std: f64,
    /// Time constant of the pull back toward the trained network, s.
    pub recall_time_s: f64,
    /// Bound on ‖G − I‖_F.
    pub max_correction: f64,
    /// Smallest conditioning of G accepted (`mat3::conditioning`: 1 for a scaled rotation).
    pub min_conditioning: f64,
    /// No learning while the estimator's posterior σ exceeds this, feature units.
    pub max_sigma: f64,
    /// Relative error assumed of the network's Jacobian (part of the measurement variance).
    pub model_error: f64,
    /// Prior standard deviation of the object-motion term b, feature units per s.
    pub target_rate: f64,
    /// Random-walk intensity of b (how fast the object's feature motion may change), feature
    /// units per s².
    pub target_accel: f64,
    /// The image must move relative to the hand by the equivalent of this hand displacement
    /// (‖G·N·Δs‖) before a baseline updates the correction, m (0: no such condition).
    pub min_relative_m: f64,
    /// Dead band on the applied correction: G_applied = I + (Ĝ − I)·max(0, 1 − δ/‖Ĝ − I‖_F),
    /// so that an estimate within δ of the trained network leaves the network alone.
    pub deadband: f64,
    /// Bound on the object's own feature acceleration, feature units per s². Above 0 the
    /// correction is identified from the change of velocity between two consecutive baselines
    /// (a second difference, which cancels a slowly varying object motion b), with the
    /// object's change of velocity over the pair, at most this times the pair's duration,
    /// taken as measurement noise; a pair updates G only when the feature motion the hand's
    /// change of velocity induces stands [`MIN_SNR`] out of it and the camera noise. 0: the
    /// first-difference model with b as a state (sessions 7–10).
    pub object_accel: f64,
    /// The second-difference identification's excitation threshold: Σ (N⁻¹HΔV_q)ᵢ²/varᵢ, the
    /// hand-induced change of feature velocity against the object's and the camera's (a χ²
    /// with 3 degrees of freedom; 100 is 10 σ).
    pub min_snr: f64,
    /// The second-difference identification's innovation gate: a pair whose normalised
    /// innovation squared (χ², 3 degrees of freedom) exceeds this is refused; the object's
    /// velocity changed faster than `object_accel` allows (the onset of a motion), not a
    /// mount.
    pub max_nis: f64,
    /// Apply the correction shrunk by its own significance (positive-part James–Stein on
    /// H − I against its posterior covariance): what a few noisy pairs put in Ĝ is not
    /// applied, a correction that stands out of its uncertainty is applied nearly whole.
    pub shrink: bool,
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        Self {
            min_motion_m: 0.002,
            max_baseline_s: 0.3,
            prior_std: 0.5,
            recall_time_s: 600.0,
            max_correction: 4.0,
            min_conditioning: 0.2,
            max_sigma: 1e-3,
            model_error: 0.05,
            target_rate: 0.1,
            target_accel: 0.01,
            deadband: 0.0,
            min_relative_m: 0.0005,
            object_accel: 0.02,
            min_snr: 100.0,
            max_nis: 16.0,
            shrink: true,
        }
    }
}

/// A baseline's feature change must stand this far out of the camera noise (Σ Δsᵢ² / 2σᵢ², a
/// χ² with 3 degrees of freedom; 100 is 10 σ, high so that the selection of large changes does
/// not favour the noise that enlarges them) before it updates the correction.
pub const MIN_SNR: f64 = 100.0;

/// Refuse an update whose normalised innovation squared (χ² with 3 degrees of freedom) exceeds
/// this: a glitch, not a mount.
pub const NIS_GATE: f64 = 200.0;

/// The second-difference identification admits a pair over its innovation gate (inflated)
/// only after this many refused in a row: an object's onset is one or two, a plant the prior
/// did not expect every one.
pub const GATE_PERSISTENCE: u32 = 10;

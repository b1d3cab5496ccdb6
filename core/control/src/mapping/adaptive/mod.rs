//! `network-adaptive`: the trained network with a constant 3×3 correction G on its output,
//! identified online (issue 13).
//!
//! **Why a constant output-side G.** For a translating eye-in-hand camera the feature is a
//! function of the object's position in the camera frame, p_c = R (p_o − q) (R the mount, q the
//! hand). The network was trained on one mount R₀ and one stick length ℓ₀ and learned
//! a = f(s, V, A) = R₀ᵀ Dφ(s)⁻¹ (A − h(s, V)), φ the projection and h its second-order term
//! written in the feature velocity V. Another mount R changes only the rotation:
//! a = Rᵀ R₀ f(s, V, A). Another stick length ℓ = k ℓ₀ scales every depth at a given s by k,
//! and with it Dφ by 1/k and the second-order term by 1/k² (expressed in V it is unchanged):
//! a = k f(s, V, A). Both at once: a = k Rᵀ R₀ f(s, V, A). So a mount change, a stick change or
//! both are **exactly** a constant matrix G applied to the network's output, the same at every
//! s, V and A; and a constant G folds exactly into the output layer
//! ([`Mlp::with_output_correction`]), so the refined network can be saved as a weights file.
//!
//! **What is identified.** Between two frames (a *baseline*), the feature change and the hand
//! displacement satisfy Δs = J Δq + b Δt, J the true image Jacobian and b the object's own
//! feature motion (eye-in-hand: the camera sees relative motion only). The network's Jacobian
//! N = ∂f/∂ΔV ([`Mlp::dv_jacobian`]) is its estimate of J⁻¹ at the trained mount, so
//! J = N⁻¹ G⁻¹. With H = G⁻¹ the model is linear in the unknowns,
//!
//! ```text
//! Δs = N(s)⁻¹ H Δq + b Δt,   θ = [vec H; b] (12),   C = [Δqᵀ ⊗ N⁻¹ | Δt I₃] (3×12),
//! ```
//!
//! and a Kalman filter estimates θ: prior H = I (the trained network), b = 0. The regressor is
//! the hand's displacement (from the hand state when fresh, else dead reckoning), which is
//! nearly noise-free; the camera noise is on the left-hand side only, so the estimate is not
//! biased by it (regressing hand motion on the noisy feature change would shrink G). The
//! measurement variance per axis is 2σ² (two frames; σ the estimator's noise) plus a relative
//! model error of the network's Jacobian.
//!
//! **Safety.** Forgetting pulls toward the trained network, not toward anything: between
//! updates, H relaxes toward I and its covariance toward the prior with time constant
//! `recall_time_s` (an Ornstein–Uhlenbeck prior), so the covariance never winds up and, without
//! excitation, the mapping returns to the trained network. b is a random walk
//! (`target_accel`), so a moving object is absorbed by b, not by H. An update happens only
//! after the hand has moved `min_motion_m` since the baseline's start (excitation), never
//! across a frame gap (dropout), after a filter reset, or while the estimator's posterior σ
//! exceeds `max_sigma`; and only when the image moved *relative to the hand* by the
//! equivalent of `min_relative_m` (the current model's G·N·Δs), with a feature change
//! [`MIN_SNR`] above the camera noise: a hand that tracks a moving object sees Δs ≈ 0 whatever
//! G is, and learning from it (the object's motion taken up by b only as fast as its random
//! walk allows) drove G far from the truth on Fig. 5(b)'s motion (measured before this gate:
//! ‖G − I‖_F = 2.9 on the trained mount). An update whose innovation is implausible (normalised
//! innovation
//! squared above [`NIS_GATE`]) or whose G leaves the bound (‖G − I‖_F ≤ `max_correction`,
//! conditioning ≥ `min_conditioning`, det G > 0) is refused and counted. The default bound,
//! 4, admits a 90° turn about the optical axis (‖R₉₀ − I‖_F = 2) with a stick twice as long
//! (‖2R₉₀ − I‖_F = √11 ≈ 3.3).
//!
//! **The second-difference identification** (the default, `object_accel` > 0; session 11).
//! In closed loop the hand follows the object, so its displacement is nearly collinear with
//! b Δt, and H takes up whatever b's random walk does not: ‖G − I‖_F reached 1.4–3.8 on the
//! trained mount. Two consecutive baselines give instead the change of feature velocity,
//! ΔV_s = N⁻¹ H ΔV_q + (b̄₂ − b̄₁), in which the object's mean velocity cancels and only its
//! change, at most `object_accel`·T, remains, taken as noise. Baselines are as short as the
//! camera noise allows; a pair updates G only when the hand-induced N⁻¹HΔV_q stands `min_snr`
//! out of the object's and the camera's (a hand tracking an accelerating object does not), and
//! its innovation is gated at `max_nis` (the onset of the object's motion, a velocity step, is
//! refused; after [`GATE_PERSISTENCE`] refusals in a row the next pair is admitted with its
//! variance inflated, a plant the prior did not expect). It does not drift with the object, so
//! the loop may be sped up for it ([`AdaptiveNetwork::learns_online`] false). A plan beyond
//! the network's box of ΔV is extrapolated along its ray (`mapping.plan_reach = "ray"`, the
//! default); with `"box"`, where G shrinks the output, it may reach beyond the box by
//! 1/σ_max(G) ([`AdaptiveNetwork::plan_scale`], [`AdaptiveNetwork::map`]). `docs/method.md` §11.
//!
//! **The noise the identification judges against.** The estimator's noise starts at its prior
//! (an ideal camera's by default) and is measured only while the inputs are quiet, so a noisy
//! camera's first pairs would be judged against far too little noise. The second-difference
//! identification takes the larger of it and the noise the last few frames show
//! (`frame_noise.rs`: third differences whose lag-one correlation says they are noise, not
//! motion), and evaluates the network's Jacobian at zero velocity, not at the filter's
//! (which is far off while its noise is still being measured; `observe.rs`).
//!
//! **Significance.** Each pair is a 3-dimensional measurement of 9 unknowns; under camera
//! noise a few pairs move Ĝ by what their noise says, not the plant. The correction applied is
//! shrunk by its own significance (`shrink.rs`: positive-part James–Stein on H − I against its
//! posterior covariance, `mapping.adapt_shrink`): a correction within what the updates' noise
//! explains is not applied, one that stands out of it is applied nearly whole.
//!
//! **Dead band.** The trained network is not exactly the plant's Jacobian even where it was
//! trained, and on Fig. 5(b)'s motion its small errors happen to track better than the exact
//! Jacobian (`docs/results.md`). The correction applied is the estimate shrunk toward I by
//! `deadband` in ‖·‖_F: an estimate within it leaves the network alone, a mount change is
//! applied less that much (the disturbance feed-forward absorbs the rest, as it does the
//! network's own error).
//!
//! Nothing here allocates: the state is fixed-size arrays, the network's buffers are reused.
//!
//! The files: this one holds [`AdaptiveNetwork`] and its public face (construction, reset, the
//! corrected map and the plan's reach, status); `params.rs` the parameters and the gates'
//! constants; `observe.rs` how frames become baselines and baselines measurements (the
//! first- and second-difference identifications and their excitation gates); `frame_noise.rs`
//! the noise the frames show; `shrink.rs` the significance of the correction; `update.rs` the
//! Kalman filter of θ (the time update toward the prior, the gated measurement update with its
//! bounds and partial steps, the applied G through the dead band); `tests.rs` the unit tests.

use super::mat3::{self, Mat3, IDENTITY};
use super::Observation;
use crate::network::{Mlp, PlanReach};
use handeye_contract::vec3::V3;

mod frame_noise;
mod observe;
mod params;
mod shrink;
mod update;

pub use params::{AdaptiveParams, GATE_PERSISTENCE, MIN_SNR, NIS_GATE};

use frame_noise::FrameNoise;
use observe::{Anchor, Segment};

/// What the correction did at the last frame ([`AdaptiveStatus::state`]): the contract's
/// `Status::adapt_state` values.
pub use handeye_contract::ipc::adapt_state as state;

/// What status shows of the correction.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AdaptiveStatus {
    /// ‖G − I‖_F: how far the correction has moved from the trained network.
    pub correction: f64,
    /// G, row-major.
    pub gain: [f64; 9],
    /// Updates applied since start or reset.
    pub updates: u64,
    /// Updates refused since start or reset.
    pub refused: u64,
    /// A [`state`] value.
    pub state: u32,
    /// [`Mlp::fingerprint`] of the trained network the correction applies to.
    pub fingerprint: u64,
}

const N: usize = 12;
type Cov = [[f64; N]; N];

/// The trained network and its online output correction.
#[derive(Debug, Clone)]
pub struct AdaptiveNetwork {
    net: Mlp,
    p: AdaptiveParams,
    theta: [f64; N],
    cov: Cov,
    /// Ĝ = H⁻¹, kept with every accepted update.
    g: Mat3,
    /// The correction applied: Ĝ through the dead band.
    applied: Mat3,
    /// How far beyond the network's box of ΔV a plan may reach (≥ 1): 1/σ_max of the applied
    /// G, so that the hand's acceleration stays within what the box gives on the trained plant.
    reach: f64,
    anchor: Option<Anchor>,
    /// The previous baseline (second-difference identification).
    prev: Option<Segment>,
    /// Pairs refused in a row by the innovation gate (second-difference identification).
    gated: u32,
    last_update_ns: u64,
    updates: u64,
    refused: u64,
    state: u32,
    fingerprint: u64,
    /// The camera's noise as the last few frames show it: the second-difference
    /// identification's noise is at least this.
    frame_noise: FrameNoise,
}

fn prior_theta() -> [f64; N] {
    let mut t = [0.0; N];
    t[0] = 1.0;
    t[4] = 1.0;
    t[8] = 1.0;
    t
}

impl AdaptiveNetwork {
    /// The trained network `net` with no correction yet (G = I).
    pub fn new(net: Mlp, p: AdaptiveParams) -> Self {
        let fingerprint = net.fingerprint();
        let mut a = Self {
            net,
            p,
            theta: prior_theta(),
            cov: [[0.0; N]; N],
            g: IDENTITY,
            applied: IDENTITY,
            reach: 1.0,
            anchor: None,
            prev: None,
            gated: 0,
            last_update_ns: 0,
            updates: 0,
            refused: 0,
            state: state::WAITING,
            fingerprint,
            frame_noise: FrameNoise::default(),
        };
        a.reset();
        a
    }

    fn prior_var(&self, i: usize) -> f64 {
        if i < 9 {
            self.p.prior_std * self.p.prior_std
        } else {
            self.p.target_rate * self.p.target_rate
        }
    }

    /// Back to the trained network: G = I, the prior covariance, no baseline, counts zero.
    pub fn reset(&mut self) {
        self.theta = prior_theta();
        self.cov = [[0.0; N]; N];
        for i in 0..N {
            self.cov[i][i] = self.prior_var(i);
        }
        self.g = IDENTITY;
        self.applied = IDENTITY;
        self.reach = 1.0;
        self.anchor = None;
        self.prev = None;
        self.gated = 0;
        self.last_update_ns = 0;
        self.frame_noise.reset();
        self.updates = 0;
        self.refused = 0;
        self.state = state::WAITING;
    }

    /// The trained network (without the correction).
    pub fn network(&self) -> &Mlp {
        &self.net
    }

    /// The correction G in force (the estimate through the dead band).
    pub fn gain(&self) -> Mat3 {
        self.applied
    }

    /// The estimate Ĝ itself, before the dead band.
    pub fn estimate(&self) -> Mat3 {
        self.g
    }

    /// The parameters.
    pub fn params(&self) -> &AdaptiveParams {
        &self.p
    }

    /// What status shows.
    pub fn status(&self) -> AdaptiveStatus {
        let mut gain = [0.0; 9];
        for r in 0..3 {
            gain[3 * r..3 * r + 3].copy_from_slice(&self.applied[r]);
        }
        AdaptiveStatus {
            correction: mat3::frobenius(&mat3::add_scaled(&self.applied, &IDENTITY, -1.0)),
            gain,
            updates: self.updates,
            refused: self.refused,
            state: self.state,
            fingerprint: self.fingerprint,
        }
    }

    /// a = G f(s, V, ΔV), with the network's training range in force (`mapping.extrapolation`).
    /// With `mapping.plan_reach = "ray"` (the default) a plan beyond the box is extrapolated
    /// along its ray as for the plain network ([`Mlp::evaluate_plan`]). With `"box"`: a plan
    /// beyond the network's box of ΔV (one [`Self::plan_scale`] let through, on a plant
    /// where G shrinks the output) is extrapolated along its ray: f(0) + (f(βΔV) − f(0))/β, β
    /// the factor that brings it into the box. Only where the reach is above 1: a plan that
    /// [`Self::plan_scale`] brought to the box's edge reads a β a rounding below 1, and the
    /// extrapolation's rounding then differed from the plain network's (measured: a noisy
    /// Lissajous run 1.14 × the network's RMS with G = I throughout, the same run exactly
    /// the network's without).
    #[inline]
    pub fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        if self.net.plan_reach() == PlanReach::Ray {
            let f = self.net.evaluate_plan(s, v, dv);
            return mat3::mul_vec(&self.applied, f);
        }
        let beta = self.net.accel_scale(s, dv);
        let f = if self.reach > 1.0 && beta < 1.0 && beta > 0.0 {
            self.net.evaluate_along_ray(s, v, dv, beta)
        } else {
            self.net.evaluate(s, v, dv)
        };
        mat3::mul_vec(&self.applied, f)
    }

    /// The factor that keeps a planned feature acceleration within what the network covers: the
    /// network's box of ΔV ([`Mlp::accel_scale`]) stretched by 1/σ_max(G) where G shrinks the
    /// output (a shorter stick: the same hand acceleration moves the image further), so that the
    /// hand may accelerate as far as the box allows on the trained plant; the box itself where
    /// G does not shrink (the trained mount: the plain network's scaling, exactly). 1 with
    /// `mapping.plan_reach = "ray"`: [`Self::map`] extrapolates along the ray instead.
    pub fn plan_scale(&self, s: V3, dv: V3) -> f64 {
        if self.net.plan_reach() == PlanReach::Ray {
            return 1.0;
        }
        let beta = self.net.accel_scale(s, dv);
        if beta >= 1.0 {
            return 1.0;
        }
        (beta * self.reach).min(1.0)
    }

    /// Sets what becomes of a plan beyond the network's box of ΔV (`mapping.plan_reach`).
    pub fn set_plan_reach(&mut self, r: PlanReach) {
        self.net.set_plan_reach(r);
    }

    /// True while what it learns may still be wrong on a moving object: the first-difference
    /// model (`object_accel` = 0), whose G drifts with the object's motion; the loop then keeps
    /// its configured gains (`InverseMapping::learns_online`).
    pub fn learns_online(&self) -> bool {
        self.p.object_accel <= 0.0
    }

    /// The network's inputs outside its training range at the last [`Self::map`].
    pub fn outside(&self) -> u32 {
        self.net.outside()
    }

    /// H = G⁻¹, the first nine entries of θ, row-major.
    fn h(&self) -> Mat3 {
        let t = &self.theta;
        [[t[0], t[1], t[2]], [t[3], t[4], t[5]], [t[6], t[7], t[8]]]
    }
}

#[cfg(test)]
mod tests;

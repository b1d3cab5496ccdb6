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
//! the loop may be sped up for it ([`AdaptiveNetwork::learns_online`] false). Where G shrinks
//! the output, the plan may reach beyond the network's box of ΔV by 1/σ_max(G)
//! ([`AdaptiveNetwork::plan_scale`], [`AdaptiveNetwork::map`]). `docs/method.md` §11.
//!
//! **Dead band.** The trained network is not exactly the plant's Jacobian even where it was
//! trained, and on Fig. 5(b)'s motion its small errors happen to track better than the exact
//! Jacobian (`docs/results.md`). The correction applied is the estimate shrunk toward I by
//! `deadband` in ‖·‖_F: an estimate within it leaves the network alone, a mount change is
//! applied less that much (the disturbance feed-forward absorbs the rest, as it does the
//! network's own error).
//!
//! Nothing here allocates: the state is fixed-size arrays, the network's buffers are reused.

use super::mat3::{self, Mat3, IDENTITY};
use super::Observation;
use crate::network::Mlp;
use handeye_contract::vec3::{is_finite, norm, sub, V3};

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

#[derive(Debug, Clone, Copy)]
struct Anchor {
    t: u64,
    s: V3,
    v: V3,
    q: V3,
}

/// How an update is gated: the innovation gate, and the factors on the measurement variance
/// tried in turn until the updated G lies within the bounds (a full step toward a large
/// rotation can pass through a singular H; a smaller one does not). One factor: refused
/// outright over the gate (the first-difference model).
#[derive(Debug, Clone, Copy)]
struct Gate {
    nis: f64,
    inflate: &'static [f64],
}

/// A closed baseline of the second-difference identification: its duration, feature change
/// and hand displacement, and the time it ended.
#[derive(Debug, Clone, Copy)]
struct Segment {
    end: u64,
    dt: f64,
    ds: V3,
    dq: V3,
}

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
    /// A plan beyond the network's box of ΔV (one [`Self::plan_scale`] let through, on a plant
    /// where G shrinks the output) is extrapolated along its ray: f(0) + (f(βΔV) − f(0))/β, β
    /// the factor that brings it into the box.
    #[inline]
    pub fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        let beta = self.net.accel_scale(s, dv);
        let f = if beta < 1.0 && beta > 0.0 {
            let f0 = self.net.evaluate(s, v, [0.0; 3]);
            let fc = self
                .net
                .evaluate(s, v, [dv[0] * beta, dv[1] * beta, dv[2] * beta]);
            [0, 1, 2].map(|i| f0[i] + (fc[i] - f0[i]) / beta)
        } else {
            self.net.evaluate(s, v, dv)
        };
        mat3::mul_vec(&self.applied, f)
    }

    /// The factor that keeps a planned feature acceleration within what the network covers: the
    /// network's box of ΔV ([`Mlp::accel_scale`]) stretched by 1/σ_max(G) where G shrinks the
    /// output (a shorter stick: the same hand acceleration moves the image further), so that the
    /// hand may accelerate as far as the box allows on the trained plant; the box itself where
    /// G does not shrink (the trained mount: the plain network's scaling, exactly).
    pub fn plan_scale(&self, s: V3, dv: V3) -> f64 {
        let beta = self.net.accel_scale(s, dv);
        if beta >= 1.0 {
            return 1.0;
        }
        (beta * self.reach).min(1.0)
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

    /// Sees a tracked frame: starts, extends or closes a baseline; closing one updates G.
    pub fn observe(&mut self, o: &Observation) {
        let here = Anchor {
            t: o.time_ns,
            s: o.s,
            v: o.v,
            q: o.hand_pos,
        };
        if o.first || o.gap || !is_finite(o.s) || !is_finite(o.v) || !is_finite(o.hand_pos) {
            self.state = state::FROZEN_GAP;
            self.prev = None;
            self.anchor = (!o.first && is_finite(o.s) && is_finite(o.hand_pos)).then_some(here);
            return;
        }
        if o.sigma.is_nan() || o.sigma > self.p.max_sigma {
            self.state = state::FROZEN_UNCERTAIN;
            self.anchor = None;
            self.prev = None;
            return;
        }
        let Some(a) = self.anchor else {
            self.anchor = Some(here);
            self.state = state::WAITING;
            return;
        };
        if self.p.object_accel > 0.0 {
            self.observe_second(&a, &here, o.noise);
            return;
        }
        let dq = sub(o.hand_pos, a.q);
        let dt = o.time_ns.saturating_sub(a.t) as f64 * 1e-9;
        let ds = sub(o.s, a.s);
        if norm(dq) < self.p.min_motion_m {
            if dt > self.p.max_baseline_s {
                self.anchor = Some(here);
            }
            self.state = state::WAITING;
            return;
        }
        let mid = |x: V3, y: V3| {
            [
                0.5 * (x[0] + y[0]),
                0.5 * (x[1] + y[1]),
                0.5 * (x[2] + y[2]),
            ]
        };
        let nj = self.net.dv_jacobian(mid(a.s, o.s), mid(a.v, o.v));
        let Some(m) = mat3::inverse(&nj) else {
            self.anchor = Some(here);
            self.refused += 1;
            self.state = state::REFUSED;
            return;
        };
        // Excitation, judged on the measured feature change: the image must move relative to
        // the hand, by the equivalent of min_relative_m (a hand that follows the object sees
        // Δs ≈ 0 whatever G is; judged on the model's prediction instead, a b that has not yet
        // caught up with the object lets such baselines through, unit test
        // `a_hand_tracking_an_accelerating_object_does_not_move_the_correction`), and by
        // MIN_SNR above the camera noise.
        let snr: f64 = (0..3)
            .map(|i| ds[i] * ds[i] / (2.0 * o.noise[i] * o.noise[i] + 1e-30))
            .sum();
        let relative = norm(mat3::mul_vec(&self.g, mat3::mul_vec(&nj, ds)));
        if relative < self.p.min_relative_m || snr < MIN_SNR {
            if dt > self.p.max_baseline_s {
                self.anchor = Some(here);
            }
            self.state = state::WAITING;
            return;
        }
        self.anchor = Some(here);
        if dt <= 0.0 || dt > self.p.max_baseline_s {
            self.state = state::WAITING;
            return;
        }
        self.relax(o.time_ns);
        if self.update(&m, dq, dt, ds, o.noise) {
            self.updates += 1;
            self.state = state::LEARNED;
        } else {
            self.refused += 1;
            self.state = state::REFUSED;
        }
    }

    /// The second-difference identification (`object_accel` > 0). A baseline closes once the
    /// hand has moved `min_motion_m`, or after `max_baseline_s`, and never before the camera
    /// noise on its velocity, √2σ/Δt, is below the object's possible change of velocity over
    /// it (Δt ≥ (√2σ/a_obj)^½). Two consecutive baselines give the change of feature velocity
    /// ΔV_s = N⁻¹ H ΔV_q + (b̄₂ − b̄₁): the object's mean velocity b̄ cancels but for its
    /// change, bounded by a_obj·T (T the pair's mean duration) and taken as noise.
    fn observe_second(&mut self, a: &Anchor, here: &Anchor, noise: V3) {
        let dt = here.t.saturating_sub(a.t) as f64 * 1e-9;
        let dq = sub(here.q, a.q);
        let sig = noise[0].max(noise[1]).max(noise[2]);
        let min_dt = (std::f64::consts::SQRT_2 * sig / self.p.object_accel).sqrt();
        self.state = state::WAITING;
        if dt <= 0.0 || dt < min_dt {
            return;
        }
        let seg = Segment {
            end: here.t,
            dt,
            ds: sub(here.s, a.s),
            dq,
        };
        self.anchor = Some(*here);
        let prev = self.prev.replace(seg);
        let Some(p) = prev else {
            return;
        };
        if p.end != a.t {
            return;
        }
        let dvs = [0, 1, 2].map(|i| seg.ds[i] / seg.dt - p.ds[i] / p.dt);
        let dvq = [0, 1, 2].map(|i| seg.dq[i] / seg.dt - p.dq[i] / p.dt);
        let nj = self.net.dv_jacobian(a.s, a.v);
        let Some(m) = mat3::inverse(&nj) else {
            self.refused += 1;
            self.state = state::REFUSED;
            return;
        };
        let t = 0.5 * (seg.dt + p.dt);
        let obj = self.p.object_accel * t;
        let w = 1.0 / (seg.dt * seg.dt) + 1.0 / (p.dt * p.dt) + (1.0 / seg.dt + 1.0 / p.dt).powi(2);
        let var = [0, 1, 2].map(|i| noise[i] * noise[i] * w + obj * obj);
        // Excitation: the feature motion the hand's change of velocity induces (the current
        // model's N⁻¹ H ΔV_q) must stand out of the object's and the camera's.
        let h = self.h();
        let pred = mat3::mul_vec(&m, mat3::mul_vec(&h, dvq));
        let snr: f64 = (0..3).map(|i| pred[i] * pred[i] / var[i]).sum();
        if snr < self.p.min_snr {
            return;
        }
        self.relax(here.t);
        let gate = Gate {
            nis: self.p.max_nis,
            inflate: &[1.0, 4.0, 16.0, 64.0],
        };
        let ok = self.update_with(&m, dvq, 0.0, dvs, var, gate);
        if ok {
            self.updates += 1;
            self.state = state::LEARNED;
        } else {
            self.refused += 1;
            self.state = state::REFUSED;
        }
    }

    fn h(&self) -> Mat3 {
        let t = &self.theta;
        [[t[0], t[1], t[2]], [t[3], t[4], t[5]], [t[6], t[7], t[8]]]
    }

    /// The time update: H relaxes toward I and its covariance toward the prior (time constant
    /// `recall_time_s`); b is a random walk.
    fn relax(&mut self, now_ns: u64) {
        let tau = if self.last_update_ns == 0 {
            0.0
        } else {
            now_ns.saturating_sub(self.last_update_ns) as f64 * 1e-9
        };
        self.last_update_ns = now_ns;
        if tau <= 0.0 {
            return;
        }
        let k = (-tau / self.p.recall_time_s).exp();
        let prior = prior_theta();
        for i in 0..9 {
            self.theta[i] = prior[i] + k * (self.theta[i] - prior[i]);
        }
        // Rows and columns of H scale by k; the H block gains (1 − k²) of the prior variance.
        for i in 0..N {
            for j in 0..N {
                let f = (if i < 9 { k } else { 1.0 }) * (if j < 9 { k } else { 1.0 });
                self.cov[i][j] *= f;
            }
        }
        for i in 0..N {
            self.cov[i][i] += if i < 9 {
                (1.0 - k * k) * self.prior_var(i)
            } else {
                self.p.target_accel * self.p.target_accel * tau
            };
        }
        // b's variance never exceeds its prior (a bounded random walk).
        for i in 9..N {
            if self.cov[i][i] > self.prior_var(i) {
                let f = (self.prior_var(i) / self.cov[i][i]).sqrt();
                for j in 0..N {
                    self.cov[i][j] *= f;
                    self.cov[j][i] *= f;
                }
            }
        }
    }

    /// The measurement update with Δs = C θ; false (and nothing changed) when refused.
    fn update(&mut self, m: &Mat3, dq: V3, dt: f64, ds: V3, noise: V3) -> bool {
        let var = [0, 1, 2].map(|i| 2.0 * noise[i] * noise[i]);
        let gate = Gate {
            nis: NIS_GATE,
            inflate: &[1.0],
        };
        self.update_with(m, dq, dt, ds, var, gate)
    }

    /// The measurement update with Δs = C θ and the measurement variance `var` (plus the
    /// model error), gated by `gate`; false (and nothing changed) when refused.
    fn update_with(&mut self, m: &Mat3, dq: V3, dt: f64, ds: V3, var: V3, gate: Gate) -> bool {
        let Gate {
            nis: nis_gate,
            inflate,
        } = gate;
        // C[i][3j + k] = M[i][j] Δq[k]; C[i][9 + i] = Δt.
        let mut c = [[0.0; N]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    c[i][3 * j + k] = m[i][j] * dq[k];
                }
            }
            c[i][9 + i] = dt;
        }
        let mut pred = [0.0; 3];
        for i in 0..3 {
            pred[i] = (0..N).map(|j| c[i][j] * self.theta[j]).sum();
        }
        let nu = sub(ds, pred);
        // P Cᵀ (N×3) and S = C P Cᵀ + R (3×3).
        let mut pct = [[0.0; 3]; N];
        for i in 0..N {
            for r in 0..3 {
                pct[i][r] = (0..N).map(|j| self.cov[i][j] * c[r][j]).sum();
            }
        }
        let mut s: Mat3 = [[0.0; 3]; 3];
        for r in 0..3 {
            for q in 0..3 {
                s[r][q] = (0..N).map(|i| c[r][i] * pct[i][q]).sum();
            }
        }
        let mut rv = [0.0; 3];
        for r in 0..3 {
            let e = self.p.model_error * ds[r];
            rv[r] = var[r] + e * e + 1e-24;
        }
        let mut s0 = s;
        for r in 0..3 {
            s0[r][r] += rv[r];
        }
        let Some(si) = mat3::inverse(&s0) else {
            return false;
        };
        let nis: f64 = (0..3)
            .map(|r| nu[r] * (0..3).map(|q| si[r][q] * nu[q]).sum::<f64>())
            .sum();
        if nis.is_nan() {
            return false;
        }
        if nis > nis_gate {
            // One implausible pair is the object (the onset of its motion); the model wrong
            // pair after pair is the plant (a change larger than the prior expects): after
            // GATE_PERSISTENCE refusals in a row, the next is admitted with its variance
            // inflated by NIS/gate (the first-difference model refuses every one).
            if inflate.len() == 1 || self.gated < GATE_PERSISTENCE {
                self.gated = self.gated.saturating_add(1);
                return false;
            }
            let f = nis / nis_gate;
            for v in rv.iter_mut() {
                *v *= f;
            }
        }
        let mut accepted = None;
        for f in inflate {
            let mut sf = s;
            for r in 0..3 {
                sf[r][r] += f * rv[r];
            }
            let Some(si) = mat3::inverse(&sf) else {
                return false;
            };
            // K = P Cᵀ S⁻¹ (N×3).
            let mut k = [[0.0; 3]; N];
            for i in 0..N {
                for r in 0..3 {
                    k[i][r] = (0..3).map(|q| pct[i][q] * si[q][r]).sum();
                }
            }
            let mut theta = self.theta;
            for i in 0..N {
                theta[i] += (0..3).map(|r| k[i][r] * nu[r]).sum::<f64>();
            }
            let h = [
                [theta[0], theta[1], theta[2]],
                [theta[3], theta[4], theta[5]],
                [theta[6], theta[7], theta[8]],
            ];
            if !theta.iter().all(|x| x.is_finite()) || mat3::det(&h) <= 0.0 {
                continue;
            }
            let Some(g) = mat3::inverse(&h) else {
                continue;
            };
            let dist = mat3::frobenius(&mat3::add_scaled(&g, &IDENTITY, -1.0));
            if dist.is_nan()
                || dist > self.p.max_correction
                || mat3::conditioning(&g) < self.p.min_conditioning
            {
                continue;
            }
            accepted = Some((k, theta, g, dist));
            break;
        }
        let Some((k, theta, g, dist)) = accepted else {
            return false;
        };
        self.gated = 0;
        // P ← P − K (P Cᵀ)ᵀ, symmetrised.
        for i in 0..N {
            for j in 0..N {
                self.cov[i][j] -= (0..3).map(|r| k[i][r] * pct[j][r]).sum::<f64>();
            }
        }
        for i in 0..N {
            for j in 0..i {
                let v = 0.5 * (self.cov[i][j] + self.cov[j][i]);
                self.cov[i][j] = v;
                self.cov[j][i] = v;
            }
            if self.cov[i][i].is_nan() || self.cov[i][i] <= 0.0 {
                self.cov[i][i] = 1e-12;
            }
        }
        self.theta = theta;
        self.g = g;
        let k = if dist > self.p.deadband {
            1.0 - self.p.deadband / dist
        } else {
            0.0
        };
        self.applied = mat3::add_scaled(&IDENTITY, &mat3::add_scaled(&g, &IDENTITY, -1.0), k);
        self.reach = 1.0 / largest_singular_value(&self.applied).max(1e-3);
        self.reach = self.reach.clamp(1.0, 1e3);
        true
    }
}

/// σ_max of a 3×3 matrix: the square root of the largest eigenvalue of AᵀA, by power
/// iteration (a few steps: the bound on the plan needs no more).
fn largest_singular_value(a: &Mat3) -> f64 {
    let ata = mat3::mat_mul(&mat3::transpose(a), a);
    let mut x = [1.0, 0.7, 0.4];
    let mut lam = 0.0;
    for _ in 0..30 {
        let y = mat3::mul_vec(&ata, x);
        let n = norm(y);
        if !(n > 0.0 && n.is_finite()) {
            return 0.0;
        }
        lam = n / norm(x);
        x = [y[0] / n, y[1] / n, y[2] / n];
    }
    lam.sqrt()
}

#[cfg(test)]
mod tests;

//! The network's training range: the box of inputs (s, V, ΔV) it was trained on, stored in the
//! weights file, and what the forward pass does outside it (`mapping.extrapolation`,
//! `docs/method.md` §4, "Beyond the training range").
//!
//! A tanh network outside its training box returns whatever its saturated units add up to: its
//! implied Jacobian there is not the plant's, and the loop either crawls or chatters. The
//! geometry of the features gives a better guess. With x = X/Z, y = Y/Z and z the stick's image
//! length (∝ 1/Z), the interaction relation at a depth Z' is the one at Z with its rows scaled
//! by (k, k, k²), k = Z/Z' = z'/z. So outside the box the network is evaluated at the nearest
//! point of the box, s_c, with V and ΔV rescaled to that depth: f(s_c, D⁻¹V, D⁻¹ΔV), with
//! D = diag(k, k, k²) and k = z / z_c. Within the box it is the plain network, bit for bit.

use super::{Mlp, INPUTS};
use serde::{Deserialize, Serialize};

/// The per-input box of the training samples, in the network's input units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRange {
    /// Smallest value of each input (x, y, z, u, v, w, Δu, Δv, Δw) over the samples trained on.
    pub min: [f64; INPUTS],
    /// Largest value of each input over the samples trained on.
    pub max: [f64; INPUTS],
}

impl TrainingRange {
    /// The box of `inputs` (each row one sample's 9 inputs); `None` without a finite sample.
    pub fn of<'a>(inputs: impl IntoIterator<Item = &'a [f64; INPUTS]>) -> Option<Self> {
        let mut r = Self {
            min: [f64::INFINITY; INPUTS],
            max: [f64::NEG_INFINITY; INPUTS],
        };
        let mut any = false;
        for x in inputs {
            if x.iter().all(|v| v.is_finite()) {
                any = true;
                for i in 0..INPUTS {
                    r.min[i] = r.min[i].min(x[i]);
                    r.max[i] = r.max[i].max(x[i]);
                }
            }
        }
        any.then_some(r)
    }

    /// Why the range is unusable (index and reason), if it is.
    pub fn problem(&self) -> Option<(usize, &'static str)> {
        for i in 0..INPUTS {
            if !self.min[i].is_finite() || !self.max[i].is_finite() {
                return Some((i, "not finite"));
            }
            if self.min[i] > self.max[i] {
                return Some((i, "min is above max"));
            }
        }
        None
    }

    /// Bit i set when input i lies outside [min_i, max_i] (a non-finite input counts as outside).
    #[inline]
    pub fn outside(&self, s: [f64; 3], v: [f64; 3], dv: [f64; 3]) -> u32 {
        let mut bits = 0;
        for i in 0..3 {
            for (j, x) in [(i, s[i]), (3 + i, v[i]), (6 + i, dv[i])] {
                if !(x >= self.min[j] && x <= self.max[j]) {
                    bits |= 1 << j;
                }
            }
        }
        bits
    }

    /// The nearest point of the box's s part to `s`.
    #[inline]
    pub fn clamp_s(&self, s: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| s[i].clamp(self.min[i], self.max[i]))
    }
}

/// What the forward pass does with inputs outside the training range (`mapping.extrapolation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Extrapolation {
    /// The plain network, whatever its inputs (the paper's).
    Off,
    /// s is clamped to the box; V and ΔV are passed as they are.
    Clamp,
    /// s is clamped to the box and V, ΔV are rescaled to the clamped depth (module docs).
    #[default]
    ScaleDepth,
}

/// What becomes of a planned feature acceleration beyond the box of trained ones
/// (`mapping.plan_reach`; `docs/method.md` §3, "The loop's bandwidth").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanReach {
    /// The plan is scaled down, direction kept, into the box ([`Mlp::accel_scale`]; before
    /// session 15).
    Box,
    /// The network is extrapolated linearly along the plan's ray from the box's edge:
    /// f(0) + (f(βΔV) − f(0))/β ([`Mlp::evaluate_plan`]); the arm's acceleration limit bounds
    /// the command.
    #[default]
    Ray,
}

impl PlanReach {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::Ray => "ray",
        }
    }
}

impl Extrapolation {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Clamp => "clamp",
            Self::ScaleDepth => "scale-depth",
        }
    }
}

/// Bit of [`Mlp::outside`] set when the weights carry no training range (so nothing is known).
pub const RANGE_UNKNOWN: u32 = handeye_contract::ipc::extrapolating::RANGE_UNKNOWN;

impl Mlp {
    /// Sets what the forward pass of [`Mlp::evaluate`] does outside the training range.
    pub fn set_extrapolation(&mut self, e: Extrapolation) {
        self.extrapolation = e;
    }

    /// Sets what becomes of a plan beyond the box of trained accelerations.
    pub fn set_plan_reach(&mut self, r: PlanReach) {
        self.plan_reach = r;
    }

    /// What becomes of a plan beyond the box of trained accelerations.
    pub fn plan_reach(&self) -> PlanReach {
        self.plan_reach
    }

    /// The factor a plan is scaled by before [`Mlp::evaluate_plan`]: [`Mlp::accel_scale`]
    /// with [`PlanReach::Box`], 1 with [`PlanReach::Ray`] (the ray is extrapolated instead).
    #[inline]
    pub fn plan_scale(&self, s: [f64; 3], dv: [f64; 3]) -> f64 {
        match self.plan_reach {
            PlanReach::Box => self.accel_scale(s, dv),
            PlanReach::Ray => 1.0,
        }
    }

    /// f(s, V, ΔV) for a plan: with [`PlanReach::Ray`] a ΔV beyond the box of trained
    /// accelerations is extrapolated along its ray, f(0) + (f(βΔV) − f(0))/β with β the
    /// factor that brings it to the box's edge ([`Mlp::accel_scale`]). For a translating
    /// camera the end-effector acceleration is affine in the feature acceleration
    /// (`docs/method.md` §11), so the secant is the network's own slope; a tanh network
    /// evaluated beyond its box is not. Otherwise [`Mlp::evaluate`]. [`Mlp::outside`] names
    /// the plan's inputs beyond the box either way. Allocation-free.
    #[inline]
    pub fn evaluate_plan(&mut self, s: [f64; 3], v: [f64; 3], dv: [f64; 3]) -> [f64; 3] {
        if self.plan_reach == PlanReach::Ray {
            let beta = self.accel_scale(s, dv);
            if beta < 1.0 && beta > 0.0 {
                let f = self.evaluate_along_ray(s, v, dv, beta);
                if let Some(r) = self.range {
                    self.outside = r.outside(s, v, dv);
                }
                return f;
            }
        }
        self.evaluate(s, v, dv)
    }

    /// f(0) + (f(βΔV) − f(0))/β: the network along the ray of `dv`, extrapolated linearly
    /// from the point β·ΔV (β in (0, 1), inside the box). Allocation-free.
    #[inline]
    pub fn evaluate_along_ray(
        &mut self,
        s: [f64; 3],
        v: [f64; 3],
        dv: [f64; 3],
        beta: f64,
    ) -> [f64; 3] {
        let f0 = self.evaluate(s, v, [0.0; 3]);
        let fc = self.evaluate(s, v, [dv[0] * beta, dv[1] * beta, dv[2] * beta]);
        [0, 1, 2].map(|i| f0[i] + (fc[i] - f0[i]) / beta)
    }

    /// Which inputs of the last [`Mlp::evaluate`] lay outside the training range: bit i for
    /// input i (x, y, z, u, v, w, Δu, Δv, Δw), [`RANGE_UNKNOWN`] when the weights carry none.
    pub fn outside(&self) -> u32 {
        self.outside
    }

    /// ΔT_h = f(s, V, ΔV) with the training range in force (module docs). Allocation-free.
    #[inline]
    pub fn evaluate(&mut self, s: [f64; 3], v: [f64; 3], dv: [f64; 3]) -> [f64; 3] {
        let Some(r) = self.range else {
            self.outside = RANGE_UNKNOWN;
            return self.forward(s, v, dv);
        };
        self.outside = r.outside(s, v, dv);
        if self.outside & 0b111 == 0 || self.extrapolation == Extrapolation::Off {
            return self.forward(s, v, dv);
        }
        let sc = r.clamp_s(s);
        // Depth scaling needs a positive z on both sides (z is the stick's image length).
        if self.extrapolation == Extrapolation::Clamp || !(s[2] > 0.0 && sc[2] > 0.0) {
            return self.forward(sc, v, dv);
        }
        let k = s[2] / sc[2];
        let d = [1.0 / k, 1.0 / k, 1.0 / (k * k)];
        let scaled = |x: [f64; 3]| [x[0] * d[0], x[1] * d[1], x[2] * d[2]];
        self.forward(sc, scaled(v), scaled(dv))
    }
}

impl Mlp {
    /// The largest factor β in (0, 1] that brings the planned feature acceleration `dv` into the
    /// box of ΔV the network was trained on, as [`Mlp::evaluate`] would see it at `s` (after the
    /// depth scaling of `mapping.extrapolation`). 1 without a range, with `extrapolation = "off"`
    /// (the paper's plain network), inside the box, and on an axis whose trained interval does
    /// not contain 0. Allocation-free.
    #[inline]
    pub fn accel_scale(&self, s: [f64; 3], dv: [f64; 3]) -> f64 {
        let Some(r) = self
            .range
            .filter(|_| self.extrapolation != Extrapolation::Off)
        else {
            return 1.0;
        };
        let mut d = [1.0; 3];
        if self.extrapolation == Extrapolation::ScaleDepth {
            let sc = r.clamp_s(s);
            if s[2] > 0.0 && sc[2] > 0.0 && sc != s {
                let k = s[2] / sc[2];
                d = [1.0 / k, 1.0 / k, 1.0 / (k * k)];
            }
        }
        let mut beta: f64 = 1.0;
        for i in 0..3 {
            let (lo, hi) = (r.min[6 + i], r.max[6 + i]);
            let x = dv[i] * d[i];
            if lo < 0.0 && hi > 0.0 && x.is_finite() {
                if x > hi {
                    beta = beta.min(hi / x);
                } else if x < lo {
                    beta = beta.min(lo / x);
                }
            }
        }
        beta
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn linear() -> Mlp {
        // A network that is (nearly) linear in ΔV: ΔT_h ≈ c · ΔV through small tanh arguments.
        diagonal_in_dv(1e-3, 1e3)
    }

    /// ΔT_h_i = w_out · tanh(w_in · ΔV_i): each output axis from its own ΔV axis alone.
    fn diagonal_in_dv(w_in: f64, w_out: f64) -> Mlp {
        let mut w1 = DMatrix::zeros(3, INPUTS);
        let mut w2 = DMatrix::zeros(3, 3);
        for i in 0..3 {
            w1[(i, 6 + i)] = w_in;
            w2[(i, i)] = w_out;
        }
        Mlp::from_parts(
            DVector::zeros(INPUTS),
            DVector::from_element(INPUTS, 1.0),
            DVector::zeros(3),
            DVector::from_element(3, 1.0),
            w1,
            DVector::zeros(3),
            w2,
            DVector::zeros(3),
        )
    }

    fn unit_box() -> TrainingRange {
        let mut r = TrainingRange {
            min: [-1.0; INPUTS],
            max: [1.0; INPUTS],
        };
        r.min[2] = 0.1;
        r.max[2] = 0.2;
        r
    }

    #[test]
    fn the_box_of_samples_and_its_bits() {
        let a = [0.0, 1.0, 0.1, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0];
        let b = [1.0, -1.0, 0.2, 3.0, 0.0, 0.0, 2.0, 0.0, 0.0];
        let nan = [f64::NAN; INPUTS];
        let r = TrainingRange::of([&a, &nan, &b]).unwrap();
        assert_eq!(r.min[0], 0.0);
        assert_eq!(r.max[3], 3.0);
        assert_eq!(r.min[6], -2.0);
        assert_eq!(r.problem(), None);
        assert_eq!(r.outside([0.5, 0.0, 0.15], [0.0; 3], [0.0; 3]), 0);
        assert_eq!(
            r.outside([1.5, 0.0, 0.3], [0.0, 0.1, 0.0], [f64::NAN, 0.0, 0.0]),
            1 | 4 | 1 << 4 | 1 << 6
        );
        assert!(TrainingRange::of([&nan]).is_none());
    }

    #[test]
    fn a_bad_range_names_the_input() {
        let mut r = unit_box();
        r.min[4] = 2.0;
        assert_eq!(r.problem(), Some((4, "min is above max")));
        let mut r = unit_box();
        r.max[8] = f64::NAN;
        assert_eq!(r.problem(), Some((8, "not finite")));
    }

    #[test]
    fn inside_the_box_it_is_the_plain_network_bit_for_bit() {
        let mut m = linear();
        let plain = m.forward([0.1, 0.2, 0.15], [0.3; 3], [0.4, -0.5, 0.6]);
        m.range = Some(unit_box());
        let ranged = m.evaluate([0.1, 0.2, 0.15], [0.3; 3], [0.4, -0.5, 0.6]);
        assert_eq!(plain, ranged);
        assert_eq!(m.outside(), 0);
    }

    #[test]
    fn without_a_range_it_is_the_plain_network_and_says_so() {
        let mut m = linear();
        let plain = m.forward([0.1, 0.2, 3.0], [0.3; 3], [0.4, -0.5, 0.6]);
        assert_eq!(
            m.evaluate([0.1, 0.2, 3.0], [0.3; 3], [0.4, -0.5, 0.6]),
            plain
        );
        assert_eq!(m.outside(), RANGE_UNKNOWN);
    }

    #[test]
    fn twice_as_deep_as_the_box_asks_for_twice_and_four_times_the_acceleration() {
        let mut m = linear();
        m.range = Some(unit_box());
        let dv = [0.01, -0.02, 0.003];
        let inside = m.evaluate([0.0, 0.0, 0.15], [0.0; 3], dv);
        // z = 0.05 is below the box; its nearest z is 0.1, so k = 0.5: twice as deep.
        let deep = m.evaluate([0.0, 0.0, 0.05], [0.0; 3], dv);
        assert_eq!(m.outside(), 4);
        for (i, f) in [2.0, 2.0, 4.0].iter().enumerate() {
            let ratio = deep[i] / inside[i];
            assert!(
                (ratio - f).abs() < 1e-3 * f,
                "axis {i}: {ratio} against {f}"
            );
        }
        m.set_extrapolation(Extrapolation::Clamp);
        let clamped = m.evaluate([0.0, 0.0, 0.05], [0.0; 3], dv);
        for i in 0..3 {
            assert!((clamped[i] / inside[i] - 1.0).abs() < 1e-3);
        }
        m.set_extrapolation(Extrapolation::Off);
        assert_eq!(
            m.evaluate([0.0, 0.0, 0.05], [0.0; 3], dv),
            m.forward([0.0, 0.0, 0.05], [0.0; 3], dv)
        );
    }

    #[test]
    fn a_plan_beyond_the_trained_accelerations_is_scaled_into_them() {
        let mut m = linear();
        assert_eq!(m.accel_scale([0.0, 0.0, 0.15], [5.0; 3]), 1.0, "no range");
        m.range = Some(unit_box());
        let s = [0.0, 0.0, 0.15];
        assert_eq!(m.accel_scale(s, [0.5, -0.9, 0.2]), 1.0, "inside");
        // Δu = 4 is 4× beyond its bound 1; Δv = −2 twice: the whole vector is scaled by 1/4.
        assert_eq!(m.accel_scale(s, [4.0, -2.0, 0.0]), 0.25);
        // At twice the box's depth the network sees ΔV · (2, 2, 4) after the depth scaling.
        assert_eq!(m.accel_scale([0.0, 0.0, 0.05], [0.0, 0.0, 0.2]), 1.0);
        assert_eq!(m.accel_scale([0.0, 0.0, 0.05], [0.0, 0.0, 0.5]), 0.5);
        // An axis whose trained interval does not contain 0 cannot be reached by scaling.
        let mut r = unit_box();
        r.min[6] = 0.5;
        m.range = Some(r);
        assert_eq!(m.accel_scale(s, [0.1, 0.0, 0.0]), 1.0);
        m.range = Some(unit_box());
        m.set_extrapolation(Extrapolation::Off);
        assert_eq!(
            m.accel_scale(s, [4.0, -2.0, 0.0]),
            1.0,
            "the paper's plain network"
        );
    }

    #[test]
    fn a_plan_beyond_the_box_is_extrapolated_along_its_ray() {
        // A network that saturates: ΔT_h = tanh(ΔV) per axis, trained on ΔV within ±1.
        let mut m = diagonal_in_dv(1.0, 1.0);
        m.range = Some(unit_box());
        let s = [0.0, 0.0, 0.15];
        let inside = [0.5, -0.9, 0.2];
        let beyond = [4.0, -2.0, 0.0];
        assert_eq!(m.plan_reach(), PlanReach::Ray, "the default");
        m.set_plan_reach(PlanReach::Box);
        assert_eq!(m.plan_scale(s, beyond), 0.25, "scaled into the box");
        assert_eq!(
            m.evaluate_plan(s, [0.0; 3], beyond),
            m.evaluate(s, [0.0; 3], beyond)
        );
        m.set_plan_reach(PlanReach::Ray);
        assert_eq!(m.plan_scale(s, beyond), 1.0, "not scaled: extrapolated");
        // Inside the box: the plain network, bit for bit.
        let plain = m.evaluate(s, [0.0; 3], inside);
        assert_eq!(m.evaluate_plan(s, [0.0; 3], inside), plain);
        // Beyond it: f(0) + (f(βΔV) − f(0))/β, β = 1/4 brings ΔV to the box's edge; the plain
        // network saturates there instead (tanh 4 ≈ 1, against 4 · tanh 1 ≈ 3.05).
        let ray = m.evaluate_plan(s, [0.0; 3], beyond);
        assert!((ray[0] - 4.0 * 1f64.tanh()).abs() < 1e-12, "{ray:?}");
        assert!((ray[1] + 4.0 * 0.5f64.tanh()).abs() < 1e-12, "{ray:?}");
        assert_eq!(ray[2], 0.0);
        assert!(m.forward(s, [0.0; 3], beyond)[0] < 1.0);
        // Status still names the plan's inputs beyond the box (Δu, Δv).
        assert_eq!(m.outside(), 0b011 << 6);
        // An axis of ΔV the box cannot scale to (its interval excludes 0) is left as it is.
        let mut r = unit_box();
        r.min[6] = 0.5;
        m.range = Some(r);
        assert_eq!(
            m.evaluate_plan(s, [0.0; 3], [0.1, 0.0, 0.0]),
            m.evaluate(s, [0.0; 3], [0.1, 0.0, 0.0])
        );
    }

    #[test]
    fn extrapolation_names() {
        for r in [PlanReach::Box, PlanReach::Ray] {
            let text = serde_json::to_string(&r).unwrap();
            assert_eq!(text, format!("\"{}\"", r.name()));
        }
        for e in [
            Extrapolation::Off,
            Extrapolation::Clamp,
            Extrapolation::ScaleDepth,
        ] {
            let text = serde_json::to_string(&e).unwrap();
            assert_eq!(text, format!("\"{}\"", e.name()));
        }
    }
}

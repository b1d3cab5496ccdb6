//! The Kalman filter of θ = [vec H; b] (H = G⁻¹, b the object's feature motion): the time
//! update (`relax`: H back toward the trained network, b a random walk), and
//! the measurement update (`update`, `update_with`): the innovation gate, the factors on the
//! measurement variance tried in turn until the updated G lies within the bounds (the partial
//! steps), the covariance update, and the applied correction through the significance shrink
//! (`shrink.rs`) and the dead band with the plan's reach (1/σ_max of G, [`largest_singular_value`]).

use super::mat3::{self, Mat3, IDENTITY};
use super::{prior_theta, AdaptiveNetwork, GATE_PERSISTENCE, N, NIS_GATE};
use handeye_contract::vec3::{norm, sub, V3};

/// How an update is gated: the innovation gate, and the factors on the measurement variance
/// tried in turn until the updated G lies within the bounds (a full step toward a large
/// rotation can pass through a singular H; a smaller one does not). One factor: refused
/// outright over the gate (the first-difference model).
#[derive(Debug, Clone, Copy)]
pub(super) struct Gate {
    pub(super) nis: f64,
    pub(super) inflate: &'static [f64],
}

/// P Cᵀ, N×3.
type PCt = [[f64; 3]; N];

/// A step of the measurement update that lies within the bounds: the gain K, the updated θ,
/// its Ĝ = H⁻¹ and ‖Ĝ − I‖_F.
struct Step {
    k: PCt,
    theta: [f64; N],
    g: Mat3,
    dist: f64,
}

impl AdaptiveNetwork {
    /// The time update: H relaxes toward I and its covariance toward the prior (time constant
    /// `recall_time_s`); b is a random walk.
    pub(super) fn relax(&mut self, now_ns: u64) {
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
    pub(super) fn update(&mut self, m: &Mat3, dq: V3, dt: f64, ds: V3, noise: V3) -> bool {
        let var = [0, 1, 2].map(|i| 2.0 * noise[i] * noise[i]);
        let gate = Gate {
            nis: NIS_GATE,
            inflate: &[1.0],
        };
        self.update_with(m, dq, dt, ds, var, gate)
    }

    /// The measurement update with Δs = C θ and the measurement variance `var` (plus the
    /// model error), gated by `gate`; false (and nothing changed) when refused.
    pub(super) fn update_with(
        &mut self,
        m: &Mat3,
        dq: V3,
        dt: f64,
        ds: V3,
        var: V3,
        gate: Gate,
    ) -> bool {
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
        let Some(step) = self.bounded_step(&s, &rv, &pct, nu, inflate) else {
            return false;
        };
        self.gated = 0;
        self.accept(step, &pct);
        true
    }

    /// The partial steps: with the measurement variance `rv` scaled by each factor of `inflate`
    /// in turn (S = C P Cᵀ + f R, `s` = C P Cᵀ), the first step K ν whose θ is finite and whose
    /// G = H⁻¹ lies within the bounds (det H > 0, ‖G − I‖_F ≤ `max_correction`, conditioning ≥
    /// `min_conditioning`). None when none does, or when an S is singular.
    fn bounded_step(&self, s: &Mat3, rv: &V3, pct: &PCt, nu: V3, inflate: &[f64]) -> Option<Step> {
        for f in inflate {
            let mut sf = *s;
            for r in 0..3 {
                sf[r][r] += f * rv[r];
            }
            let si = mat3::inverse(&sf)?;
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
            return Some(Step { k, theta, g, dist });
        }
        None
    }

    /// Takes an accepted step: the covariance update P ← P − K (P Cᵀ)ᵀ (symmetrised, its
    /// diagonal kept positive), θ and Ĝ, and the correction applied through the dead band with
    /// the plan's reach.
    fn accept(&mut self, step: Step, pct: &PCt) {
        let Step { k, theta, g, dist } = step;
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
        let k = if self.p.shrink {
            k * super::shrink::james_stein(&self.theta, &self.cov)
        } else {
            k
        };
        self.applied = mat3::add_scaled(&IDENTITY, &mat3::add_scaled(&g, &IDENTITY, -1.0), k);
        self.reach = 1.0 / largest_singular_value(&self.applied).max(1e-3);
        self.reach = self.reach.clamp(1.0, 1e3);
    }
}

/// σ_max of a 3×3 matrix: the square root of the largest eigenvalue of AᵀA, by power
/// iteration (a few steps: the bound on the plan needs no more).
pub(super) fn largest_singular_value(a: &Mat3) -> f64 {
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

//! The significance of the correction: how much of Ĥ − I its own posterior says is there.
//!
//! Each pair of baselines is a 3-dimensional measurement of the 9 entries of H, and under
//! camera noise a few pairs move Ĥ by what their noise says (measured: two pairs on the
//! trained mount with a 0.5 px camera, ‖Ĝ − I‖_F = 0.38). The positive-part James–Stein
//! estimator shrinks a Gaussian estimate of p ≥ 3 means toward a prior point by
//! max(0, 1 − (p − 2)/χ²), χ² = δᵀ P⁻¹ δ its distance from the point in its own covariance: it
//! dominates the estimate itself in total squared error, leaves alone what stands far out of
//! its uncertainty (a mount change, or the network's own small error on a noise-free camera,
//! where χ² runs into the thousands) and takes back what does not. Here δ = vec(Ĥ − I) and P
//! the 9×9 block of θ's covariance.

use super::{prior_theta, Cov, N};

/// The number of shrunk entries (H's).
const P: usize = 9;

/// The factor on Ĝ − I: max(0, 1 − 7/χ²); 0 when the covariance of H is not positive
/// definite or χ² is not a number.
pub(super) fn james_stein(theta: &[f64; N], cov: &Cov) -> f64 {
    let prior = prior_theta();
    // Cholesky of P_H (lower), then χ² = ‖L⁻¹ δ‖².
    let mut l = [[0.0; P]; P];
    for i in 0..P {
        for j in 0..=i {
            let mut v = cov[i][j];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(v > 0.0 && v.is_finite()) {
                    return 0.0;
                }
                l[i][i] = v.sqrt();
            } else {
                l[i][j] = v / l[j][j];
            }
        }
    }
    let mut y = [0.0; P];
    let mut chi2 = 0.0;
    for i in 0..P {
        let mut v = theta[i] - prior[i];
        for k in 0..i {
            v -= l[i][k] * y[k];
        }
        y[i] = v / l[i][i];
        chi2 += y[i] * y[i];
    }
    if chi2.is_nan() || chi2 <= 0.0 {
        return 0.0;
    }
    (1.0 - (P as f64 - 2.0) / chi2).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(v: f64) -> Cov {
        let mut c = [[0.0; N]; N];
        for (i, row) in c.iter_mut().enumerate() {
            row[i] = v;
        }
        c
    }

    #[test]
    fn a_correction_within_its_uncertainty_is_not_applied() {
        let mut t = prior_theta();
        // One σ on three entries: χ² = 3 < 7.
        for i in [0, 4, 8] {
            t[i] += 0.1;
        }
        assert_eq!(james_stein(&t, &diag(0.01)), 0.0);
    }

    #[test]
    fn a_correction_far_out_of_its_uncertainty_is_applied_nearly_whole() {
        let mut t = prior_theta();
        t[1] = 1.0;
        t[3] = -1.0;
        // 100 σ on two entries: χ² = 2e4.
        let k = james_stein(&t, &diag(1e-4));
        assert!(k > 0.999 && k < 1.0, "{k}");
    }

    #[test]
    fn a_covariance_that_is_not_positive_definite_applies_nothing() {
        let mut t = prior_theta();
        t[0] = 2.0;
        let mut c = diag(1e-4);
        c[0][1] = 1.0;
        c[1][0] = 1.0;
        assert_eq!(james_stein(&t, &c), 0.0);
        assert_eq!(james_stein(&t, &diag(f64::NAN)), 0.0);
    }
}

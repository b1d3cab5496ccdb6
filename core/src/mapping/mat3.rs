//! Small fixed-size 3×3 linear algebra for the Jacobian-based mappings: products, inverse,
//! determinant and a scale-free conditioning measure. Row-major `[[f64; 3]; 3]` (the same
//! [`Mat3`] as the mount rotation), stack only, no allocation.

pub use crate::config::plant::{mat_mul, rotate as mul_vec, rotate_t as mul_t_vec, Mat3};
use crate::vec3::V3;

/// The identity.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Aᵀ.
pub fn transpose(a: &Mat3) -> Mat3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

/// det(A).
pub fn det(a: &Mat3) -> f64 {
    a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
}

/// Frobenius norm.
pub fn frobenius(a: &Mat3) -> f64 {
    a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt()
}

/// |det A| / (‖A‖_F / √3)³: 1 for a multiple of a rotation, 0 for a singular matrix. A cheap,
/// scale-free stand-in for the inverse condition number.
pub fn conditioning(a: &Mat3) -> f64 {
    let f = frobenius(a) / 3f64.sqrt();
    if f.is_nan() || f <= 0.0 || !f.is_finite() {
        return 0.0;
    }
    (det(a).abs() / (f * f * f)).min(1.0)
}

/// A⁻¹ by the adjugate, or None when A is singular or not finite.
pub fn inverse(a: &Mat3) -> Option<Mat3> {
    let d = det(a);
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    let inv_d = 1.0 / d;
    let m = [
        [
            (a[1][1] * a[2][2] - a[1][2] * a[2][1]) * inv_d,
            (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * inv_d,
            (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * inv_d,
        ],
        [
            (a[1][2] * a[2][0] - a[1][0] * a[2][2]) * inv_d,
            (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * inv_d,
            (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * inv_d,
        ],
        [
            (a[1][0] * a[2][1] - a[1][1] * a[2][0]) * inv_d,
            (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * inv_d,
            (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * inv_d,
        ],
    ];
    m.iter().flatten().all(|x| x.is_finite()).then_some(m)
}

/// a·bᵀ.
pub fn outer(a: V3, b: V3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = a[i] * b[j];
        }
    }
    m
}

/// A + k·B.
pub fn add_scaled(a: &Mat3, b: &Mat3, k: f64) -> Mat3 {
    let mut m = *a;
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += k * b[i][j];
        }
    }
    m
}

/// k·A.
pub fn scale(a: &Mat3, k: f64) -> Mat3 {
    add_scaled(&[[0.0; 3]; 3], a, k)
}

/// Every entry finite.
pub fn is_finite(a: &Mat3) -> bool {
    a.iter().flatten().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_conditioning() {
        let a = [[2.0, 1.0, 0.0], [0.5, 3.0, -1.0], [0.0, 0.2, 1.5]];
        let ai = inverse(&a).unwrap();
        let p = mat_mul(&a, &ai);
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((p[i][j] - want).abs() < 1e-12);
            }
        }
        assert!((conditioning(&scale(&IDENTITY, 7.0)) - 1.0).abs() < 1e-12);
        let sing = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 0.0]];
        assert_eq!(conditioning(&sing), 0.0);
        assert!(inverse(&sing).is_none());
        assert_eq!(transpose(&transpose(&a)), a);
    }
}

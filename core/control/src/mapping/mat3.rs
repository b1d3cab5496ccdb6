//! Small fixed-size 3×3 linear algebra for the Jacobian-based mappings: products, inverse,
//! determinant and a scale-free conditioning measure, and the [`GuardedInverse`] that both
//! Broyden estimators keep of their Jacobian. Row-major `[[f64; 3]; 3]` (the same [`Mat3`] as
//! the mount rotation), stack only, no allocation.

pub use crate::geometry::{mat_mul, rotate as mul_vec, rotate_t as mul_t_vec, Mat3};
use handeye_contract::vec3::V3;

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

/// The inverse of an online Jacobian estimate Ĵ, kept only while Ĵ stays usable: the guard and
/// the solve shared by [`super::broyden`] and [`super::dynamic_broyden`].
///
/// The initial estimate sets a conditioning floor, `min_conditioning` × its own
/// [`conditioning`]; afterwards an updated Ĵ is accepted only if it is invertible (finite, non-zero
/// determinant, finite inverse) and conditioned at least that floor, so Ĵ stays invertible and
/// never much worse conditioned than the exploration found it. A refused Ĵ leaves the inverse as
/// it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardedInverse {
    inv: Mat3,
    floor: f64,
}

impl GuardedInverse {
    /// Before the first estimate: the identity, floor 0.
    pub const UNSET: Self = Self {
        inv: IDENTITY,
        floor: 0.0,
    };

    /// Starts from the initial estimate `j`: sets the floor to `min_conditioning` (in (0, 1]) ×
    /// conditioning(j) and takes `j`. False when `j` cannot start an estimate (singular or not
    /// finite); the inverse is then unchanged.
    pub fn start(&mut self, j: &Mat3, min_conditioning: f64) -> bool {
        self.floor = min_conditioning * conditioning(j);
        self.floor > 0.0 && self.accept(j)
    }

    /// Takes the updated estimate `j` if it is invertible and conditioned at least the floor;
    /// false refuses it (the inverse is unchanged).
    pub fn accept(&mut self, j: &Mat3) -> bool {
        match inverse(j) {
            Some(ji) if conditioning(j) >= self.floor => {
                self.inv = ji;
                true
            }
            _ => false,
        }
    }

    /// The solve a = Ĵ⁻¹ A'.
    pub fn solve(&self, planned: V3) -> V3 {
        mul_vec(&self.inv, planned)
    }

    /// The conditioning floor (0 before the first estimate).
    pub fn floor(&self) -> f64 {
        self.floor
    }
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

    #[test]
    fn the_guard_keeps_an_invertible_well_conditioned_estimate() {
        let j0 = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -0.1]];
        let mut g = GuardedInverse::UNSET;
        assert_eq!(
            g.solve([1.0, 2.0, 3.0]),
            [1.0, 2.0, 3.0],
            "identity before the start"
        );
        assert!(g.start(&j0, 0.5));
        assert!((g.floor() - 0.5 * conditioning(&j0)).abs() < 1e-15);
        let a = g.solve([0.1, 0.2, 0.03]);
        assert!((0..3).all(|i| (mul_vec(&j0, a)[i] - [0.1, 0.2, 0.03][i]).abs() < 1e-12));
        // Better conditioned: taken. Much worse, singular or not finite: refused, inverse kept.
        let better = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -0.5]];
        assert!(g.accept(&better));
        let kept = g;
        let worse = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -0.01]];
        let singular = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 0.0]];
        let nan = [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        for j in [worse, singular, nan] {
            assert!(!g.accept(&j), "{j:?}");
            assert_eq!(g, kept);
        }
        // Exactly at the floor is accepted.
        let mut g = GuardedInverse::UNSET;
        assert!(g.start(&j0, 1.0));
        assert!(g.accept(&j0));
        // A singular or non-finite start is refused.
        for j in [singular, nan, [[0.0; 3]; 3]] {
            let mut g = GuardedInverse::UNSET;
            assert!(!g.start(&j, 0.5), "{j:?}");
            assert_eq!(g.solve([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        }
    }
}

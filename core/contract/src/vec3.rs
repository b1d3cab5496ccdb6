//! Tiny helpers on `[f64; 3]`, the vector type of the wire contract.

/// A 3-vector as it appears on the wire.
pub type V3 = [f64; 3];

/// Component-wise a - b.
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Component-wise a + b.
#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// a * k.
#[inline]
pub fn scale(a: V3, k: f64) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Dot product.
#[inline]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Euclidean norm.
#[inline]
pub fn norm(a: V3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// True when every component is finite.
#[inline]
pub fn is_finite(a: V3) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

/// Scales `a` down so that its norm is at most `limit` (`limit` >= 0); the result's computed
/// norm never exceeds `limit`, not even by rounding.
#[inline]
pub fn clamp_norm(a: V3, limit: f64) -> V3 {
    let n = norm(a);
    if n > limit && n > 0.0 {
        let mut r = scale(a, limit / n);
        // Rounding can leave the norm an ulp or two above the limit: shrink until it is not.
        for _ in 0..8 {
            if norm(r) <= limit {
                return r;
            }
            r = scale(r, 1.0 - 4.0 * f64::EPSILON);
        }
        if norm(r) <= limit {
            r
        } else {
            [0.0; 3]
        }
    } else {
        a
    }
}

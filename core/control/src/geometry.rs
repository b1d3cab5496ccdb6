//! The camera geometry of the plant: the mount-rotation convention, 3×3 rotation algebra and the
//! pinhole projection of the stick ([`StickView`]).
//!
//! It is its own module so that every user agrees on one convention: the plant config validator
//! (which refuses an object that starts out of view, in `handeye-config`), the simulator
//! (`sim-plant`'s `geometry.rs`), the calibrated baselines ([`crate::mapping`]) and the
//! scenario runner's scoring in `handeyectl`. Pure functions on stack values, no allocation.
//!
//! - Mount rotation R = Rz(yaw)·Ry(pitch)·Rx(roll) maps camera-frame vectors into the
//!   end-effector frame; the arm only translates, so that is the base orientation.
//! - Camera centre c = hand + offset.
//! - A base point p projects as p_c = Rᵀ(p − c), x = p_c.x / p_c.z, y = p_c.y / p_c.z (focal
//!   length 1: normalised image units).
//! - The stick runs from p to q = p + L·u, and z = |π(q) − π(p)|.

use handeye_contract::vec3::{self, V3};

/// A 3×3 matrix, row-major: `m[row][col]`.
pub type Mat3 = [[f64; 3]; 3];

/// The camera mount rotation R = Rz(yaw)·Ry(pitch)·Rx(roll), angles in degrees.
///
/// R maps camera-frame vectors into the end-effector frame, which (the arm only translates) has
/// the base frame's orientation. Its columns are the camera's x, y and z (optical) axes expressed
/// in the base frame. The elementary rotations are right-handed and active:
/// - positive roll turns the camera about its x axis so that, from the identity mount, the optical
///   axis tilts from base +z toward base −y;
/// - positive pitch turns it about y so that the optical axis tilts from +z toward base +x;
/// - positive yaw turns it about z, x axis toward base +y.
pub fn mount_rotation(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Mat3 {
    let (sr, cr) = roll_deg.to_radians().sin_cos();
    let (sp, cp) = pitch_deg.to_radians().sin_cos();
    let (sy, cy) = yaw_deg.to_radians().sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
    let ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
    let rz = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    mat_mul(&rz, &mat_mul(&ry, &rx))
}

/// Matrix product a·b.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    m
}

/// R·v.
pub fn rotate(r: &Mat3, v: V3) -> V3 {
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

/// Rᵀ·v (the inverse rotation, for an orthonormal R).
pub fn rotate_t(r: &Mat3, v: V3) -> V3 {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// What the camera sees of the stick: the pinhole projection of both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StickView {
    /// Normalised image x of the feature point (p_c.x / p_c.z).
    pub x: f64,
    /// Normalised image y of the feature point (p_c.y / p_c.z).
    pub y: f64,
    /// Stick length in the image, |π(q) − π(p)|, normalised units.
    pub z: f64,
    /// Depth of the feature point along the optical axis, m (negative: behind the camera).
    pub depth: f64,
    /// Depth of the stick's other end, m.
    pub end_depth: f64,
}

impl StickView {
    /// Projects the stick from feature point `p` to end `q` (base frame, m) into a camera with
    /// mount rotation `r` and centre `c` (base frame, m). Focal length 1, so x, y are normalised
    /// image coordinates. Values may be infinite or NaN when a depth is zero; check
    /// [`StickView::is_valid`].
    pub fn project(r: &Mat3, c: V3, p: V3, q: V3) -> Self {
        let pc = rotate_t(r, vec3::sub(p, c));
        let qc = rotate_t(r, vec3::sub(q, c));
        let (px, py) = (pc[0] / pc[2], pc[1] / pc[2]);
        let (qx, qy) = (qc[0] / qc[2], qc[1] / qc[2]);
        Self {
            x: px,
            y: py,
            z: (qx - px).hypot(qy - py),
            depth: pc[2],
            end_depth: qc[2],
        }
    }

    /// A measurement is valid when both ends lie at least `min_depth` in front of the camera and
    /// the feature point lies within `fov_half_width` in |x| and |y|.
    pub fn is_valid(&self, min_depth: f64, fov_half_width: f64) -> bool {
        self.depth >= min_depth
            && self.end_depth >= min_depth
            && self.x.abs() <= fov_half_width
            && self.y.abs() <= fov_half_width
            && self.z.is_finite()
    }

    /// The feature vector `[x, y, z]`.
    pub fn feature(&self) -> V3 {
        [self.x, self.y, self.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn close(a: V3, b: V3) -> bool {
        (0..3).all(|i| near(a[i], b[i]))
    }

    #[test]
    fn rotation_is_orthonormal_and_right_handed() {
        for (r, p, y) in [
            (30.0, 20.0, 0.0),
            (30.0, 20.0, -15.0),
            (0.0, -20.0, 0.0),
            (-75.0, 140.0, 33.0),
        ] {
            let m = mount_rotation(r, p, y);
            let mt = [
                [m[0][0], m[1][0], m[2][0]],
                [m[0][1], m[1][1], m[2][1]],
                [m[0][2], m[1][2], m[2][2]],
            ];
            let mtm = mat_mul(&mt, &m);
            for (i, row) in mtm.iter().enumerate() {
                for (j, x) in row.iter().enumerate() {
                    assert!(near(*x, if i == j { 1.0 } else { 0.0 }));
                }
            }
            // det = +1: x × y = z for the columns.
            let (cx, cy, cz) = (mt[0], mt[1], mt[2]);
            let cross = [
                cx[1] * cy[2] - cx[2] * cy[1],
                cx[2] * cy[0] - cx[0] * cy[2],
                cx[0] * cy[1] - cx[1] * cy[0],
            ];
            assert!(close(cross, cz));
            let v = [0.3, -0.2, 0.9];
            assert!(close(rotate_t(&m, rotate(&m, v)), v));
        }
    }

    #[test]
    fn sign_conventions() {
        let (s, c) = 30f64.to_radians().sin_cos();
        // Positive roll: optical axis from +z toward -y.
        let z = rotate(&mount_rotation(30.0, 0.0, 0.0), [0.0, 0.0, 1.0]);
        assert!(close(z, [0.0, -s, c]), "{z:?}");
        // Positive pitch: optical axis toward +x.
        let z = rotate(&mount_rotation(0.0, 30.0, 0.0), [0.0, 0.0, 1.0]);
        assert!(close(z, [s, 0.0, c]), "{z:?}");
        // Positive yaw: camera x toward +y.
        let x = rotate(&mount_rotation(0.0, 0.0, 30.0), [1.0, 0.0, 0.0]);
        assert!(close(x, [c, s, 0.0]), "{x:?}");
        // Order R = Rz·Ry·Rx (roll applied first): Rx(90°) sends camera y to +z, then Ry(90°)
        // sends +z to +x.
        let y = rotate(&mount_rotation(90.0, 90.0, 0.0), [0.0, 1.0, 0.0]);
        assert!(close(y, [1.0, 0.0, 0.0]), "{y:?}");
    }

    #[test]
    fn projection_and_validity() {
        let r = mount_rotation(0.0, 0.0, 0.0);
        // Point (0.2, -0.4, 2.0), stick to (0.7, -0.4, 2.0): x = 0.1, y = -0.2, z = 0.25.
        let v = StickView::project(&r, [0.0; 3], [0.2, -0.4, 2.0], [0.7, -0.4, 2.0]);
        assert!(close(v.feature(), [0.1, -0.2, 0.25]), "{v:?}");
        assert!(near(v.depth, 2.0) && near(v.end_depth, 2.0));
        assert!(v.is_valid(0.05, 1.0));
        assert!(!v.is_valid(2.5, 1.0), "nearer than min_depth");
        assert!(!v.is_valid(0.05, 0.15), "outside the field of view");
        let behind = StickView::project(&r, [0.0; 3], [0.0, 0.0, -1.0], [0.0, 0.1, -1.0]);
        assert!(!behind.is_valid(0.05, 1.0));
        let at_centre = StickView::project(&r, [0.0; 3], [0.0; 3], [0.0, 0.1, 0.0]);
        assert!(!at_centre.is_valid(0.05, 1.0));
    }
}

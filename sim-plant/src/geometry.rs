//! The camera model of the simulated plant: where the eye-in-hand camera is and what it sees.
//!
//! The paper's camera is mounted on the end-effector at an attitude unknown to the controller
//! (roll 30°, pitch 20°) and measures a stick-shaped object: the image position (x, y) of the
//! stick's feature point and the stick's length z in the image. This module turns the true hand
//! and object positions into that feature vector, or into "invalid" when the camera cannot see
//! the object.
//!
//! The rotation convention and the projection themselves live in [`handeye_control::geometry`]
//! (the config validator needs them to refuse an object that starts out of view), so this
//! module only binds them to a validated configuration:
//!
//! - mount rotation R = Rz(yaw)·Ry(pitch)·Rx(roll) maps camera-frame vectors into the
//!   end-effector frame; the arm only translates, so that is the base orientation;
//! - camera centre c = hand + offset;
//! - a base point p projects as p_c = Rᵀ(p − c), x = p_c.x / p_c.z, y = p_c.y / p_c.z;
//! - the stick runs from p to q = p + L·u, and z = |π(q) − π(p)|.
//!
//! Sign conventions: positive roll tilts the optical axis (camera +z) from base +z toward base −y;
//! positive pitch tilts it toward base +x; positive yaw turns the camera x axis toward base +y.

use handeye_config::plant::{CameraConfig, ObjectConfig};
use handeye_contract::vec3::{self, V3};
use handeye_control::geometry::{Mat3, StickView};

/// The true state the camera looks at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    /// Hand (end-effector) position, m, base frame.
    pub hand: V3,
    /// Object feature-point position, m, base frame.
    pub object: V3,
}

/// The camera's fixed geometry: mount, offset, stick and validity limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    /// Mount rotation R (camera → end-effector frame).
    pub rotation: Mat3,
    /// Camera centre relative to the hand, m.
    pub offset: V3,
    /// Stick length L, m.
    pub stick_length: f64,
    /// Unit stick direction u, base frame.
    pub stick_direction: V3,
    /// Nearest valid depth, m.
    pub min_depth: f64,
    /// Field-of-view half-width, normalised units.
    pub fov_half_width: f64,
}

impl Geometry {
    /// The geometry of a validated configuration.
    pub fn new(camera: &CameraConfig, object: &ObjectConfig) -> Self {
        Self {
            rotation: camera.rotation,
            offset: camera.offset,
            stick_length: object.stick_length,
            stick_direction: object.stick_direction,
            min_depth: camera.min_depth,
            fov_half_width: camera.fov_half_width,
        }
    }

    /// The full projection of both stick ends (valid or not).
    pub fn view(&self, scene: &Scene) -> StickView {
        let c = vec3::add(scene.hand, self.offset);
        let q = vec3::add(
            scene.object,
            vec3::scale(self.stick_direction, self.stick_length),
        );
        StickView::project(&self.rotation, c, scene.object, q)
    }

    /// The feature `[x, y, z]` the camera measures, or `None` when the frame is invalid (either
    /// stick end nearer than `min_depth` or behind the camera, or the feature point outside the
    /// field of view).
    pub fn project(&self, scene: &Scene) -> Option<[f64; 3]> {
        let v = self.view(scene);
        v.is_valid(self.min_depth, self.fov_half_width)
            .then(|| v.feature())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_control::geometry::{mount_rotation, rotate};

    fn identity_geometry(stick_direction: V3, stick_length: f64) -> Geometry {
        Geometry {
            rotation: mount_rotation(0.0, 0.0, 0.0),
            offset: [0.0; 3],
            stick_length,
            stick_direction,
            min_depth: 0.05,
            fov_half_width: 1.0,
        }
    }

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn identity_mount_hand_computed() {
        let g = identity_geometry([0.0, 1.0, 0.0], 0.1);
        let s = Scene {
            hand: [0.0; 3],
            object: [0.1, 0.2, 1.0],
        };
        let f = g.project(&s).unwrap();
        assert!(
            near(f[0], 0.1) && near(f[1], 0.2) && near(f[2], 0.1),
            "{f:?}"
        );
    }

    #[test]
    fn depth_scales_the_image() {
        // Point (0.2, -0.4, 2.0), stick along x of length 0.5: q = (0.7, -0.4, 2.0).
        // x = 0.1, y = -0.2, z = |(0.35, -0.2) - (0.1, -0.2)| = 0.25.
        let g = identity_geometry([1.0, 0.0, 0.0], 0.5);
        let f = g
            .project(&Scene {
                hand: [0.0; 3],
                object: [0.2, -0.4, 2.0],
            })
            .unwrap();
        assert!(
            near(f[0], 0.1) && near(f[1], -0.2) && near(f[2], 0.25),
            "{f:?}"
        );
        // A stick along the optical axis: p = (0.5, 0, 1), q = (0.5, 0, 2): z = 0.5 - 0.25.
        let g = identity_geometry([0.0, 0.0, 1.0], 1.0);
        let f = g
            .project(&Scene {
                hand: [0.0; 3],
                object: [0.5, 0.0, 1.0],
            })
            .unwrap();
        assert!(near(f[2], 0.25), "{f:?}");
    }

    #[test]
    fn hand_and_offset_translate_the_camera() {
        let mut g = identity_geometry([0.0, 1.0, 0.0], 0.1);
        g.offset = [0.0, 0.0, -0.5];
        // Camera centre = (0.1, 0.2, 0.5); object at (0.2, 0.3, 1.0): p_c = (0.1, 0.1, 0.5).
        let f = g
            .project(&Scene {
                hand: [0.1, 0.2, 1.0],
                object: [0.2, 0.3, 1.0],
            })
            .unwrap();
        assert!(
            near(f[0], 0.2) && near(f[1], 0.2) && near(f[2], 0.2),
            "{f:?}"
        );
    }

    // The rotation convention itself is tested in `handeye_control::geometry`.

    #[test]
    fn a_rotated_camera_sees_its_own_axis_at_the_centre() {
        let r = mount_rotation(30.0, 20.0, 0.0);
        let g = Geometry {
            rotation: r,
            ..identity_geometry(rotate(&r, [0.0, 1.0, 0.0]), 0.1)
        };
        let f = g
            .project(&Scene {
                hand: [0.3, -0.1, 0.2],
                object: vec3::add([0.3, -0.1, 0.2], rotate(&r, [0.0, 0.0, 1.0])),
            })
            .unwrap();
        assert!(
            near(f[0], 0.0) && near(f[1], 0.0) && near(f[2], 0.1),
            "{f:?}"
        );
    }

    #[test]
    fn invalid_frames() {
        let g = identity_geometry([0.0, 1.0, 0.0], 0.1);
        let at = |object| {
            g.project(&Scene {
                hand: [0.0; 3],
                object,
            })
        };
        assert!(at([0.0, 0.0, -1.0]).is_none(), "behind");
        assert!(at([0.0, 0.0, 0.0]).is_none(), "at the centre");
        assert!(at([0.0, 0.0, 0.04]).is_none(), "nearer than min_depth");
        assert!(at([1.01, 0.0, 1.0]).is_none(), "x out of view");
        assert!(at([0.0, -1.01, 1.0]).is_none(), "y out of view");
        assert!(at([1.0, -1.0, 1.0]).is_some(), "edge of view is valid");
        // The other stick end behind the camera invalidates the frame.
        let g = identity_geometry([0.0, 0.0, -1.0], 1.0);
        assert!(g
            .project(&Scene {
                hand: [0.0; 3],
                object: [0.0, 0.0, 0.5]
            })
            .is_none());
    }
}

"""The camera on the hand and the stick it looks at: what a frame measures.

The camera is mounted on the hand at an attitude the controller never learns. Its mount rotation
R = Rz(yaw) . Ry(pitch) . Rx(roll) turns camera-frame vectors into the hand frame; the arm only
translates, so that is the base frame's orientation. R's columns are the camera's x, y and
optical (z) axes seen from the base frame. A base-frame point p is seen at

    p_cam = R^T (p - centre),    x = p_cam.x / p_cam.z,    y = p_cam.y / p_cam.z

(a pinhole with focal length 1: normalised image coordinates). The feature vector is
[x, y, z] where (x, y) is the image of the stick's feature point and z the length of the
stick's image, the distance between the images of its two ends, in the same units.

Everything is plain Python floats in 3-tuples; no numpy.
"""

import math

#: The paper's mount (degrees). Changing the mount does not move the object (below).
DEFAULT_ROLL_DEG = 30.0
DEFAULT_PITCH_DEG = 20.0
DEFAULT_YAW_DEG = 0.0
#: Distance of the default object from the start pose along the default optical axis, m.
DEFAULT_STANDOFF_M = 1.0
#: Stick length, m.
DEFAULT_STICK_LENGTH_M = 0.1
#: A feature point with |x| or |y| beyond this is out of view: the frame is INVALID.
DEFAULT_FOV_HALF_WIDTH = 1.0
#: A stick end nearer than this (m), or behind the camera, makes the frame INVALID.
DEFAULT_MIN_DEPTH_M = 0.05


def _elementary(axis: int, angle_deg: float):
    """The right-handed active rotation by ``angle_deg`` about base axis ``axis`` (0, 1, 2)."""
    c = math.cos(math.radians(angle_deg))
    s = math.sin(math.radians(angle_deg))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]  # the plane the rotation turns, i -> j
    m = [[1.0 if r == k else 0.0 for k in range(3)] for r in range(3)]
    m[i][i] = c
    m[j][j] = c
    m[i][j] = -s
    m[j][i] = s
    return m


def _product(a, b):
    return [[sum(a[r][k] * b[k][c] for k in range(3)) for c in range(3)] for r in range(3)]


def mount_rotation(roll_deg: float, pitch_deg: float, yaw_deg: float):
    """R = Rz(yaw) . Ry(pitch) . Rx(roll) as a tuple of rows (roll is applied first)."""
    r = _product(_elementary(2, yaw_deg), _product(_elementary(1, pitch_deg), _elementary(0, roll_deg)))
    return tuple(tuple(row) for row in r)


def apply(r, v):
    """R . v"""
    return tuple(r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2] for i in range(3))


def apply_transposed(r, v):
    """R^T . v (the inverse of an orthonormal R)."""
    return tuple(r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2] for i in range(3))


def default_object_home():
    """The default feature point: 1 m along the default mount's optical axis from the start pose
    (the origin), i.e. R_default . [0, 0, 1]. A plain base-frame point."""
    r = mount_rotation(DEFAULT_ROLL_DEG, DEFAULT_PITCH_DEG, DEFAULT_YAW_DEG)
    return apply(r, (0.0, 0.0, DEFAULT_STANDOFF_M))


def default_stick_direction():
    """The default stick direction: the default camera's image y axis, R_default . [0, 1, 0]."""
    r = mount_rotation(DEFAULT_ROLL_DEG, DEFAULT_PITCH_DEG, DEFAULT_YAW_DEG)
    return apply(r, (0.0, 1.0, 0.0))


class Camera:
    """A pinhole camera rigidly mounted on the hand, looking at a straight stick."""

    def __init__(
        self,
        roll_deg=DEFAULT_ROLL_DEG,
        pitch_deg=DEFAULT_PITCH_DEG,
        yaw_deg=DEFAULT_YAW_DEG,
        offset=(0.0, 0.0, 0.0),
        stick_length=DEFAULT_STICK_LENGTH_M,
        stick_direction=None,
        fov_half_width=DEFAULT_FOV_HALF_WIDTH,
        min_depth=DEFAULT_MIN_DEPTH_M,
    ):
        self.rotation = mount_rotation(roll_deg, pitch_deg, yaw_deg)
        self.offset = tuple(offset)
        d = default_stick_direction() if stick_direction is None else tuple(stick_direction)
        n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if not n > 0.0:
            raise ValueError("stick direction must not be zero")
        # From the feature point to the stick's other end, base frame.
        self.stick = tuple(stick_length * c / n for c in d)
        self.fov_half_width = fov_half_width
        self.min_depth = min_depth

    def _to_camera(self, hand, point):
        centre = (hand[0] + self.offset[0], hand[1] + self.offset[1], hand[2] + self.offset[2])
        return apply_transposed(self.rotation, (point[0] - centre[0], point[1] - centre[1], point[2] - centre[2]))

    def measure(self, hand, point):
        """The frame taken with the hand at ``hand`` of the stick whose feature point is at
        ``point`` (both base frame, m): ``(valid, (x, y, z))``. Invalid when either stick end is
        nearer than ``min_depth`` or behind the camera, or the feature point lies outside the
        field of view; the feature is then [0, 0, 0]."""
        end = (point[0] + self.stick[0], point[1] + self.stick[1], point[2] + self.stick[2])
        pc = self._to_camera(hand, point)
        qc = self._to_camera(hand, end)
        if pc[2] < self.min_depth or qc[2] < self.min_depth:
            return False, (0.0, 0.0, 0.0)
        x, y = pc[0] / pc[2], pc[1] / pc[2]
        if abs(x) > self.fov_half_width or abs(y) > self.fov_half_width:
            return False, (0.0, 0.0, 0.0)
        length = math.hypot(qc[0] / qc[2] - x, qc[1] / qc[2] - y)
        return True, (x, y, length)


#: Defaults of the image (sim-plant's `camera.focal_px` and `camera.principal_point`).
DEFAULT_FOCAL_PX = 800.0
DEFAULT_PRINCIPAL_POINT = (320.0, 240.0)


class Image:
    """What the camera's detector reports for a measured frame: the normalised feature with
    Gaussian pixel noise, in normalised units or in pixels.

    ``units = "pixels"`` is what a blob or line detector on a real image gives: the origin at the
    image corner, x = f.x + cx, y = f.y + cy, and z = f.z, the stick's length in pixels (f the
    focal length in pixels, (cx, cy) the principal point). ``noise_px`` is the standard deviation
    of the noise added to x, y and z in pixels (sigma / f in normalised units), drawn from its own
    seeded stream, as sim-plant's ``camera.noise_std`` (which is sigma / f). Validity is decided
    before, in normalised units (``Camera.measure``); an invalid frame stays [0, 0, 0].
    """

    def __init__(self, units="normalised", focal_px=DEFAULT_FOCAL_PX,
                 principal_point=DEFAULT_PRINCIPAL_POINT, noise_px=0.0, seed=1):
        import random

        if units not in ("normalised", "pixels"):
            raise ValueError(f"units must be 'normalised' or 'pixels', not {units!r}")
        if not (math.isfinite(focal_px) and focal_px > 0.0):
            raise ValueError(f"the focal length must be > 0 pixels, not {focal_px}")
        if not (math.isfinite(noise_px) and noise_px >= 0.0):
            raise ValueError(f"the noise must be >= 0 pixels, not {noise_px}")
        self.units = units
        self.focal_px = float(focal_px)
        self.principal_point = (float(principal_point[0]), float(principal_point[1]))
        self.noise = noise_px / self.focal_px  # normalised
        self._random = random.Random(seed)

    def output(self, valid, feature):
        """The published feature of a frame that measured ``feature`` (normalised)."""
        if not valid:
            return (0.0, 0.0, 0.0)
        if self.noise > 0.0:
            feature = tuple(c + self._random.gauss(0.0, self.noise) for c in feature)
        if self.units == "normalised":
            return tuple(feature)
        f, (cx, cy) = self.focal_px, self.principal_point
        return (f * feature[0] + cx, f * feature[1] + cy, f * feature[2])


def _self_test():
    """Checks the conventions against hand-computed cases (python3 geometry.py)."""
    near = lambda a, b: all(abs(p - q) < 1e-12 for p, q in zip(a, b))  # noqa: E731
    s30, c30 = math.sin(math.radians(30)), math.cos(math.radians(30))
    # Positive roll tilts the optical axis from +z toward -y; pitch toward +x; yaw turns x to +y.
    assert near(apply(mount_rotation(30, 0, 0), (0, 0, 1)), (0, -s30, c30))
    assert near(apply(mount_rotation(0, 30, 0), (0, 0, 1)), (s30, 0, c30))
    assert near(apply(mount_rotation(0, 0, 30), (1, 0, 0)), (c30, s30, 0))
    # Roll first: Rx(90) sends camera y to +z, then Ry(90) sends +z to +x.
    assert near(apply(mount_rotation(90, 90, 0), (0, 1, 0)), (1, 0, 0))
    # The default object is seen centred at 1 m: [0, 0, 0.1].
    cam = Camera()
    ok, f = cam.measure((0, 0, 0), default_object_home())
    assert ok and near(f, (0, 0, 0.1)), f
    assert near(default_object_home(), (0.29619813272602386, -0.5, 0.8137976813493738))
    # Identity mount: depth scales the image.
    cam = Camera(0, 0, 0, stick_length=0.5, stick_direction=(1, 0, 0))
    ok, f = cam.measure((0, 0, 0), (0.2, -0.4, 2.0))
    assert ok and near(f, (0.1, -0.2, 0.25)), f
    assert not Camera(0, 0, 0).measure((0, 0, 0), (0, 0, -1))[0], "behind"
    assert not Camera(0, 0, 0).measure((0, 0, 0), (1.01, 0, 1))[0], "out of view"
    # Pixels: the default object, centred at 1 m, is seen at the principal point, 80 px long.
    ok, f = Camera().measure((0, 0, 0), default_object_home())
    px = Image("pixels").output(ok, f)
    assert all(abs(a - b) < 1e-9 for a, b in zip(px, (320.0, 240.0, 80.0))), px
    assert Image("pixels", 500.0, (0.0, 0.0)).output(True, (0.1, -0.2, 0.05)) == (50.0, -100.0, 25.0)
    assert Image("pixels").output(False, (0.1, 0.1, 0.1)) == (0.0, 0.0, 0.0), "invalid stays zero"
    # 0.5 px of noise: sample standard deviation within 5 % over 20000 draws, in both units.
    for units, scale in (("pixels", 1.0), ("normalised", 800.0)):
        img = Image(units, noise_px=0.5, seed=3)
        clean = Image(units).output(True, (0.0, 0.0, 0.1))
        d = [img.output(True, (0.0, 0.0, 0.1))[0] - clean[0] for _ in range(20000)]
        sd = math.sqrt(sum(x * x for x in d) / len(d)) * scale
        assert abs(sd - 0.5) < 0.025, (units, sd)
    print("geometry: ok")


if __name__ == "__main__":
    _self_test()

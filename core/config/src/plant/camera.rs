//! `[camera]` of the plant: the raw section, the validated [`CameraConfig`], and its checks.

use super::*;

/// `[camera]`: the camera rigidly mounted on the hand.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawCamera {
    /// Frame rate, Hz; 1 ..= physics.rate_hz. Default 100.0.
    pub rate_hz: f64,
    /// Mount roll (about the camera x axis), degrees; -360 ..= 360. Default 30.0.
    pub roll_deg: f64,
    /// Mount pitch (about y), degrees; -360 ..= 360. Default 20.0.
    pub pitch_deg: f64,
    /// Mount yaw (about z), degrees; -360 ..= 360. Default 0.0.
    pub yaw_deg: f64,
    /// Camera centre relative to the hand, m, in the end-effector frame (= base orientation);
    /// each component -10 ..= 10. Default [0, 0, 0].
    pub offset: [f64; 3],
    /// Capture-to-publish delay, ms; >= 0, < 1000. Default 0.0.
    pub latency_ms: f64,
    /// Standard deviation of Gaussian noise added to x, y and z, normalised image units (for
    /// σ pixels: σ / focal_px; 0.5 px at 800 px is 6.25e-4), whatever `units` is; 0 ..= 10
    /// (0 = no noise). Default 0.0.
    pub noise_std: f64,
    /// Seed of the camera's random streams (same seed, same sequences): the noise, and in
    /// separate streams the frame and latency jitter, drops and bursts, so that enabling one
    /// does not change another's draws. Default 1.
    pub noise_seed: u64,
    /// Half-width of the field of view, normalised image units: a feature point with |x| or |y|
    /// above this is flagged INVALID; > 0, <= 1000. Default 1.0.
    pub fov_half_width: f64,
    /// Nearest measurable depth, m: either stick end closer than this (or behind the camera)
    /// flags the frame INVALID; > 0, <= 100. Default 0.05.
    pub min_depth: f64,
    /// Simulated camera failure: no frames are published after this simulation time, s
    /// (the arm and the ground truth go on); 0 = never. 0 ..= 1e6. Default 0.0.
    pub stop_after_s: f64,
    /// Units of the published features: "normalised" (focal length 1, origin on the optical
    /// axis) or "pixels" (x = focal_px·x + cx, y = focal_px·y + cy, z = focal_px·z: origin at
    /// the image corner, z the stick's length in pixels). Default "normalised".
    pub units: FeatureUnits,
    /// Focal length, pixels: the pixel grid of `quantise` and `units = "pixels"`; > 0,
    /// <= 1e6. Default 800.0.
    pub focal_px: f64,
    /// Principal point [cx, cy], pixels (where the optical axis meets the image); each
    /// -1e6 ..= 1e6. Default [320, 240].
    pub principal_point: [f64; 2],
    /// Round the measured x, y and z to whole pixels (after the noise), as a detector without
    /// sub-pixel interpolation does. Default false.
    pub quantise: bool,
    /// Frame-time jitter, ms: each frame is captured at its nominal time plus a uniform draw
    /// in [-j, +j] (its time stamp is the true capture time); 0 ..= below half the frame period.
    /// Default 0.0.
    pub frame_jitter_ms: f64,
    /// Latency jitter, ms: each frame's capture-to-publish delay is latency_ms plus a uniform
    /// draw in [0, j]; frames are still published in capture order. >= 0, latency_ms + j < 1000.
    /// Default 0.0.
    pub latency_jitter_ms: f64,
    /// Probability that a frame is lost, independently of the others; 0 ..< 1. Default 0.0.
    pub drop_probability: f64,
    /// Probability per frame that a burst of lost frames starts at it; 0 ..< 1. Default 0.0.
    pub burst_probability: f64,
    /// Longest burst, frames: a burst loses a uniformly drawn 1 ..= this many consecutive
    /// frames; 1 ..= 100000. Default 5.
    pub burst_max_frames: u64,
    /// Rolling-shutter readout time, ms (0 = global shutter): the rows are read from the top
    /// (y = -fov_half_width) to the bottom (y = +fov_half_width) over this time, so the feature
    /// point is measured (y + h)/(2h) · rolling_shutter_ms after the frame's time stamp;
    /// 0 ..= below the frame period minus twice frame_jitter_ms. Default 0.0.
    pub rolling_shutter_ms: f64,
    /// Timed camera dropouts: rows [start_s, duration_s] (simulation time, s); no frame whose
    /// nominal capture time lies in [start_s, start_s + duration_s) is published. start in
    /// [0, 1e6], duration in (0, 1e6], at most [`MAX_DROPOUTS`] rows. Default [].
    pub dropouts: Vec<[f64; 2]>,
}

/// Most dropout intervals a camera may have.
pub const MAX_DROPOUTS: usize = 1000;

/// Units of the published features (`camera.units`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FeatureUnits {
    /// Normalised image units: focal length 1, origin on the optical axis.
    #[default]
    Normalised,
    /// Pixels: origin at the image corner (principal point at `principal_point`), z the stick's
    /// length in pixels.
    Pixels,
}

impl FeatureUnits {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Normalised => "normalised",
            Self::Pixels => "pixels",
        }
    }
}

impl Default for RawCamera {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            roll_deg: DEFAULT_ROLL_DEG,
            pitch_deg: DEFAULT_PITCH_DEG,
            yaw_deg: DEFAULT_YAW_DEG,
            offset: [0.0; 3],
            latency_ms: 0.0,
            noise_std: 0.0,
            noise_seed: 1,
            fov_half_width: 1.0,
            min_depth: 0.05,
            stop_after_s: 0.0,
            units: FeatureUnits::Normalised,
            focal_px: 800.0,
            principal_point: [320.0, 240.0],
            quantise: false,
            frame_jitter_ms: 0.0,
            latency_jitter_ms: 0.0,
            drop_probability: 0.0,
            burst_probability: 0.0,
            burst_max_frames: 5,
            rolling_shutter_ms: 0.0,
            dropouts: Vec::new(),
        }
    }
}

/// Validated `[camera]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Mount roll, degrees.
    pub roll_deg: f64,
    /// Mount pitch, degrees.
    pub pitch_deg: f64,
    /// Mount yaw, degrees.
    pub yaw_deg: f64,
    /// The mount rotation R (camera frame → end-effector/base frame), see [`mount_rotation`].
    pub rotation: Mat3,
    /// Camera centre relative to the hand, m.
    pub offset: V3,
    /// Capture-to-publish delay, ms.
    pub latency_ms: f64,
    /// Noise standard deviation, normalised units.
    pub noise_std: f64,
    /// Noise seed.
    pub noise_seed: u64,
    /// Field-of-view half-width, normalised units.
    pub fov_half_width: f64,
    /// Minimum depth, m.
    pub min_depth: f64,
    /// No frames after this simulation time, s (0 = never).
    pub stop_after_s: f64,
    /// Units of the published features.
    pub units: FeatureUnits,
    /// Focal length, px.
    pub focal_px: f64,
    /// Principal point [cx, cy], px.
    pub principal_point: [f64; 2],
    /// Round x, y, z to whole pixels.
    pub quantise: bool,
    /// Frame-time jitter half-width, ms.
    pub frame_jitter_ms: f64,
    /// Latency jitter, ms (added, uniform in [0, this]).
    pub latency_jitter_ms: f64,
    /// Probability of an independent frame loss.
    pub drop_probability: f64,
    /// Probability per frame that a burst starts.
    pub burst_probability: f64,
    /// Longest burst, frames.
    pub burst_max_frames: u64,
    /// Rolling-shutter readout time, ms.
    pub rolling_shutter_ms: f64,
    /// Dropouts [start_s, duration_s].
    pub dropouts: Vec<[f64; 2]>,
}

impl CameraConfig {
    /// Capture-to-publish delay, s.
    pub fn latency_s(&self) -> f64 {
        self.latency_ms / 1000.0
    }

    /// A normalised feature [x, y, z] in the published units: unchanged for
    /// [`FeatureUnits::Normalised`], [f·x + cx, f·y + cy, f·z] for [`FeatureUnits::Pixels`].
    pub fn to_output_units(&self, f: V3) -> V3 {
        match self.units {
            FeatureUnits::Normalised => f,
            FeatureUnits::Pixels => {
                let (k, [cx, cy]) = (self.focal_px, self.principal_point);
                [k * f[0] + cx, k * f[1] + cy, k * f[2]]
            }
        }
    }

    /// A normalised feature rounded to whole pixels of the `focal_px`/`principal_point` grid
    /// (x and y to the nearest pixel centre, z to the nearest whole length), still normalised.
    pub fn quantised(&self, f: V3) -> V3 {
        let (k, [cx, cy]) = (self.focal_px, self.principal_point);
        [
            ((k * f[0] + cx).round() - cx) / k,
            ((k * f[1] + cy).round() - cy) / k,
            (k * f[2]).round() / k,
        ]
    }

    /// True when a frame captured at simulation time `t_s` falls in a dropout interval.
    pub fn in_dropout(&self, t_s: f64) -> bool {
        self.dropouts
            .iter()
            .any(|&[start, len]| t_s >= start && t_s < start + len)
    }

    /// True when every imperfection beyond noise and latency is off (the camera of the
    /// paper's scenarios).
    pub fn is_ideal_timing(&self) -> bool {
        self.frame_jitter_ms == 0.0
            && self.latency_jitter_ms == 0.0
            && self.drop_probability == 0.0
            && self.burst_probability == 0.0
            && self.rolling_shutter_ms == 0.0
            && self.dropouts.is_empty()
    }
}

impl CameraConfig {
    /// What the camera sees with the hand at `hand` and the stick's feature point at `point`.
    pub fn view(&self, hand: V3, point: V3, object: &ObjectConfig) -> StickView {
        let c = vec3::add(hand, self.offset);
        let q = vec3::add(
            point,
            vec3::scale(object.stick_direction, object.stick_length),
        );
        StickView::project(&self.rotation, c, point, q)
    }
}

impl RawCamera {
    /// Validates `[camera]`; `physics_rate` bounds the frame rate.
    pub(super) fn validate(
        &self,
        c: &Check,
        physics_rate: f64,
    ) -> Result<CameraConfig, ConfigError> {
        let k = self;
        let cam_rate = c.range("camera.rate_hz", k.rate_hz, 1.0, physics_rate)?;
        let roll_deg = c.range("camera.roll_deg", k.roll_deg, -360.0, 360.0)?;
        let pitch_deg = c.range("camera.pitch_deg", k.pitch_deg, -360.0, 360.0)?;
        let yaw_deg = c.range("camera.yaw_deg", k.yaw_deg, -360.0, 360.0)?;
        let latency_ms = c.range("camera.latency_ms", k.latency_ms, 0.0, 1000.0)?;
        if latency_ms >= 1000.0 {
            return Err(c.err(
                "camera.latency_ms",
                format!("{latency_ms} must be below 1000"),
            ));
        }
        let camera = CameraConfig {
            rate_hz: cam_rate,
            roll_deg,
            pitch_deg,
            yaw_deg,
            rotation: mount_rotation(roll_deg, pitch_deg, yaw_deg),
            offset: c.vec3("camera.offset", k.offset, -10.0, 10.0)?,
            latency_ms,
            noise_std: c.range("camera.noise_std", k.noise_std, 0.0, 10.0)?,
            noise_seed: k.noise_seed,
            fov_half_width: c.positive("camera.fov_half_width", k.fov_half_width, 1000.0)?,
            min_depth: c.positive("camera.min_depth", k.min_depth, 100.0)?,
            stop_after_s: c.range("camera.stop_after_s", k.stop_after_s, 0.0, 1e6)?,
            units: k.units,
            focal_px: c.positive("camera.focal_px", k.focal_px, 1e6)?,
            principal_point: [
                c.range("camera.principal_point[0]", k.principal_point[0], -1e6, 1e6)?,
                c.range("camera.principal_point[1]", k.principal_point[1], -1e6, 1e6)?,
            ],
            quantise: k.quantise,
            frame_jitter_ms: 0.0,
            latency_jitter_ms: 0.0,
            drop_probability: probability(c, "camera.drop_probability", k.drop_probability)?,
            burst_probability: probability(c, "camera.burst_probability", k.burst_probability)?,
            burst_max_frames: if (1..=100_000).contains(&k.burst_max_frames) {
                k.burst_max_frames
            } else {
                return Err(c.err(
                    "camera.burst_max_frames",
                    format!("{} is outside [1, 100000]", k.burst_max_frames),
                ));
            },
            rolling_shutter_ms: 0.0,
            dropouts: validate_dropouts(c, &k.dropouts)?,
        };
        let mut camera = camera;
        validate_camera_timing(c, k, &mut camera)?;
        Ok(camera)
    }
}

/// Checks and sets the camera's timing keys, which bound one another: the frame jitter is below
/// half the frame period (frames stay in order), the latency with its jitter is below 1 s, and
/// the rolling-shutter readout plus twice the frame jitter is below the frame period (a frame's
/// readout ends before the next frame starts).
fn validate_camera_timing(
    c: &Check,
    k: &RawCamera,
    camera: &mut CameraConfig,
) -> Result<(), ConfigError> {
    let period_ms = 1000.0 / camera.rate_hz;
    let jitter = c.range("camera.frame_jitter_ms", k.frame_jitter_ms, 0.0, 1000.0)?;
    if jitter > 0.0 && jitter >= 0.5 * period_ms {
        return Err(c.err(
            "camera.frame_jitter_ms",
            format!(
                "{jitter} ms must be below half the frame period ({:.4} ms at camera.rate_hz = {}), \
                 so that frames stay in order",
                0.5 * period_ms,
                camera.rate_hz
            ),
        ));
    }
    let lj = c.range("camera.latency_jitter_ms", k.latency_jitter_ms, 0.0, 1000.0)?;
    if camera.latency_ms + lj >= 1000.0 {
        return Err(c.err(
            "camera.latency_jitter_ms",
            format!(
                "{lj} ms: camera.latency_ms + latency_jitter_ms = {} ms must be below 1000",
                camera.latency_ms + lj
            ),
        ));
    }
    let rs = c.range(
        "camera.rolling_shutter_ms",
        k.rolling_shutter_ms,
        0.0,
        1000.0,
    )?;
    if rs > 0.0 && rs + 2.0 * jitter >= period_ms {
        return Err(c.err(
            "camera.rolling_shutter_ms",
            format!(
                "{rs} ms: the readout plus twice camera.frame_jitter_ms ({jitter} ms) must be below \
                 the frame period ({period_ms:.4} ms at camera.rate_hz = {})",
                camera.rate_hz
            ),
        ));
    }
    camera.frame_jitter_ms = jitter;
    camera.latency_jitter_ms = lj;
    camera.rolling_shutter_ms = rs;
    Ok(())
}

/// A probability: finite, in [0, 1).
fn probability(c: &Check, key: &str, v: f64) -> Result<f64, ConfigError> {
    if !v.is_finite() {
        return Err(c.err(key, "value is not finite"));
    }
    if !(0.0..1.0).contains(&v) {
        return Err(c.err(key, format!("{v} is outside [0, 1)")));
    }
    Ok(v)
}

/// Checks `camera.dropouts`: finite rows [start, duration], start in [0, 1e6], duration in
/// (0, 1e6], at most [`MAX_DROPOUTS`].
fn validate_dropouts(c: &Check, rows: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, ConfigError> {
    if rows.len() > MAX_DROPOUTS {
        return Err(c.err(
            "camera.dropouts",
            format!("{} rows: at most {MAX_DROPOUTS}", rows.len()),
        ));
    }
    for (i, &[start, len]) in rows.iter().enumerate() {
        c.range(&format!("camera.dropouts[{i}][0]"), start, 0.0, 1e6)?;
        c.positive(&format!("camera.dropouts[{i}][1]"), len, 1e6)?;
    }
    Ok(rows.to_vec())
}

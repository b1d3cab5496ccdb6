//! `[object]` of the plant: the raw section, the validated [`ObjectConfig`], and its checks.

use super::*;

/// How the object moves (`object.motion`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// The object stays at `home + initial_offset`.
    #[default]
    Static,
    /// After `start_delay_s`, the object moves at `velocity`.
    ConstantVelocity,
    /// After `start_delay_s`, per axis i, with τ = t − start_delay_s:
    /// offset_i = amplitude_i·(sin(2π·frequency_hz_i·τ + phase_i) − sin(phase_i)) + drift_i·τ
    /// (circles, ellipses, Lissajous figures, helices).
    Sinusoidal,
    /// Constant velocity whose `velocity` is meant to carry the object beyond the training box
    /// (paper Fig. 5(a)); same motion as `constant-velocity`, kept as its own scenario name.
    LeaveTrainingSpace,
    /// After `start_delay_s`, the offset follows `waypoints` ([t, dx, dy, dz] rows, t from the
    /// motion's start), linearly in time between them (from [0, 0, 0] at t = 0), and holds the
    /// last one: constant velocity on each leg, a velocity step at each waypoint.
    Waypoints,
}

impl Motion {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::ConstantVelocity => "constant-velocity",
            Self::Sinusoidal => "sinusoidal",
            Self::LeaveTrainingSpace => "leave-training-space",
            Self::Waypoints => "waypoints",
        }
    }
}

/// `[object]`: the stick-shaped object (paper §3: z is the stick's length in the image).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawObject {
    /// Stick length, m; > 0, <= 10. Default 0.1.
    pub stick_length: f64,
    /// Home position of the feature point, m, base frame; each component -1000 ..= 1000.
    /// Default R_default·[0, 0, 1] ≈ [0.2962, -0.5, 0.8138]: 1 m along the optical axis of the
    /// default mount (roll 30°, pitch 20°, yaw 0°) from the default start. It is a plain base-frame
    /// point: changing the mount in a file does not move it.
    pub home: [f64; 3],
    /// Direction from the feature point to the stick's other end, base frame; non-zero, normalised
    /// on load. Default R_default·[0, 1, 0] ≈ [0.1710, 0.8660, 0.4698] (the default mount's image
    /// y axis).
    pub stick_direction: [f64; 3],
    /// Offset added to `home` from t = 0, m; each component -1000 ..= 1000. Default [0, 0, 0].
    pub initial_offset: [f64; 3],
    /// "static" | "constant-velocity" | "sinusoidal" | "leave-training-space" | "waypoints".
    /// Default "static".
    pub motion: Motion,
    /// Time before the motion starts, s; 0 ..= 1e6. Default 0.0.
    pub start_delay_s: f64,
    /// Velocity of the constant-velocity motions, m/s, base frame; each component -10 ..= 10.
    /// Default [0.02, 0.015, -0.01].
    pub velocity: [f64; 3],
    /// Amplitude of the sinusoidal motion per axis, m, base frame; each component -10 ..= 10.
    /// Default [0.05, 0.05, 0.02].
    pub amplitude: [f64; 3],
    /// Frequency of the sinusoidal motion, Hz: one value for every axis, or [fx, fy, fz];
    /// each 0 ..= 100. Default 0.1.
    pub frequency_hz: Frequency,
    /// Phase of the sinusoidal motion per axis, degrees; each -360 ..= 360. The offset is
    /// shifted so that it is zero at the motion's start (the object starts at its start
    /// position whatever the phase). Default [0, 0, 0].
    pub phase_deg: [f64; 3],
    /// Constant velocity added to the sinusoidal motion (a helix: a circle plus a drift along
    /// its axis), m/s, base frame; each component -10 ..= 10. Default [0, 0, 0].
    pub drift: [f64; 3],
    /// Waypoints of the `waypoints` motion: rows [t, dx, dy, dz] (s from the motion's start;
    /// offset from the start position, m, base frame); t strictly increasing and > 0; at most
    /// [`MAX_WAYPOINTS`]. Default [] (required, non-empty, for `waypoints`).
    pub waypoints: Vec<[f64; 4]>,
}

/// `object.frequency_hz`: one frequency for every axis, or one per axis.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a float (Hz, every axis) or an array of three floats (Hz per axis)"
)]
pub enum Frequency {
    /// The same frequency on every axis, Hz.
    One(f64),
    /// [fx, fy, fz], Hz.
    PerAxis([f64; 3]),
}

impl Frequency {
    /// The frequency of each axis, Hz.
    pub fn per_axis(self) -> V3 {
        match self {
            Self::One(f) => [f; 3],
            Self::PerAxis(a) => a,
        }
    }
}

impl Default for Frequency {
    fn default() -> Self {
        Self::One(0.1)
    }
}

/// Most waypoints an object trajectory may have.
pub const MAX_WAYPOINTS: usize = 1000;

impl Default for RawObject {
    fn default() -> Self {
        Self {
            stick_length: 0.1,
            home: default_home(),
            stick_direction: default_stick_direction(),
            initial_offset: [0.0; 3],
            motion: Motion::Static,
            start_delay_s: 0.0,
            velocity: [0.02, 0.015, -0.01],
            amplitude: [0.05, 0.05, 0.02],
            frequency_hz: Frequency::One(0.1),
            phase_deg: [0.0; 3],
            drift: [0.0; 3],
            waypoints: Vec::new(),
        }
    }
}

/// Validated `[object]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectConfig {
    /// Stick length, m.
    pub stick_length: f64,
    /// Home of the feature point, m.
    pub home: V3,
    /// Unit stick direction (`object.stick_direction` divided by its length).
    pub stick_direction: V3,
    /// `object.stick_direction` as written, which [`PlantConfig::to_raw`] prints back. Printing
    /// the unit vector instead would not round-trip: normalising a normalised vector again can
    /// change its last bits (the fuzz finding of issue 15).
    pub stick_direction_given: V3,
    /// Offset added to home from t = 0, m.
    pub initial_offset: V3,
    /// Motion kind.
    pub motion: Motion,
    /// Motion start delay, s.
    pub start_delay_s: f64,
    /// Velocity, m/s.
    pub velocity: V3,
    /// Sinusoid amplitude, m.
    pub amplitude: V3,
    /// Sinusoid frequency (one, or per axis), Hz.
    pub frequency_hz: Frequency,
    /// Sinusoid phase per axis, degrees.
    pub phase_deg: V3,
    /// Drift velocity of the sinusoidal motion, m/s.
    pub drift: V3,
    /// Waypoints [t, dx, dy, dz] (validated: t strictly increasing, > 0).
    pub waypoints: Vec<[f64; 4]>,
}

impl ObjectConfig {
    /// Position of the feature point at t = 0 (home + initial_offset), m.
    pub fn start_position(&self) -> V3 {
        vec3::add(self.home, self.initial_offset)
    }
}

impl RawObject {
    /// Validates `[object]`.
    pub(super) fn validate(&self, c: &Check) -> Result<ObjectConfig, ConfigError> {
        let o = self;
        let dir = c.vec3("object.stick_direction", o.stick_direction, -1000.0, 1000.0)?;
        let n = vec3::norm(dir);
        if n < 1e-9 {
            return Err(c.err("object.stick_direction", "must be a non-zero vector"));
        }
        Ok(ObjectConfig {
            stick_length: c.positive("object.stick_length", o.stick_length, 10.0)?,
            home: c.vec3("object.home", o.home, -1000.0, 1000.0)?,
            stick_direction: vec3::scale(dir, 1.0 / n),
            stick_direction_given: dir,
            initial_offset: c.vec3("object.initial_offset", o.initial_offset, -1000.0, 1000.0)?,
            motion: o.motion,
            start_delay_s: c.range("object.start_delay_s", o.start_delay_s, 0.0, 1e6)?,
            velocity: c.vec3("object.velocity", o.velocity, -10.0, 10.0)?,
            amplitude: c.vec3("object.amplitude", o.amplitude, -10.0, 10.0)?,
            frequency_hz: match o.frequency_hz {
                Frequency::One(f) => {
                    Frequency::One(c.range("object.frequency_hz", f, 0.0, 100.0)?)
                }
                Frequency::PerAxis(a) => {
                    Frequency::PerAxis(c.vec3("object.frequency_hz", a, 0.0, 100.0)?)
                }
            },
            phase_deg: c.vec3("object.phase_deg", o.phase_deg, -360.0, 360.0)?,
            drift: c.vec3("object.drift", o.drift, -10.0, 10.0)?,
            waypoints: validate_waypoints(c, o)?,
        })
    }
}

/// Checks `object.waypoints`: finite, times strictly increasing from > 0, offsets within
/// ±1000 m, at most [`MAX_WAYPOINTS`], and at least one for `motion = "waypoints"`.
fn validate_waypoints(c: &Check, o: &RawObject) -> Result<Vec<[f64; 4]>, ConfigError> {
    let w = &o.waypoints;
    if o.motion == Motion::Waypoints && w.is_empty() {
        return Err(c.err(
            "object.waypoints",
            "motion = \"waypoints\" needs at least one [t, dx, dy, dz] row",
        ));
    }
    if w.len() > MAX_WAYPOINTS {
        return Err(c.err(
            "object.waypoints",
            format!("{} rows: at most {MAX_WAYPOINTS}", w.len()),
        ));
    }
    let mut prev = 0.0;
    for (i, row) in w.iter().enumerate() {
        let key = format!("object.waypoints[{i}]");
        if row.iter().any(|v| !v.is_finite()) {
            return Err(c.err(&key, format!("{row:?}: every value must be finite")));
        }
        if row[0] <= prev {
            return Err(c.err(
                &key,
                format!(
                    "time {} s: waypoint times must be strictly increasing and above 0 (previous: {prev} s)",
                    row[0]
                ),
            ));
        }
        if row[0] > 1e6 || row[1..].iter().any(|v| v.abs() > 1000.0) {
            return Err(c.err(
                &key,
                format!("{row:?}: time must be <= 1e6 s and offsets within ±1000 m"),
            ));
        }
        prev = row[0];
    }
    Ok(w.clone())
}

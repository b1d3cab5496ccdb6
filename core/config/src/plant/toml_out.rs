//! The plant configuration written back as a commented TOML file (`sim-plant --print-config`,
//! `config/sim-plant.toml`, the files `handeyectl scenario run` generates).

use super::*;

impl RawPlantConfig {
    /// Renders this document as a commented TOML file that parses back to the same document.
    pub fn to_toml(&self) -> String {
        fn f(x: f64) -> String {
            toml::Value::Float(x).to_string()
        }
        fn v(a: [f64; 3]) -> String {
            format!("[{}, {}, {}]", f(a[0]), f(a[1]), f(a[2]))
        }
        fn s(x: &str) -> String {
            toml::Value::String(x.to_string()).to_string()
        }
        let (i, p, a, k, o) = (
            &self.ipc,
            &self.physics,
            &self.arm,
            &self.camera,
            &self.object,
        );
        fn rows<const N: usize>(r: &[[f64; N]]) -> String {
            format!(
                "[{}]",
                r.iter()
                    .map(|row| format!(
                        "[{}]",
                        row.iter().map(|x| f(*x)).collect::<Vec<_>>().join(", ")
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
        let principal_point = format!("[{}, {}]", f(k.principal_point[0]), f(k.principal_point[1]));
        let frequency = match o.frequency_hz {
            Frequency::One(x) => f(x),
            Frequency::PerAxis(a) => v(a),
        };
        let waypoints = rows(&o.waypoints);
        format!(
            "\
# sim-plant configuration. Every key is optional; omitted keys take the values shown here.
# Units: metres, seconds, degrees; image features in normalised units (focal length 1).

[ipc]
# Prefix of every service name.
service_prefix = {service_prefix}
# iceoryx2 resource-name prefix (global.prefix).
iceoryx2_prefix = {iceoryx2_prefix}
# iceoryx2 root directory; empty = iceoryx2's default.
iceoryx2_root = {iceoryx2_root}

[physics]
# Physics step rate, Hz (10 ..= 20000).
rate_hz = {physics_rate}

[arm]
# Hand start position, m, base frame (inside the workspace).
start = {start}
# Norm limit on the hand acceleration, m/s²; also the braking rate when resting, unless
# braking_accel is set.
max_accel = {max_accel}
# Norm limit on the hand speed, m/s.
max_speed = {max_speed}
# Workspace box, m, base frame (min < max on every axis); the hand is clamped into it.
workspace_min = {workspace_min}
workspace_max = {workspace_max}
# Command watchdog, ms: an older command is not applied and the arm brakes to rest.
command_timeout_ms = {command_timeout_ms}
# A non-ideal arm (every key below at its default: the ideal arm). Velocity servo time
# constant, ms: the hand velocity follows the integral of the realised commands as a first-order
# lag (0 = none).
velocity_lag_ms = {velocity_lag_ms}
# Gain error of the realised acceleration, fraction (0.1: the arm realises 1.1·a).
accel_gain_error = {accel_gain_error}
# Braking rate when the arm rests itself, m/s², may exceed max_accel (0 = max_accel).
braking_accel = {braking_accel}
# Rate of the arm's own controller, Hz (0 = every physics step; physics.rate_hz must be a
# whole multiple of it), and what it takes at each of its steps: \"newest\" (the command of that
# step) or \"average\" (the mean of the commands applicable since its last step).
control_rate_hz = {control_rate_hz}
command_rule = {command_rule}
# Command jitter, ms: each command reaches the arm after a uniform delay in [0, this] (whole
# physics steps).
command_jitter_ms = {command_jitter_ms}
# Stalls of the plant process (no command taken in, no frame published; the arm keeps its last
# command until the watchdog times it out): timed rows [start_s, duration_s], and random ones,
# stall_rate_hz per second on average, each stall_ms long.
stalls = {stalls}
stall_rate_hz = {stall_rate_hz}
stall_ms = {stall_ms}
# Seed of the arm's random streams (jitter, random stalls).
seed = {arm_seed}

[camera]
# Frame rate, Hz (1 ..= physics.rate_hz).
rate_hz = {camera_rate}
# Mount attitude, degrees: R = Rz(yaw)·Ry(pitch)·Rx(roll) maps camera vectors to the hand frame.
roll_deg = {roll_deg}
pitch_deg = {pitch_deg}
yaw_deg = {yaw_deg}
# Camera centre relative to the hand, m, hand frame (= base orientation).
offset = {offset}
# Capture-to-publish delay, ms (0 <= latency < 1000).
latency_ms = {latency_ms}
# Gaussian noise on x, y, z, normalised units (0 = none; σ pixels = σ / focal_px), and the
# seed of every random stream of the camera (noise, jitter, drops: one stream each).
noise_std = {noise_std}
noise_seed = {noise_seed}
# |x| or |y| of the feature point above this flags the frame INVALID.
fov_half_width = {fov_half_width}
# Either stick end nearer than this (m) or behind the camera flags the frame INVALID.
min_depth = {min_depth}
# Simulated camera failure: no frames after this simulation time, s (0 = never).
stop_after_s = {stop_after_s}
# Published units: \"normalised\" (focal length 1) or \"pixels\" (x = focal_px·x + cx, and
# likewise y with cy, z = focal_px·z: origin at the image corner, z the stick in pixels).
units = {units}
# Focal length, px, and principal point [cx, cy], px: the pixel grid of units and quantise.
focal_px = {focal_px}
principal_point = {principal_point}
# Round the measured x, y, z to whole pixels (after the noise).
quantise = {quantise}
# Frame-time jitter, ms: capture at the nominal time ± a uniform draw (below half a period).
frame_jitter_ms = {frame_jitter_ms}
# Latency jitter, ms: latency_ms + a uniform draw in [0, this]; frames stay in order.
latency_jitter_ms = {latency_jitter_ms}
# Independent frame loss probability [0, 1); bursts: probability per frame that a burst of
# 1 ..= burst_max_frames lost frames starts.
drop_probability = {drop_probability}
burst_probability = {burst_probability}
burst_max_frames = {burst_max_frames}
# Rolling-shutter readout, ms (0 = global shutter): the feature point at image y is measured
# (y + fov_half_width) / (2·fov_half_width) of this after the frame's time stamp.
rolling_shutter_ms = {rolling_shutter_ms}
# Timed dropouts: rows [start_s, duration_s]; frames captured in them are not published.
dropouts = {dropouts}

[object]
# Stick length, m.
stick_length = {stick_length}
# Home of the feature point, m, base frame (default: 1 m along the default mount's optical axis).
home = {home}
# Direction from the feature point to the stick's other end, base frame (normalised on load).
stick_direction = {stick_direction}
# Offset added to home from t = 0, m.
initial_offset = {initial_offset}
# \"static\" | \"constant-velocity\" | \"sinusoidal\" | \"leave-training-space\" | \"waypoints\".
motion = {motion}
# Time before the motion starts, s.
start_delay_s = {start_delay_s}
# Velocity of the constant-velocity motions, m/s.
velocity = {velocity}
# Sinusoidal motion, per axis i, τ = t − start_delay_s:
# offset_i(τ) = amplitude_i·(sin(2π·frequency_hz_i·τ + phase_i) − sin(phase_i)) + drift_i·τ.
# frequency_hz: one value, or [fx, fy, fz]; phase_deg in degrees; drift in m/s (a helix).
amplitude = {amplitude}
frequency_hz = {frequency_hz}
phase_deg = {phase_deg}
drift = {drift}
# Waypoints motion: rows [t, dx, dy, dz] (s from the motion's start; offset from the start, m),
# linear in time between rows, holding the last.
waypoints = {waypoints}
",
            service_prefix = s(&i.service_prefix),
            iceoryx2_prefix = s(&i.iceoryx2_prefix),
            iceoryx2_root = s(&i.iceoryx2_root),
            physics_rate = f(p.rate_hz),
            start = v(a.start),
            max_accel = f(a.max_accel),
            max_speed = f(a.max_speed),
            workspace_min = v(a.workspace_min),
            workspace_max = v(a.workspace_max),
            command_timeout_ms = f(a.command_timeout_ms),
            velocity_lag_ms = f(a.velocity_lag_ms),
            accel_gain_error = f(a.accel_gain_error),
            braking_accel = f(a.braking_accel),
            control_rate_hz = f(a.control_rate_hz),
            command_rule = s(a.command_rule.name()),
            command_jitter_ms = f(a.command_jitter_ms),
            stalls = rows(&a.stalls),
            stall_rate_hz = f(a.stall_rate_hz),
            stall_ms = f(a.stall_ms),
            arm_seed = a.seed,
            camera_rate = f(k.rate_hz),
            roll_deg = f(k.roll_deg),
            pitch_deg = f(k.pitch_deg),
            yaw_deg = f(k.yaw_deg),
            offset = v(k.offset),
            latency_ms = f(k.latency_ms),
            noise_std = f(k.noise_std),
            noise_seed = k.noise_seed,
            fov_half_width = f(k.fov_half_width),
            min_depth = f(k.min_depth),
            stop_after_s = f(k.stop_after_s),
            units = s(k.units.name()),
            focal_px = f(k.focal_px),
            principal_point = principal_point,
            quantise = k.quantise,
            frame_jitter_ms = f(k.frame_jitter_ms),
            latency_jitter_ms = f(k.latency_jitter_ms),
            drop_probability = f(k.drop_probability),
            burst_probability = f(k.burst_probability),
            burst_max_frames = k.burst_max_frames,
            rolling_shutter_ms = f(k.rolling_shutter_ms),
            dropouts = rows(&k.dropouts),
            stick_length = f(o.stick_length),
            home = v(o.home),
            stick_direction = v(o.stick_direction),
            initial_offset = v(o.initial_offset),
            motion = s(o.motion.name()),
            start_delay_s = f(o.start_delay_s),
            velocity = v(o.velocity),
            amplitude = v(o.amplitude),
            frequency_hz = frequency,
            phase_deg = v(o.phase_deg),
            drift = v(o.drift),
            waypoints = waypoints,
        ) + &self.hand_state.to_toml()
    }
}

//! Unit tests of the plant configuration: defaults, parsing, validation, round trips.

use super::*;

fn load(text: &str) -> Result<PlantConfig, ConfigError> {
    PlantConfig::from_toml_str(text, "p.toml", &IpcOverrides::default())
}

fn close(a: V3, b: V3) -> bool {
    (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
}

#[test]
fn defaults_load_and_object_is_centred() {
    let c = PlantConfig::from_file(None, &IpcOverrides::default()).unwrap();
    assert_eq!(c.source, "<defaults>");
    assert_eq!(c.physics.rate_hz, 1000.0);
    assert_eq!(c.physics.period_ns(), 1_000_000);
    assert_eq!(c.camera.rate_hz, 100.0);
    assert_eq!(c.arm.command_timeout_ns(), 50_000_000);
    assert_eq!(c.object.motion, Motion::Static);
    let v = c
        .camera
        .view(c.arm.start, c.object.start_position(), &c.object);
    assert!(v.x.abs() < 1e-12 && v.y.abs() < 1e-12, "{v:?}");
    assert!((v.depth - 1.0).abs() < 1e-12);
    assert!((v.z - 0.1).abs() < 1e-12, "{v:?}");
    assert!((vec3::norm(c.object.stick_direction) - 1.0).abs() < 1e-12);
}

#[test]
fn default_home_is_rotated_optical_axis() {
    let h = default_home();
    let (s30, c30) = 30f64.to_radians().sin_cos();
    let (s20, c20) = 20f64.to_radians().sin_cos();
    assert!(close(h, [c30 * s20, -s30, c30 * c20]), "{h:?}");
}

#[test]
fn default_toml_round_trips() {
    let text = default_toml();
    let raw: RawPlantConfig = parse_toml(&text, "rt").unwrap();
    assert_eq!(raw, RawPlantConfig::default());
    let c = load(&text).unwrap();
    assert_eq!(c.to_raw(), RawPlantConfig::default());
    // A non-default config also round-trips through to_toml.
    let c2 = load(
        "[camera]\nlatency_ms = 12.5\nnoise_std = 0.001\nnoise_seed = 42\n\
         [object]\nmotion = \"sinusoidal\"\n[ipc]\niceoryx2_root = \"/tmp/a b\"\n",
    )
    .unwrap();
    let c3 = load(&c2.to_toml()).unwrap();
    assert_eq!(c2.to_raw(), c3.to_raw());
    assert_eq!(c3.object.motion, Motion::Sinusoidal);
}

#[test]
fn motion_names_parse() {
    for (name, m) in [
        ("static", Motion::Static),
        ("constant-velocity", Motion::ConstantVelocity),
        ("sinusoidal", Motion::Sinusoidal),
        ("leave-training-space", Motion::LeaveTrainingSpace),
        ("waypoints", Motion::Waypoints),
    ] {
        let c = load(&format!(
            "[object]\nmotion = \"{name}\"\nwaypoints = [[1.0, 0.0, 0.01, 0.0]]\n"
        ))
        .unwrap();
        assert_eq!(c.object.motion, m);
        assert_eq!(m.name(), name);
    }
    let e = load("[object]\nmotion = \"zigzag\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("p.toml") && e.contains("zigzag"), "{e}");
}

#[test]
fn waypoints_are_validated_and_round_trip() {
    let text = "[object]\nmotion = \"waypoints\"\n\
                waypoints = [[1.0, 0.01, 0.0, 0.0], [2.5, 0.01, -0.02, 0.005]]\n";
    let c = load(text).unwrap();
    assert_eq!(
        c.object.waypoints,
        vec![[1.0, 0.01, 0.0, 0.0], [2.5, 0.01, -0.02, 0.005]]
    );
    let again = PlantConfig::from_toml_str(&c.to_toml(), "again", &Default::default()).unwrap();
    assert_eq!(again.object, c.object, "to_toml writes the waypoints back");
    for (bad, key, why) in [
        (
            "motion = \"waypoints\"\n",
            "object.waypoints",
            "at least one",
        ),
        (
            "waypoints = [[1.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]]\n",
            "object.waypoints[1]",
            "strictly increasing",
        ),
        (
            "waypoints = [[0.0, 0.0, 0.0, 0.0]]\n",
            "object.waypoints[0]",
            "above 0",
        ),
        (
            "waypoints = [[1.0, 2000.0, 0.0, 0.0]]\n",
            "object.waypoints[0]",
            "1000",
        ),
        ("waypoints = [[1.0, 0.0, 0.0]]\n", "waypoints", "4"),
    ] {
        let e = load(&format!("[object]\n{bad}")).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(why), "{bad}: {e}");
    }
}

#[test]
fn unknown_keys_and_types_are_refused() {
    let e = load("[arm]\nmax_acel = 1.0\n").unwrap_err().to_string();
    assert!(e.contains("p.toml") && e.contains("max_acel"), "{e}");
    let e = load("[lights]\non = true\n").unwrap_err().to_string();
    assert!(e.contains("lights"), "{e}");
    let e = load("[camera]\nrate_hz = \"fast\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("rate_hz"), "{e}");
}

#[test]
fn out_of_range_values_are_refused() {
    for (text, key) in [
        ("[physics]\nrate_hz = 5.0\n", "physics.rate_hz"),
        ("[physics]\nrate_hz = 30000.0\n", "physics.rate_hz"),
        ("[physics]\nrate_hz = nan\n", "physics.rate_hz"),
        ("[arm]\nmax_accel = 0.0\n", "arm.max_accel"),
        ("[arm]\nmax_speed = -1.0\n", "arm.max_speed"),
        (
            "[arm]\ncommand_timeout_ms = 0.0\n",
            "arm.command_timeout_ms",
        ),
        (
            "[arm]\nworkspace_min = [1.0, -1.0, -1.0]\n",
            "arm.workspace_max[0]",
        ),
        ("[arm]\nstart = [0.0, 2.0, 0.0]\n", "arm.start[1]"),
        ("[arm]\nstart = [0.0, inf, 0.0]\n", "arm.start[1]"),
        ("[camera]\nrate_hz = 2000.0\n", "camera.rate_hz"),
        ("[camera]\nrate_hz = 0.5\n", "camera.rate_hz"),
        ("[camera]\nlatency_ms = 1000.0\n", "camera.latency_ms"),
        ("[camera]\nlatency_ms = -1.0\n", "camera.latency_ms"),
        ("[camera]\nnoise_std = -0.1\n", "camera.noise_std"),
        ("[camera]\nfov_half_width = 0.0\n", "camera.fov_half_width"),
        ("[camera]\nmin_depth = 0.0\n", "camera.min_depth"),
        ("[camera]\nroll_deg = 400.0\n", "camera.roll_deg"),
        ("[camera]\noffset = [0.0, 0.0, 11.0]\n", "camera.offset[2]"),
        ("[object]\nstick_length = 0.0\n", "object.stick_length"),
        (
            "[object]\nstick_direction = [0.0, 0.0, 0.0]\n",
            "object.stick_direction",
        ),
        ("[object]\nstart_delay_s = -1.0\n", "object.start_delay_s"),
        ("[object]\nfrequency_hz = -0.1\n", "object.frequency_hz"),
        (
            "[object]\nvelocity = [0.0, 20.0, 0.0]\n",
            "object.velocity[1]",
        ),
    ] {
        let e = load(text).unwrap_err().to_string();
        assert!(e.contains("p.toml") && e.contains(key), "{text}: {e}");
    }
}

#[test]
fn object_out_of_view_is_refused() {
    // Behind the camera.
    let e = load("[object]\nhome = [0.0, 0.0, -1.0]\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("object.home") && e.contains("not in the camera's view"),
        "{e}"
    );
    // Far off to the side.
    let e = load("[object]\ninitial_offset = [3.0, 0.0, 0.0]\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("object.home"), "{e}");
    // The object does not follow the mount: a camera turned away from it is refused.
    let e = load("[camera]\npitch_deg = 200.0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("object.home"), "{e}");
}

#[test]
fn mount_change_keeps_object_in_base_frame() {
    // The paper's Fig. 5(c) mount (roll 0°, pitch −20°): the default object stays where it
    // is, so it is seen off-centre, and that is accepted while it remains in view.
    let c = load("[camera]\nroll_deg = 0.0\npitch_deg = -20.0\n").unwrap();
    assert!(close(c.object.home, default_home()));
    let v = c
        .camera
        .view(c.arm.start, c.object.start_position(), &c.object);
    assert!(v.is_valid(c.camera.min_depth, c.camera.fov_half_width));
    assert!(v.x.abs() > 0.1, "{v:?}");
}

#[test]
fn stick_direction_is_normalised() {
    let c = load("[object]\nstick_direction = [0.0, 0.0, 0.0]\n");
    assert!(c.is_err());
    let c = load(
        "[object]\nstick_direction = [0.0, 3.0, 4.0]\nhome = [0.0, 0.0, 1.0]\n\
                  [camera]\nroll_deg = 0.0\npitch_deg = 0.0\n",
    )
    .unwrap();
    assert!(close(c.object.stick_direction, [0.0, 0.6, 0.8]));
}

/// Issue 15: `config/sim-plant.toml` with one digit of `stick_direction` changed printed a
/// normalised vector that normalised again to different last bits, so `--print-config` did
/// not reproduce the config. Every derived value now prints what the user wrote.
#[test]
fn printed_config_parses_back_equal_after_renormalising_input() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fuzz/seeds/plant-config-renormalise.toml"
    );
    let text = std::fs::read_to_string(path).expect("the fuzz seed");
    let ov = IpcOverrides::default();
    let c = PlantConfig::from_toml_str(&text, "seed.toml", &ov).unwrap();
    let printed = c.to_toml();
    let c2 = PlantConfig::from_toml_str(&printed, "seed.toml", &ov).unwrap();
    assert_eq!(c, c2);
    assert_eq!(c2.to_toml(), printed, "printing is a fixed point");
    // The direction as written is kept; the unit vector is derived from it the same way.
    assert_eq!(
        c.object.stick_direction_given,
        [0.17101007166283433, 0.8660254037844386, 0.46984631039295416]
    );
    assert!((vec3::norm(c.object.stick_direction) - 1.0).abs() < 1e-15);
}

#[test]
fn overrides_apply() {
    let ov = IpcOverrides {
        service_prefix: Some("t1/".into()),
        iceoryx2_root: Some("/tmp/x".into()),
    };
    let c = PlantConfig::from_file(None, &ov).unwrap();
    assert_eq!(c.ipc.service_prefix, "t1/");
    assert_eq!(c.ipc.iceoryx2_root, "/tmp/x");
}

/// Every key of a real camera and of the sinusoid's shape, at non-default values.
const REAL_CAMERA: &str = "[camera]\nrate_hz = 50.0\nlatency_ms = 15.0\nnoise_std = 6.25e-4\n\
     units = \"pixels\"\nfocal_px = 640.0\nprincipal_point = [319.5, 239.5]\nquantise = true\n\
     frame_jitter_ms = 2.0\nlatency_jitter_ms = 5.0\ndrop_probability = 0.01\n\
     burst_probability = 0.002\nburst_max_frames = 8\nrolling_shutter_ms = 12.0\n\
     dropouts = [[3.0, 0.15], [10.0, 1.0]]\n\
     [object]\nmotion = \"sinusoidal\"\namplitude = [0.1, 0.1, 0.02]\n\
     frequency_hz = [0.2, 0.2, 0.05]\nphase_deg = [90.0, 0.0, 0.0]\ndrift = [0.0, 0.0, 0.01]\n";

#[test]
fn the_ideal_camera_is_the_default() {
    let c = PlantConfig::from_file(None, &IpcOverrides::default()).unwrap();
    let k = &c.camera;
    assert!(k.is_ideal_timing());
    assert_eq!((k.units, k.quantise), (FeatureUnits::Normalised, false));
    assert_eq!(k.to_output_units([0.1, -0.2, 0.3]), [0.1, -0.2, 0.3]);
    assert_eq!(c.object.frequency_hz, Frequency::One(0.1));
    assert_eq!((c.object.phase_deg, c.object.drift), ([0.0; 3], [0.0; 3]));
    // A file of the old keys only reads as before: the new keys take their defaults.
    let old = load(
        "[camera]\nrate_hz = 60.0\nnoise_std = 0.001\nnoise_seed = 3\n\
                    [object]\nmotion = \"sinusoidal\"\nfrequency_hz = 0.25\n",
    )
    .unwrap();
    assert!(old.camera.is_ideal_timing());
    assert_eq!(old.object.frequency_hz.per_axis(), [0.25; 3]);
}

#[test]
fn real_camera_keys_load_and_round_trip() {
    let c = load(REAL_CAMERA).unwrap();
    let k = &c.camera;
    assert_eq!(k.units, FeatureUnits::Pixels);
    assert_eq!((k.focal_px, k.principal_point), (640.0, [319.5, 239.5]));
    assert!(k.quantise && !k.is_ideal_timing());
    assert_eq!(k.burst_max_frames, 8);
    assert_eq!(k.dropouts, vec![[3.0, 0.15], [10.0, 1.0]]);
    assert!(k.in_dropout(3.0) && k.in_dropout(3.1) && !k.in_dropout(3.15) && k.in_dropout(10.5));
    assert_eq!(k.to_output_units([0.0, 0.0, 0.1]), [319.5, 239.5, 64.0]);
    assert_eq!(c.object.frequency_hz.per_axis(), [0.2, 0.2, 0.05]);
    let again = load(&c.to_toml()).unwrap();
    assert_eq!(
        again,
        PlantConfig {
            source: again.source.clone(),
            ..c.clone()
        }
    );
    assert_eq!(again.to_raw(), c.to_raw());
}

#[test]
fn quantisation_is_to_the_pixel_grid() {
    let c = load("[camera]\nfocal_px = 100.0\nprincipal_point = [50.0, 40.5]\n").unwrap();
    let q = c.camera.quantised([0.0123, 0.0123, 0.1234]);
    // 51.23 -> 51, 41.73 -> 42, 12.34 -> 12.
    assert!(
        (q[0] - 0.01).abs() < 1e-15 && (q[1] - 0.015).abs() < 1e-15 && (q[2] - 0.12).abs() < 1e-15,
        "{q:?}"
    );
}

#[test]
fn real_camera_values_are_refused_with_file_key_and_reason() {
    for (text, key, why) in [
        ("[camera]\nfocal_px = 0.0\n", "camera.focal_px", "> 0"),
        (
            "[camera]\nfocal_px = nan\n",
            "camera.focal_px",
            "not finite",
        ),
        (
            "[camera]\nprincipal_point = [inf, 0.0]\n",
            "camera.principal_point[0]",
            "not finite",
        ),
        (
            "[camera]\nprincipal_point = [0.0, 2e6]\n",
            "camera.principal_point[1]",
            "outside",
        ),
        (
            "[camera]\nframe_jitter_ms = -1.0\n",
            "camera.frame_jitter_ms",
            "outside",
        ),
        (
            "[camera]\nframe_jitter_ms = 5.0\n",
            "camera.frame_jitter_ms",
            "half the frame period",
        ),
        (
            "[camera]\nlatency_jitter_ms = nan\n",
            "camera.latency_jitter_ms",
            "not finite",
        ),
        (
            "[camera]\nlatency_ms = 900.0\nlatency_jitter_ms = 100.0\n",
            "camera.latency_jitter_ms",
            "below 1000",
        ),
        (
            "[camera]\ndrop_probability = 1.0\n",
            "camera.drop_probability",
            "[0, 1)",
        ),
        (
            "[camera]\ndrop_probability = -0.1\n",
            "camera.drop_probability",
            "[0, 1)",
        ),
        (
            "[camera]\nburst_probability = inf\n",
            "camera.burst_probability",
            "not finite",
        ),
        (
            "[camera]\nburst_max_frames = 0\n",
            "camera.burst_max_frames",
            "[1, 100000]",
        ),
        (
            "[camera]\nrolling_shutter_ms = 10.0\n",
            "camera.rolling_shutter_ms",
            "frame period",
        ),
        (
            "[camera]\nrolling_shutter_ms = 6.0\nframe_jitter_ms = 2.0\n",
            "camera.rolling_shutter_ms",
            "twice",
        ),
        (
            "[camera]\ndropouts = [[-1.0, 0.1]]\n",
            "camera.dropouts[0][0]",
            "outside",
        ),
        (
            "[camera]\ndropouts = [[1.0, 0.0]]\n",
            "camera.dropouts[0][1]",
            "> 0",
        ),
        (
            "[camera]\ndropouts = [[1.0, 0.1], [2.0, nan]]\n",
            "camera.dropouts[1][1]",
            "not finite",
        ),
        ("[camera]\nunits = \"furlongs\"\n", "units", "furlongs"),
        (
            "[object]\nfrequency_hz = [0.1, -0.1, 0.1]\n",
            "object.frequency_hz[1]",
            "outside",
        ),
        (
            "[object]\nfrequency_hz = [0.1, 0.1]\n",
            "frequency_hz",
            "three floats",
        ),
        (
            "[object]\nphase_deg = [0.0, 400.0, 0.0]\n",
            "object.phase_deg[1]",
            "outside",
        ),
        (
            "[object]\ndrift = [0.0, 0.0, nan]\n",
            "object.drift[2]",
            "not finite",
        ),
    ] {
        let e = load(text).unwrap_err().to_string();
        assert!(
            e.contains("p.toml") && e.contains(key) && e.contains(why),
            "{text}: {e}"
        );
    }
}

const REAL_ARM: &str = "[arm]\nvelocity_lag_ms = 10.0\naccel_gain_error = 0.1\nbraking_accel = 6.0\n\
                        control_rate_hz = 500.0\ncommand_rule = \"average\"\ncommand_jitter_ms = 3.0\n\
                        stalls = [[10.0, 0.04], [20.0, 0.1]]\nstall_rate_hz = 0.5\nstall_ms = 25.0\n\
                        seed = 9\n";

#[test]
fn the_ideal_arm_is_the_default_and_real_arm_keys_load_and_round_trip() {
    let d = PlantConfig::from_file(None, &IpcOverrides::default()).unwrap();
    assert!(d.arm.is_ideal());
    assert_eq!(d.arm.braking_rate(), d.arm.max_accel);
    assert_eq!(d.arm.control_every(d.physics.rate_hz), 1);
    assert_eq!(d.arm.longest_stall_s(), 0.0);
    assert_eq!(d.arm.command_rule, CommandRule::Newest);
    let c = load(REAL_ARM).unwrap();
    let a = &c.arm;
    assert!(!a.is_ideal());
    assert_eq!((a.velocity_lag_ms, a.accel_gain_error), (10.0, 0.1));
    assert_eq!((a.braking_rate(), a.control_every(1000.0)), (6.0, 2));
    assert_eq!(
        (a.command_rule, a.command_jitter_ms),
        (CommandRule::Average, 3.0)
    );
    assert_eq!(a.stalls, vec![[10.0, 0.04], [20.0, 0.1]]);
    assert_eq!((a.stall_rate_hz, a.stall_ms, a.seed), (0.5, 25.0, 9));
    assert_eq!(a.longest_stall_s(), 0.1);
    // Braking at max_accel, written out, is still the ideal arm.
    assert!(load("[arm]\nbraking_accel = 3.0\n").unwrap().arm.is_ideal());
    let again = load(&c.to_toml()).unwrap();
    assert_eq!(
        again,
        PlantConfig {
            source: again.source.clone(),
            ..c.clone()
        }
    );
    assert_eq!(again.to_raw(), c.to_raw());
    // 250 Hz on a 1 kHz plant; 400 Hz is not a divisor of 1 kHz, but of 2 kHz.
    assert_eq!(
        load("[arm]\ncontrol_rate_hz = 250.0\n")
            .unwrap()
            .arm
            .control_every(1000.0),
        4
    );
    assert!(load("[physics]\nrate_hz = 2000.0\n[arm]\ncontrol_rate_hz = 400.0\n").is_ok());
}

#[test]
fn real_arm_values_are_refused_with_file_key_and_reason() {
    for (text, key, why) in [
        (
            "[arm]\nvelocity_lag_ms = -1.0\n",
            "arm.velocity_lag_ms",
            "outside",
        ),
        (
            "[arm]\nvelocity_lag_ms = nan\n",
            "arm.velocity_lag_ms",
            "not finite",
        ),
        (
            "[arm]\nvelocity_lag_ms = 5000.0\n",
            "arm.velocity_lag_ms",
            "outside",
        ),
        (
            "[arm]\naccel_gain_error = -1.0\n",
            "arm.accel_gain_error",
            "outside",
        ),
        (
            "[arm]\naccel_gain_error = inf\n",
            "arm.accel_gain_error",
            "not finite",
        ),
        (
            "[arm]\nbraking_accel = -3.0\n",
            "arm.braking_accel",
            "outside",
        ),
        (
            "[arm]\nbraking_accel = 1e9\n",
            "arm.braking_accel",
            "outside",
        ),
        (
            "[arm]\ncontrol_rate_hz = -250.0\n",
            "arm.control_rate_hz",
            "outside",
        ),
        (
            "[arm]\ncontrol_rate_hz = 2000.0\n",
            "arm.control_rate_hz",
            "outside",
        ),
        (
            "[arm]\ncontrol_rate_hz = 0.5\n",
            "arm.control_rate_hz",
            "at least 1 Hz",
        ),
        (
            "[arm]\ncontrol_rate_hz = 300.0\n",
            "arm.control_rate_hz",
            "whole multiple",
        ),
        (
            "[arm]\ncontrol_rate_hz = nan\n",
            "arm.control_rate_hz",
            "not finite",
        ),
        (
            "[arm]\ncommand_rule = \"oldest\"\n",
            "command_rule",
            "oldest",
        ),
        (
            "[arm]\ncommand_jitter_ms = -0.1\n",
            "arm.command_jitter_ms",
            "outside",
        ),
        (
            "[arm]\ncommand_jitter_ms = inf\n",
            "arm.command_jitter_ms",
            "not finite",
        ),
        (
            "[arm]\nstalls = [[-1.0, 0.04]]\n",
            "arm.stalls[0][0]",
            "outside",
        ),
        (
            "[arm]\nstalls = [[1.0, 0.04], [2.0, 0.0]]\n",
            "arm.stalls[1][1]",
            "> 0",
        ),
        (
            "[arm]\nstalls = [[1.0, 60.0]]\n",
            "arm.stalls[0][1]",
            "<= 10",
        ),
        (
            "[arm]\nstalls = [[1.0, nan]]\n",
            "arm.stalls[0][1]",
            "not finite",
        ),
        (
            "[arm]\nstall_rate_hz = -1.0\n",
            "arm.stall_rate_hz",
            "outside",
        ),
        (
            "[arm]\nstall_rate_hz = 1000.0\n",
            "arm.stall_rate_hz",
            "outside",
        ),
        (
            "[physics]\nrate_hz = 50.0\n[camera]\nrate_hz = 10.0\n[arm]\nstall_rate_hz = 60.0\n",
            "arm.stall_rate_hz",
            "below 1",
        ),
        ("[arm]\nstall_ms = 0.0\n", "arm.stall_ms", "> 0"),
        ("[arm]\nstall_ms = 1e6\n", "arm.stall_ms", "<= 10000"),
        ("[arm]\nseed = -1\n", "seed", ""),
    ] {
        let e = load(text).unwrap_err().to_string();
        assert!(
            e.contains("p.toml") && e.contains(key) && e.contains(why),
            "{text}: {e}"
        );
    }
}

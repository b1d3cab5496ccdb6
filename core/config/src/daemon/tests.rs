//! Unit tests of the daemon configuration: parsing, validation, overrides, and the shipped
//! `config/handeyed.toml`.

use super::*;

fn load(text: &str) -> Result<DaemonConfig, ConfigError> {
    DaemonConfig::from_toml_str(text, "d.toml", &IpcOverrides::default())
}

#[test]
fn defaults_are_the_papers() {
    let c = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    assert_eq!(c.generator.c1, 40.0);
    assert_eq!(c.generator.c2, 0.5);
    assert_eq!(c.generator.d1, 0.003);
    assert_eq!(c.generator.d2, 0.001);
    assert_eq!(c.period_ns, 1_000_000);
    assert_eq!(c.ipc.service_prefix, "handeye/");
}

#[test]
fn unknown_key_names_file_and_key() {
    let e = load("[servo]\nrate_hz = 500.0\nratehz = 3\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("d.toml") && e.contains("ratehz"), "{e}");
}

#[test]
fn wrong_type_is_refused() {
    let e = load("[generator]\nc1 = \"forty\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("d.toml") && e.contains("c1"), "{e}");
}

#[test]
fn out_of_range_values_are_refused() {
    for (text, key) in [
        ("[servo]\nrate_hz = -5.0\n", "servo.rate_hz"),
        ("[servo]\nrate_hz = 50000.0\n", "servo.rate_hz"),
        ("[generator]\nd2 = 0.01\n", "generator.d2"),
        ("[limits]\nmax_accel = 0.0\n", "limits.max_accel"),
        ("[limits]\nmax_speed = -1.0\n", "limits.max_speed"),
        (
            "[features]\ntarget_min = [0.0, 0.0, -1.0]\n",
            "features.target_min[2]",
        ),
        ("[mapping]\nweights = \"\"\n", "mapping.weights"),
        ("[servo]\ntrigger = \"sometimes\"\n", "servo.trigger"),
        // Shorter than one period (1 ms at 1 kHz): every feature stale by the next cycle.
        (
            "[servo]\nmax_feature_age_ms = 0.5\n",
            "servo.max_feature_age_ms",
        ),
        (
            "[servo]\nrate_hz = 10.0\nmax_feature_age_ms = 50.0\n",
            "servo.max_feature_age_ms",
        ),
        (
            "[servo]\ntrigger = \"frame\"\nframe_wait = \"spin\"\n",
            "servo.frame_wait",
        ),
        ("[servo]\nframe_wait = \"spin\"\n", "servo.frame_wait"),
        ("[rt]\npriority = 100\n", "rt.priority"),
        ("[rt]\ncpu = -2\n", "rt.cpu"),
        ("[rt]\ncpu = 100000\n", "rt.cpu"),
        (
            "[rt]\nprefault_stack_kib = 100000\n",
            "rt.prefault_stack_kib",
        ),
        ("[report]\ninterval_ms = 1.0\n", "report.interval_ms"),
        ("[report]\nlog_intervals = 0\n", "report.log_intervals"),
        ("[hand_state]\nmax_age_ms = 0.0\n", "hand_state.max_age_ms"),
        ("[hand_state]\nmax_age_ms = 0.5\n", "hand_state.max_age_ms"),
        ("[hand_state]\nmax_age_ms = nan\n", "hand_state.max_age_ms"),
        (
            "[hand_state]\ncrossfade_ms = -1.0\n",
            "hand_state.crossfade_ms",
        ),
        (
            "[hand_state]\nspeed_margin = 0.5\n",
            "hand_state.speed_margin",
        ),
        (
            "[hand_state]\ndrift_window_ms = 1.0\n",
            "hand_state.drift_window_ms",
        ),
        (
            "[hand_state]\ndrift_limit = 0.0\n",
            "hand_state.drift_limit",
        ),
        (
            "[hand_state]\ndrift_hold_ms = inf\n",
            "hand_state.drift_hold_ms",
        ),
        ("[hand_state]\nenable = 1\n", "enable"),
        ("[hand_state]\nmaxage = 1\n", "maxage"),
    ] {
        let e = load(text).unwrap_err().to_string();
        assert!(e.contains("d.toml") && e.contains(key), "{text}: {e}");
    }
}

#[test]
fn hand_state_keys_parse_and_scale() {
    let c = load(
        "[hand_state]\nenable = false\nmax_age_ms = 8.0\ncrossfade_ms = 0.0\n\
         speed_margin = 2.0\ndrift_window_ms = 500.0\ndrift_limit = 0.01\n\
         drift_hold_ms = 100.0\nstop_collect_on_drift = false\n",
    )
    .unwrap();
    assert!(!c.hand.enabled && !c.hand.stop_collect_on_drift);
    assert_eq!(c.hand.gate.max_age_ns, 8_000_000);
    assert_eq!(c.hand.crossfade_ns, 0);
    // The larger speed limit (collect.max_speed 0.25 > limits.max_speed 0.2) times the margin.
    assert!((c.hand.gate.max_speed - 0.5).abs() < 1e-12);
    assert_eq!(c.hand.drift_window_ns, 500_000_000);
    assert_eq!(c.hand.drift_hold_ns, 100_000_000);
    assert_eq!(c.hand.max_accel, c.max_accel);
    let d = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    assert!(d.hand.enabled && d.hand.stop_collect_on_drift);
    assert_eq!(d.hand.gate.max_age_ns, 20_000_000);
    let e = load("[hand_state]\nmax_age_ms = 0.5\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("shorter than one servo period"), "{e}");
}

#[test]
fn rt_trigger_and_report_keys_parse() {
    let c = load(
        "[servo]\ntrigger = \"frame\"\nframe_wait = \"poll\"\n[rt]\npriority = 0\ncpu = -1\n\
         lock_memory = false\nprefault_stack_kib = 0\ncpu_dma_latency = false\n\
         retain_heap = false\n[report]\ninterval_ms = 250.0\nlog_intervals = 4\nfinal_path = \"/tmp/r.json\"\n",
    )
    .unwrap();
    assert_eq!(c.trigger, Trigger::FramePoll);
    assert_eq!(c.rt.priority, 0);
    assert_eq!(c.rt.cpu, None);
    assert!(!c.rt.lock_memory && !c.rt.cpu_dma_latency && !c.rt.retain_heap);
    assert_eq!(c.report.interval_ns, 250_000_000);
    assert_eq!(c.report.log_intervals, 4);
    assert_eq!(c.report.final_path, Some(PathBuf::from("/tmp/r.json")));
    let d = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    assert_eq!(d.trigger, Trigger::FixedRate);
    assert_eq!(d.rt.priority, 80);
    assert_eq!(d.rt.prefault_stack_bytes, 256 * 1024);
    assert!(d.rt.retain_heap);
    assert_eq!(d.report.final_path, None);
    let e = load("[rt]\ncpu = 100000\n").unwrap_err().to_string();
    assert!(e.contains("CPUs"), "{e}");
}

#[test]
fn each_trigger_gives_its_wait_mode() {
    for (text, want) in [
        ("", Trigger::FixedRate),
        ("trigger = \"fixed-rate\"\n", Trigger::FixedRate),
        ("trigger = \"frame\"\n", Trigger::FrameEvent),
        (
            "trigger = \"frame\"\nframe_wait = \"event\"\n",
            Trigger::FrameEvent,
        ),
        (
            "trigger = \"frame\"\nframe_wait = \"poll\"\n",
            Trigger::FramePoll,
        ),
        ("trigger = \"lockstep\"\n", Trigger::Lockstep),
    ] {
        let c = load(&format!("[servo]\n{text}")).unwrap();
        assert_eq!(c.trigger, want, "{text}");
    }
}

/// A value none of an enum key's spellings is refused while parsing, naming the file, the
/// dotted key and every accepted value.
#[test]
fn bad_enum_values_name_file_key_and_accepted_values() {
    for (text, key, accepted) in [
        (
            "[servo]\ntrigger = \"sometimes\"\n",
            "servo.trigger",
            &["`fixed-rate`", "`frame`", "`lockstep`"][..],
        ),
        (
            "[servo]\ntrigger = \"frame\"\nframe_wait = \"spin\"\n",
            "servo.frame_wait",
            &["`event`", "`poll`"],
        ),
        (
            "[mapping]\ncontroller = \"magic\"\n",
            "mapping.controller",
            &[
                "`network`",
                "`jacobian-oracle`",
                "`broyden`",
                "`dynamic-broyden`",
                "`p-ibvs`",
            ],
        ),
        (
            "[mapping]\nweights = \"\"\n",
            "mapping.weights",
            &["\"builtin\"", "\"none\"", "a path"],
        ),
        ("[mapping]\nweights = 3\n", "mapping.weights", &["string"]),
    ] {
        match load(text).unwrap_err() {
            ConfigError::Parse { file, reason } => {
                assert_eq!(file, "d.toml");
                assert!(reason.starts_with(&format!("key `{key}`: ")), "{reason}");
                for a in accepted {
                    assert!(reason.contains(a), "{text}: {a} not in {reason}");
                }
            }
            other => panic!("{text}: {other}"),
        }
    }
}

#[test]
fn the_enum_keys_take_each_spelling_and_write_it_back() {
    for k in handeye_control::mapping::ControllerKind::ALL {
        let text = format!(
            "[mapping]\ncontroller = \"{}\"\noracle_plant = \"p.toml\"\n",
            k.name()
        );
        let raw: RawDaemonConfig = crate::parse_toml(&text, "d.toml").unwrap();
        assert_eq!(raw.mapping.controller, k);
        let back = toml::to_string(&raw).unwrap();
        assert!(
            back.contains(&format!("controller = \"{}\"", k.name())),
            "{back}"
        );
    }
    for (w, want) in [
        ("builtin", WeightsSource::Builtin),
        ("none", WeightsSource::None),
        ("/x/w.json", WeightsSource::File("/x/w.json".into())),
    ] {
        let text = format!("[mapping]\nweights = \"{w}\"\n");
        let raw: RawDaemonConfig = crate::parse_toml(&text, "d.toml").unwrap();
        assert_eq!(raw.mapping.weights, want);
        assert!(toml::to_string(&raw)
            .unwrap()
            .contains(&format!("weights = \"{w}\"")));
    }
    let raw: RawDaemonConfig = crate::parse_toml(
        "[servo]\ntrigger = \"frame\"\nframe_wait = \"poll\"\n",
        "d.toml",
    )
    .unwrap();
    assert_eq!(
        (raw.servo.trigger, raw.servo.frame_wait),
        (ServoTrigger::Frame, Some(FrameWait::Poll))
    );
    let back = toml::to_string(&raw).unwrap();
    assert!(back.contains("trigger = \"frame\"") && back.contains("frame_wait = \"poll\""));
}

#[test]
fn frame_wait_without_frame_trigger_is_refused_naming_file_key_and_reason() {
    for (trigger, wait) in [
        ("fixed-rate", "event"),
        ("fixed-rate", "poll"),
        ("lockstep", "event"),
        ("lockstep", "poll"),
    ] {
        let text = format!("[servo]\ntrigger = \"{trigger}\"\nframe_wait = \"{wait}\"\n");
        match load(&text).unwrap_err() {
            ConfigError::Invalid { file, key, reason } => {
                assert_eq!(file, "d.toml");
                assert_eq!(key, "servo.frame_wait");
                assert!(
                    reason.contains("only to servo.trigger = \"frame\"")
                        && reason.contains(trigger),
                    "{reason}"
                );
            }
            other => panic!("{text}: {other}"),
        }
    }
    // The default trigger is fixed-rate: frame_wait alone is refused too.
    let e = load("[servo]\nframe_wait = \"poll\"\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("servo.frame_wait") && e.contains("fixed-rate"),
        "{e}"
    );
}

#[test]
fn overrides_apply() {
    let ov = IpcOverrides {
        service_prefix: Some("t1/".into()),
        iceoryx2_root: Some("/tmp/x".into()),
    };
    let c = DaemonConfig::load(None, &ov).unwrap();
    assert_eq!(c.ipc.service_prefix, "t1/");
    assert_eq!(c.ipc.iceoryx2_root, "/tmp/x");
}

#[test]
fn shipped_config_file_is_the_defaults() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/handeyed.toml");
    let from_file = DaemonConfig::load(Some(&path), &IpcOverrides::default()).unwrap();
    let defaults = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    assert_eq!(
        DaemonConfig {
            source: String::new(),
            ..from_file
        },
        DaemonConfig {
            source: String::new(),
            ..defaults
        }
    );
}

/// Issue 11, "Bad input": every estimator setting that is not finite, of the wrong sign, zero
/// where it must be positive, or beyond its documented range is refused at start, naming the
/// file, the dotted key and the reason.
/// `text` is refused naming `d.toml`, `key` and a reason containing `why`.
fn refused(text: &str, key: &str, why: &str) {
    match load(text).unwrap_err() {
        ConfigError::Invalid {
            file,
            key: k,
            reason,
        } => {
            assert_eq!((file.as_str(), k.as_str()), ("d.toml", key), "{reason}");
            assert!(reason.contains(why), "{text}: {reason}");
        }
        other => panic!("{text}: {other}"),
    }
}

#[test]
fn a_speedup_below_one_or_absurd_names_its_key() {
    for (text, key, why) in [
        (
            "[generator]\nmax_speedup = 0.5\n",
            "generator.max_speedup",
            "outside [1, 10]",
        ),
        (
            "[generator]\nmax_speedup = nan\n",
            "generator.max_speedup",
            "not finite",
        ),
        (
            "[generator]\nmax_speedup = 11.0\n",
            "generator.max_speedup",
            "outside [1, 10]",
        ),
        (
            "[generator]\nspeedup_separation = 0.0\n",
            "generator.speedup_separation",
            "outside [1, 1000]",
        ),
        (
            "[generator]\nspeedup_separation = inf\n",
            "generator.speedup_separation",
            "not finite",
        ),
    ] {
        refused(text, key, why);
    }
    let ok = load("[generator]\nmax_speedup = 1.0\nspeedup_separation = 20.0\n").unwrap();
    assert_eq!(ok.generator.max_speedup, 1.0);
    assert_eq!(ok.generator.speedup_separation, 20.0);
}

#[test]
fn a_slowdown_above_one_or_absurd_names_its_key() {
    for (text, key, why) in [
        (
            "[generator]\nmin_speedup = 1.5\n",
            "generator.min_speedup",
            "outside [0.01, 1]",
        ),
        (
            "[generator]\nmin_speedup = 0.0\n",
            "generator.min_speedup",
            "outside [0.01, 1]",
        ),
        (
            "[generator]\nmin_speedup = nan\n",
            "generator.min_speedup",
            "not finite",
        ),
        (
            "[generator]\nslowdown_separation = 0.0\n",
            "generator.slowdown_separation",
            "must be > 0",
        ),
        (
            "[generator]\nslowdown_separation = inf\n",
            "generator.slowdown_separation",
            "not finite",
        ),
    ] {
        refused(text, key, why);
    }
    let ok = load("[generator]\nmin_speedup = 1.0\nslowdown_separation = 0.5\n").unwrap();
    assert_eq!(ok.generator.min_speedup, 1.0);
    assert_eq!(ok.generator.slowdown_separation, 0.5);
    let default = load("").unwrap();
    assert_eq!(default.generator.min_speedup, 0.3);
    assert_eq!(default.generator.slowdown_separation, 0.3);
    assert_eq!(default.generator.arm_lag_s, 0.0);
    for (text, key, why) in [
        (
            "[generator]\narm_lag_ms = -1.0\n",
            "generator.arm_lag_ms",
            "outside [0, 10000]",
        ),
        (
            "[generator]\narm_lag_ms = nan\n",
            "generator.arm_lag_ms",
            "not finite",
        ),
        (
            "[generator]\nlag_separation = 0.0\n",
            "generator.lag_separation",
            "must be > 0",
        ),
    ] {
        refused(text, key, why);
    }
    let lag = load("[generator]\narm_lag_ms = 50.0\n").unwrap();
    assert!((lag.generator.arm_lag_s - 0.05).abs() < 1e-15);
}

#[test]
fn non_finite_and_absurd_estimator_settings_name_file_key_and_reason() {
    // (key, values refused, the reason's words). TOML writes non-finite floats as nan / inf.
    let cases: &[(&str, &[&str], &str)] = &[
        ("noise_xy", &["nan", "inf", "-inf"], "not finite"),
        ("noise_xy", &["0.0", "-6e-4", "2.0"], "must be > 0 and <= 1"),
        ("noise_z", &["nan", "inf"], "not finite"),
        ("noise_z", &["0.0", "-1e-3", "1.5"], "must be > 0 and <= 1"),
        ("noise_window_s", &["nan", "inf"], "not finite"),
        (
            "noise_window_s",
            &["0.0", "-1.0", "0.01", "601.0"],
            "outside [0.05, 600]",
        ),
        ("noise_floor", &["nan", "-inf"], "not finite"),
        ("noise_floor", &["0.0", "-1e-9"], "must be > 0"),
        ("process_noise", &["nan", "inf"], "not finite"),
        (
            "process_noise",
            &["0.0", "-1e-5", "1e7"],
            "must be > 0 and <= 1000000",
        ),
        ("max_process_noise", &["nan", "inf"], "not finite"),
        (
            "max_process_noise",
            &["0.0", "-0.1", "1e7"],
            "must be > 0 and <= 1000000",
        ),
        ("input_uncertainty", &["nan", "inf"], "not finite"),
        ("input_uncertainty", &["-0.1", "11.0"], "outside [0, 10]"),
        ("feedforward", &["nan", "-inf"], "not finite"),
        ("feedforward", &["-0.5", "1.5"], "outside [0, 1]"),
        ("feedforward_time_s", &["nan", "inf"], "not finite"),
        ("feedforward_time_s", &["-0.1", "101.0"], "outside [0, 100]"),
        ("max_dropout_ms", &["nan", "inf"], "not finite"),
        ("max_dropout_ms", &["-1.0", "10001.0"], "outside [0, 10000]"),
        ("max_uncertainty", &["nan", "inf"], "not finite"),
        (
            "max_uncertainty",
            &["0.0", "-5e-3", "11.0"],
            "must be > 0 and <= 10",
        ),
    ];
    for (key, values, why) in cases {
        for v in *values {
            let text = format!("[estimator]\n{key} = {v}\n");
            match load(&text).unwrap_err() {
                ConfigError::Invalid {
                    file,
                    key: k,
                    reason,
                } => {
                    assert_eq!(file, "d.toml", "{text}");
                    assert_eq!(k, format!("estimator.{key}"), "{text}: {reason}");
                    assert!(reason.contains(why), "{text}: {reason}");
                }
                other => panic!("{text}: {other}"),
            }
        }
    }
    // Inconsistent pairs name the key that has to change.
    for (text, key, why) in [
        (
            "[estimator]\nnoise_floor = 1e-6\n",
            "estimator.noise_floor",
            "above the prior noise",
        ),
        (
            "[estimator]\nnoise_xy = 6e-3\n",
            "estimator.max_uncertainty",
            "not above the prior noise",
        ),
    ] {
        refused(text, key, why);
    }
    // A value of the wrong type is refused while parsing, with the key.
    let e = load("[estimator]\nnoise_xy = \"0.5 px\"\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("d.toml") && e.contains("estimator.noise_xy"),
        "{e}"
    );
}

/// Issue 11, "Bad input": a pixel scale of 0, a negative one, a non-finite one or one beyond
/// the accepted range is refused, naming the file, `features.unit_scale` and the reason.
#[test]
fn a_zero_negative_or_non_finite_pixel_scale_is_refused() {
    for (v, why) in [
        ("0.0", "must be > 0"),
        ("-0.0", "must be > 0"),
        ("-800.0", "must be > 0"),
        ("nan", "not finite"),
        ("inf", "not finite"),
        ("-inf", "not finite"),
        ("1e7", "outside [0.000001, 1000000]"),
        ("1e-7", "outside [0.000001, 1000000]"),
    ] {
        let text = format!("[features]\nunit_scale = {v}\n");
        match load(&text).unwrap_err() {
            ConfigError::Invalid { file, key, reason } => {
                assert_eq!(file, "d.toml");
                assert_eq!(key, "features.unit_scale", "{text}: {reason}");
                assert!(reason.contains(why), "{text}: {reason}");
            }
            other => panic!("{text}: {other}"),
        }
    }
}

/// A valid pixel scale multiplies every feature-unit key (written in normalised units) and
/// nothing else.
#[test]
fn the_pixel_scale_multiplies_every_feature_unit_key() {
    let one = load("").unwrap();
    let px = load("[features]\nunit_scale = 800.0\n").unwrap();
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    assert_eq!(px.unit_scale, 800.0);
    for i in 0..3 {
        assert!(near(px.target_min[i], 800.0 * one.target_min[i]));
        assert!(near(px.target_max[i], 800.0 * one.target_max[i]));
        assert!(near(
            px.estimator.filter.noise[i],
            800.0 * one.estimator.filter.noise[i]
        ));
    }
    assert!(near(px.max_abs_xy, 800.0 * one.max_abs_xy));
    assert!(near(px.max_z, 800.0 * one.max_z));
    assert!(near(px.generator.d1, 800.0 * one.generator.d1));
    assert!(near(px.generator.d2, 800.0 * one.generator.d2));
    assert!(near(
        px.generator.speed_ramp,
        800.0 * one.generator.speed_ramp
    ));
    assert!(near(
        px.generator.max_feature_speed,
        800.0 * one.generator.max_feature_speed
    ));
    assert!(near(
        px.estimator.max_uncertainty,
        800.0 * one.estimator.max_uncertainty
    ));
    assert!(near(
        px.estimator.filter.process_noise,
        640_000.0 * one.estimator.filter.process_noise
    ));
    // Keys in other units are untouched.
    assert_eq!((px.max_accel, px.max_speed), (one.max_accel, one.max_speed));
    assert_eq!(px.generator.c1, one.generator.c1);
    assert_eq!(px.period_ns, one.period_ns);
}

/// Issue 11, "Bad input": a stated camera (`features.camera_rate_hz`) the daemon cannot serve is
/// refused at start, naming the file, the key and the reason with what to change; a camera it
/// can serve is kept, and an absurd statement is refused.
#[test]
fn a_stated_camera_the_daemon_cannot_serve_is_refused() {
    for (text, why) in [
        // Every frame older than the cap on arrival.
        (
            "[servo]\nmax_feature_age_ms = 25.0\n[features]\ncamera_rate_hz = 30.0\n\
             camera_latency_ms = 30.0\n",
            "rejected as old",
        ),
        // Stale between frames: 15 Hz, 40 ms, cap 100 ms.
        (
            "[servo]\nmax_feature_age_ms = 100.0\n[features]\ncamera_rate_hz = 15.0\n\
             camera_latency_ms = 40.0\n",
            "rest between frames",
        ),
        // The prediction too uncertain before the next frame.
        (
            "[estimator]\nprocess_noise = 1e5\n[features]\ncamera_rate_hz = 15.0\n",
            "estimator.max_uncertainty",
        ),
    ] {
        match load(text).unwrap_err() {
            ConfigError::Invalid { file, key, reason } => {
                assert_eq!(
                    (file.as_str(), key.as_str()),
                    ("d.toml", "features.camera_rate_hz")
                );
                assert!(
                    reason.contains(why) && reason.contains("Raise"),
                    "{text}: {reason}"
                );
            }
            other => panic!("{text}: {other}"),
        }
    }
    let c = load("[features]\ncamera_rate_hz = 30.0\ncamera_latency_ms = 40.0\n").unwrap();
    let cam = c.camera.clone().expect("stated");
    assert_eq!((cam.rate_hz, cam.latency_ms), (30.0, 40.0));
    assert!(c.camera_warnings(&cam).is_empty());
    assert_eq!(load("").unwrap().camera, None);
    for (text, key, why) in [
        (
            "[features]\ncamera_rate_hz = nan\n",
            "features.camera_rate_hz",
            "not finite",
        ),
        (
            "[features]\ncamera_rate_hz = -30.0\n",
            "features.camera_rate_hz",
            "outside",
        ),
        (
            "[features]\ncamera_rate_hz = 0.5\n",
            "features.camera_rate_hz",
            "outside",
        ),
        (
            "[features]\ncamera_rate_hz = 1e5\n",
            "features.camera_rate_hz",
            "outside",
        ),
        (
            "[features]\ncamera_rate_hz = 30.0\ncamera_latency_ms = inf\n",
            "features.camera_latency_ms",
            "not finite",
        ),
        (
            "[features]\ncamera_latency_ms = 40.0\n",
            "features.camera_latency_ms",
            "without features.camera_rate_hz",
        ),
    ] {
        refused(text, key, why);
    }
}

/// A slow servo with the hand-state keys left at their defaults is not refused: the default
/// freshness limit becomes two servo periods. A value set below one period still is.
#[test]
fn hand_state_default_age_follows_a_slow_servo() {
    let c = load("[servo]\nrate_hz = 20.0\n").expect("a 20 Hz servo with the defaults");
    assert_eq!(c.hand.gate.max_age_ns, 100_000_000);
    let e = load("[servo]\nrate_hz = 20.0\n[hand_state]\nmax_age_ms = 30.0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("hand_state.max_age_ms"), "{e}");
}

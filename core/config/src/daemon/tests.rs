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
    assert!(d.hand.enabled && !d.hand.stop_collect_on_drift);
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
         [report]\ninterval_ms = 250.0\nlog_intervals = 4\nfinal_path = \"/tmp/r.json\"\n",
    )
    .unwrap();
    assert_eq!(c.trigger, Trigger::FramePoll);
    assert_eq!(c.rt.priority, 0);
    assert_eq!(c.rt.cpu, None);
    assert!(!c.rt.lock_memory && !c.rt.cpu_dma_latency);
    assert_eq!(c.report.interval_ns, 250_000_000);
    assert_eq!(c.report.log_intervals, 4);
    assert_eq!(c.report.final_path, Some(PathBuf::from("/tmp/r.json")));
    let d = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    assert_eq!(d.trigger, Trigger::FixedRate);
    assert_eq!(d.rt.priority, 80);
    assert_eq!(d.rt.prefault_stack_bytes, 256 * 1024);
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

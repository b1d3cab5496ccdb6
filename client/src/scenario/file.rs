//! Scenario files: one TOML document describing one run (schema in `docs/scenarios.md`).
//! Parsed in two stages like every config here: a raw serde document that refuses unknown keys,
//! then validation that refuses impossible values, naming the file, the dotted key and the
//! reason. The `[plant]` and `[daemon]` sections are complete `sim-plant` and `handeyed`
//! configurations, validated by their own validators.

use crate::metrics::MetricParams;
use handeye_config::daemon::{DaemonConfig, RawDaemonConfig, ServoTrigger, WeightsSource};
use handeye_config::plant::{PlantConfig, RawPlantConfig};
use handeye_config::{parse_toml, Check, ConfigError};
use handeye_control::mapping::ControllerKind;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `[scenario]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawHeader {
    /// Short name (used in tables and directory names).
    pub name: String,
    /// One line of what it shows.
    #[serde(default)]
    pub description: String,
    /// Simulated time to run, s.
    pub duration_s: f64,
}

/// One `[[targets]]` entry.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawTarget {
    /// Simulation time at which the target is set, s.
    pub time_s: f64,
    /// The desired feature s* = [x, y, z].
    pub feature: [f64; 3],
}

/// `[metrics]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawMetrics {
    /// Settling band as a fraction of the initial error.
    pub band: f64,
    /// Final window of the steady-state figures, s.
    pub final_window_s: f64,
    /// Start of the RMS and drift window, s.
    pub from_s: f64,
    /// Threshold of the "below threshold" times.
    pub threshold: f64,
}

impl Default for RawMetrics {
    fn default() -> Self {
        let m = MetricParams::default();
        Self {
            band: m.band,
            final_window_s: m.final_window_s,
            from_s: m.from_s,
            threshold: m.threshold,
        }
    }
}

/// The whole raw document.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    /// `[scenario]`.
    pub scenario: RawHeader,
    /// `[[targets]]`: the target schedule.
    #[serde(default)]
    pub targets: Vec<RawTarget>,
    /// `[metrics]`.
    #[serde(default)]
    pub metrics: RawMetrics,
    /// `[plant]`: a `sim-plant` config.
    #[serde(default)]
    pub plant: RawPlantConfig,
    /// `[daemon]`: a `handeyed` config.
    #[serde(default)]
    pub daemon: RawDaemonConfig,
}

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The file it came from.
    pub file: PathBuf,
    /// `[scenario]`.
    pub header: RawHeader,
    /// (time, target), increasing times.
    pub targets: Vec<(f64, [f64; 3])>,
    /// Metric parameters.
    pub metrics: MetricParams,
    /// The validated plant config (the runner projects ground truth with it).
    pub plant: PlantConfig,
    /// The daemon config as written to the run directory.
    pub raw_daemon: RawDaemonConfig,
    /// Its validated form.
    pub daemon: DaemonConfig,
}

/// Prefixes the key of a nested validator's error with its section.
fn nested(e: ConfigError, file: &str, section: &str) -> ConfigError {
    match e {
        ConfigError::Invalid { key, reason, .. } => ConfigError::Invalid {
            file: file.into(),
            key: format!("{section}.{key}"),
            reason,
        },
        ConfigError::Parse { reason, .. } => ConfigError::Parse {
            file: file.into(),
            reason: format!("[{section}]: {reason}"),
        },
        other => other,
    }
}

impl Scenario {
    /// Loads and validates a scenario file. `controller` replaces `daemon.mapping.controller`
    /// (for `scenario compare`); `plant_file` is where the runner will write the plant config,
    /// used as `mapping.oracle_plant` when a calibrated controller names none.
    pub fn load(
        path: &Path,
        controller: Option<ControllerKind>,
        plant_file: &Path,
    ) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Io {
            file: file.clone(),
            cause,
        })?;
        Self::from_toml_str(&text, &file, controller, plant_file)
    }

    /// [`Scenario::load`] from text.
    pub fn from_toml_str(
        text: &str,
        file: &str,
        controller: Option<ControllerKind>,
        plant_file: &Path,
    ) -> Result<Self, ConfigError> {
        let mut raw: RawScenario = parse_toml(text, file)?;
        let c = Check::new(file);
        let h = &raw.scenario;
        if h.name.is_empty()
            || !h
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "_-.".contains(ch))
        {
            return Err(c.err(
                "scenario.name",
                "must be non-empty and use only letters, digits, '_', '-', '.'",
            ));
        }
        let duration = c.positive("scenario.duration_s", h.duration_s, 3600.0)?;
        let m = &raw.metrics;
        let metrics = MetricParams {
            band: c.positive("metrics.band", m.band, 1.0)?,
            final_window_s: c.positive("metrics.final_window_s", m.final_window_s, duration)?,
            from_s: c.range("metrics.from_s", m.from_s, 0.0, duration)?,
            threshold: c.positive("metrics.threshold", m.threshold, 10.0)?,
        };
        if metrics.from_s >= duration {
            return Err(c.err(
                "metrics.from_s",
                format!("{} s is not before the end of the run", metrics.from_s),
            ));
        }
        // The plant.
        let plant = raw
            .plant
            .validate(file)
            .map_err(|e| nested(e, file, "plant"))?;
        // The daemon: the controller override and the oracle's plant file. Paths stay as written:
        // the daemon runs in the runner's working directory, so a relative path means the same
        // to both, and the configuration written beside the results names no checkout.
        if let Some(k) = controller {
            raw.daemon.mapping.controller = k;
        }
        let kind = raw.daemon.mapping.controller;
        if kind.calibrated() && raw.daemon.mapping.oracle_plant.is_empty() {
            raw.daemon.mapping.oracle_plant = plant_file.display().to_string();
        }
        let daemon = raw
            .daemon
            .validate(file)
            .map_err(|e| nested(e, file, "daemon"))?;
        if let WeightsSource::File(p) = &daemon.weights {
            if daemon.mapping.controller.uses_network() && !p.exists() {
                return Err(c.err(
                    "daemon.mapping.weights",
                    format!("weights file {} does not exist", p.display()),
                ));
            }
        }
        if daemon.mapping.controller.uses_network() && daemon.weights == WeightsSource::None {
            return Err(c.err(
                "daemon.mapping.weights",
                "\"none\": the network controller needs a network to track",
            ));
        }
        // The target schedule.
        if raw.targets.is_empty() {
            return Err(c.err("targets", "at least one [[targets]] entry is required"));
        }
        let mut targets = Vec::new();
        let mut last = -1.0;
        for (i, t) in raw.targets.iter().enumerate() {
            let key = format!("targets[{i}].time_s");
            let time = c.range(&key, t.time_s, 0.0, duration)?;
            if time >= duration {
                return Err(c.err(&key, format!("{time} s is not before the end of the run")));
            }
            if time <= last {
                return Err(c.err(&key, "times must increase strictly"));
            }
            last = time;
            let fkey = format!("targets[{i}].feature");
            // Finite here; the range is the daemon's own, in its feature units (pixels too).
            let f = c.vec3(&fkey, t.feature, f64::MIN, f64::MAX)?;
            if !daemon.target_in_range(f) {
                return Err(c.err(
                    &fkey,
                    format!(
                        "{f:?} is outside the daemon's accepted range {:?} .. {:?}",
                        daemon.target_min, daemon.target_max
                    ),
                ));
            }
            targets.push((time, f));
        }
        Ok(Self {
            file: PathBuf::from(file),
            header: raw.scenario,
            targets,
            metrics,
            plant,
            raw_daemon: raw.daemon,
            daemon,
        })
    }

    /// What keeps the `[daemon]` config from tracking the `[plant.camera]` well, worst first
    /// (`docs/method.md` §3a, "Checking a config against a camera").
    pub fn camera_warnings(&self) -> Vec<handeye_config::daemon::camera::CameraWarning> {
        let cam = handeye_config::daemon::camera::CameraSpec::from_plant(&self.plant.camera);
        self.daemon.camera_warnings(&cam)
    }

    /// What the daemon will make of the plant's arm lag (`arm.velocity_lag_ms`): None for an
    /// arm without one or with it stated (`generator.arm_lag_ms` at least half of it); else
    /// (a warning, the text): the daemon measures it from the hand state (not a warning), or
    /// nothing will (a warning: the loop may ring until the ring guard finds it).
    pub fn arm_lag_note(&self) -> Option<(bool, String)> {
        let lag_ms = self.plant.arm.velocity_lag_ms;
        let g = &self.daemon.generator;
        if lag_ms <= 0.0 || g.arm_lag_s * 1e3 >= 0.5 * lag_ms {
            return None;
        }
        let published = self.plant.hand_state.publish;
        let used = self.daemon.hand.enabled;
        Some(if g.measure_arm_lag && published && used {
            (
                false,
                format!(
                    "arm: {lag_ms} ms velocity lag, not stated: the daemon measures it from the \
                     hand state (generator.measure_arm_lag) and slows the loop for it"
                ),
            )
        } else {
            let why = if !g.measure_arm_lag {
                "generator.measure_arm_lag is off"
            } else if !published {
                "the plant publishes no hand state (hand_state.publish = false)"
            } else {
                "the daemon does not read the hand state (hand_state.enable = false)"
            };
            (
                true,
                format!(
                    "warning: arm: {lag_ms} ms velocity lag, neither stated \
                     (generator.arm_lag_ms) nor measured ({why}): the loop may ring at the \
                     acceleration limit until the ring guard finds it; state the lag"
                ),
            )
        })
    }

    /// The controller this run uses.
    pub fn controller(&self) -> ControllerKind {
        self.daemon.mapping.controller
    }

    /// The daemon config file text (every key), with `servo.trigger = "lockstep"` when `lockstep`.
    pub fn daemon_toml_for(&self, lockstep: bool) -> String {
        let mut raw = self.raw_daemon.clone();
        if lockstep {
            // Timing does not matter on the simulated clock, and a SCHED_FIFO thread waiting
            // for ticks would only take CPU time from the plant on a small machine.
            raw.servo.trigger = ServoTrigger::Lockstep;
            // A frame-mode scenario's frame_wait means nothing in lockstep (and is refused).
            raw.servo.frame_wait = None;
            raw.rt.priority = 0;
            raw.rt.cpu = -1;
            raw.rt.cpu_dma_latency = false;
        }
        format!(
            "# handeyed config generated by `handeyectl scenario run` from {}\n{}",
            self.file.display(),
            toml::to_string(&raw).unwrap_or_default()
        )
    }

    /// Lockstep: physics steps per daemon cycle (the plant's `--lockstep-every`). The physics
    /// rate must be a whole multiple of the daemon rate.
    pub fn lockstep_every(&self) -> Result<u64, ConfigError> {
        let p = self.plant.physics.rate_hz;
        let d = self.raw_daemon.servo.rate_hz;
        let every = (p / d).round();
        if every < 1.0 || (every * d - p).abs() > 1e-9 * p {
            return Err(ConfigError::Invalid {
                file: self.file.display().to_string(),
                key: "daemon.servo.rate_hz".into(),
                reason: format!(
                    "{d} Hz: lockstep needs the plant's physics rate ({p} Hz) to be a whole \
                     multiple of the daemon rate"
                ),
            });
        }
        Ok(every as u64)
    }

    /// The plant config file text (every key, commented).
    pub fn plant_toml(&self) -> String {
        self.plant.to_toml()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = "[scenario]\nname = \"t\"\nduration_s = 10.0\n\
                      [[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n";

    fn load(text: &str) -> Result<Scenario, ConfigError> {
        Scenario::from_toml_str(text, "s.toml", None, Path::new("/tmp/p.toml"))
    }

    #[test]
    fn minimal_file_loads_with_defaults() {
        let s = load(OK).unwrap();
        assert_eq!(s.targets, vec![(0.0, [0.0, 0.0, 0.1])]);
        assert_eq!(s.controller(), ControllerKind::Network);
        let d: RawDaemonConfig = parse_toml(&s.daemon_toml_for(false), "d").unwrap();
        assert_eq!(d, s.raw_daemon);
        assert!(PlantConfig::from_toml_str(&s.plant_toml(), "p", &Default::default()).is_ok());
    }

    #[test]
    fn calibrated_controllers_get_the_plant_file() {
        let s = Scenario::from_toml_str(
            OK,
            "s.toml",
            Some(ControllerKind::JacobianOracle),
            Path::new("/run/x/sim-plant.toml"),
        )
        .unwrap();
        assert_eq!(
            s.daemon.mapping.oracle_plant.as_deref(),
            Some(Path::new("/run/x/sim-plant.toml"))
        );
    }

    #[test]
    fn unknown_keys_name_file_and_key() {
        for (extra, key) in [
            ("[plant.camera]\nfocal = 2.0\n", "focal"),
            ("[daemon.generator]\nc3 = 1.0\n", "c3"),
            ("[metrics]\nwindow = 1.0\n", "window"),
            ("[extras]\nx = 1\n", "extras"),
        ] {
            let e = load(&format!("{OK}{extra}")).unwrap_err().to_string();
            assert!(
                e.contains("s.toml") && e.contains(key) && e.contains("unknown field"),
                "{extra}: {e}"
            );
        }
    }

    #[test]
    fn impossible_values_name_file_key_and_reason() {
        for (text, key) in [
            (
                format!("{OK}[plant.camera]\nrate_hz = -1.0\n"),
                "plant.camera.rate_hz",
            ),
            (
                format!("{OK}[daemon.servo]\nrate_hz = -1.0\n"),
                "daemon.servo.rate_hz",
            ),
            (
                format!("{OK}[plant.camera]\npitch_deg = 200.0\n"),
                "plant.object.home",
            ),
            (
                OK.replace("duration_s = 10.0", "duration_s = -1.0"),
                "scenario.duration_s",
            ),
            (
                format!("{OK}[[targets]]\ntime_s = 20.0\nfeature = [0.0, 0.0, 0.1]\n"),
                "targets[1].time_s",
            ),
            (
                format!("{OK}[[targets]]\ntime_s = 0.0\nfeature = [0.0, 0.0, 0.1]\n"),
                "targets[1].time_s",
            ),
            (
                OK.replace("[0.0, 0.0, 0.1]", "[0.0, 0.0, 5.0]"),
                "targets[0].feature",
            ),
            (format!("{OK}[metrics]\nfrom_s = 10.0\n"), "metrics.from_s"),
            (
                format!("{OK}[daemon.mapping]\ncontroller = \"magic\"\n"),
                "daemon.mapping.controller",
            ),
        ] {
            let e = load(&text).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(key), "{text}: {e}");
        }
        let e = load(&format!("{OK}[plant.camera]\npitch_deg = 200.0\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not in the camera's view"), "{e}");
    }

    /// The committed scenario files of issue 3, by path from the repository root.
    fn committed(dir: &str) -> Vec<PathBuf> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
        let mut v: Vec<PathBuf> = std::fs::read_dir(&root)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn the_paper_and_example_scenarios_read_as_before() {
        let files: Vec<PathBuf> = ["scenarios/paper", "scenarios/examples"]
            .iter()
            .flat_map(|d| committed(d))
            .collect();
        assert!(files.len() >= 7, "{files:?}");
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            let raw: RawScenario = parse_toml(&text, &f.display().to_string()).unwrap();
            let p = raw.plant.validate("x").unwrap();
            // None of them names a key added for real cameras: the camera is the ideal one
            // and the sinusoid has no phase or drift.
            assert!(p.camera.is_ideal_timing(), "{f:?}");
            // Nor one added for real arms: the arm is the ideal one.
            assert!(p.arm.is_ideal(), "{f:?}");
            assert!(!p.camera.quantise, "{f:?}");
            assert_eq!(
                p.camera.units,
                handeye_config::plant::FeatureUnits::Normalised
            );
            assert_eq!((p.object.phase_deg, p.object.drift), ([0.0; 3], [0.0; 3]));
            assert!(matches!(
                p.object.frequency_hz,
                handeye_config::plant::Frequency::One(_)
            ));
            // What the runner writes for the plant reads back to the same configuration.
            let again =
                PlantConfig::from_toml_str(&p.to_toml(), "again", &Default::default()).unwrap();
            assert_eq!(again.to_raw(), p.to_raw(), "{f:?}");
        }
    }

    #[test]
    fn real_camera_and_motion_keys_are_accepted() {
        let s = load(&format!(
            "{OK}[plant.camera]\nrate_hz = 30.0\nlatency_ms = 40.0\nnoise_std = 6.25e-4\n\
             quantise = true\nframe_jitter_ms = 2.0\nlatency_jitter_ms = 10.0\n\
             drop_probability = 0.02\nburst_probability = 0.005\nburst_max_frames = 4\n\
             rolling_shutter_ms = 15.0\ndropouts = [[6.0, 0.15]]\n\
             [plant.object]\nmotion = \"sinusoidal\"\namplitude = [0.1, 0.1, 0.0]\n\
             frequency_hz = [0.2, 0.2, 0.0]\nphase_deg = [90.0, 0.0, 0.0]\n\
             drift = [0.0, 0.0, 0.005]\n"
        ))
        .unwrap();
        let c = &s.plant.camera;
        assert_eq!(
            (c.rate_hz, c.latency_ms, c.burst_max_frames),
            (30.0, 40.0, 4)
        );
        assert_eq!(c.dropouts, vec![[6.0, 0.15]]);
        assert_eq!(s.plant.object.frequency_hz.per_axis(), [0.2, 0.2, 0.0]);
        // The generated sim-plant.toml carries every one of them.
        let p = PlantConfig::from_toml_str(&s.plant_toml(), "p", &Default::default()).unwrap();
        assert_eq!(p.to_raw(), s.plant.to_raw());
        // Pixel output: the targets are then in pixels, and must fit the daemon's range.
        let e = load(
            &format!("{OK}[plant.camera]\nunits = \"pixels\"\n")
                .replace("[0.0, 0.0, 0.1]", "[320.0, 240.0, 80.0]"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("targets[0].feature"), "{e}");
        // With the daemon's scale in pixels the same target is inside its range (the range,
        // not a fixed ±100, decides: it once refused every pixel target).
        let s = load(
            &format!(
                "{OK}[plant.camera]\nunits = \"pixels\"\n\
                 [daemon.features]\nunit_scale = 800.0\n"
            )
            .replace("[0.0, 0.0, 0.1]", "[320.0, 240.0, 80.0]"),
        )
        .unwrap();
        assert_eq!(s.targets[0].1, [320.0, 240.0, 80.0]);
    }

    /// `scenario check` on the committed real-camera scenarios: none is a config that cannot
    /// track its camera; a noisy camera is told that the estimator's noise is the ideal camera's
    /// only where the noise is neither configured nor measured online (the default measures it).
    #[test]
    fn the_real_camera_scenarios_are_checked_against_their_cameras() {
        use handeye_config::daemon::camera::Severity;
        let files = committed("scenarios/real-camera");
        assert!(files.len() >= 6, "{files:?}");
        for f in files {
            // The calibrated controller: the weights paths are relative to the repository root.
            let kind = Some(ControllerKind::JacobianOracle);
            let s = Scenario::load(&f, kind, Path::new("/tmp/p.toml")).unwrap();
            let w = s.camera_warnings();
            assert!(
                w.iter().all(|w| w.severity != Severity::CannotTrack),
                "{f:?}: {w:?}"
            );
            let noisy = s.plant.camera.noise_std > 0.0;
            let told = w
                .iter()
                .any(|w| w.text.contains("daemon.estimator.noise_xy"));
            let configured = s.daemon.estimator.filter.noise[0] > 1e-5;
            // The default measures the noise online (session 11): no advice then.
            let measured = s.daemon.estimator.filter.adapt_noise;
            assert_eq!(told, noisy && !configured && !measured, "{f:?}: {w:?}");
        }
        // A scenario whose daemon cannot serve its camera is told so, with the keys.
        let s = load(&format!(
            "{OK}[plant.camera]\nrate_hz = 15.0\nlatency_ms = 100.0\n\
             [daemon.servo]\nmax_feature_age_ms = 120.0\n"
        ))
        .unwrap();
        let w = s.camera_warnings();
        assert_eq!(w[0].severity, Severity::CannotTrack, "{w:?}");
        assert!(
            w[0].text.contains("plant.camera.rate_hz")
                && w[0]
                    .text
                    .contains("Raise daemon.servo.max_feature_age_ms above 168 ms"),
            "{}",
            w[0]
        );
    }

    #[test]
    fn the_real_arm_scenarios_load_and_their_arms_are_not_ideal() {
        let files = committed("scenarios/real-arm");
        assert!(files.len() >= 7, "{files:?}");
        let mut real = 0;
        for f in files {
            let s = Scenario::load(&f, None, Path::new("/tmp/p.toml")).unwrap();
            assert_eq!(s.lockstep_every().unwrap(), 1, "{f:?}");
            real += usize::from(!s.plant.arm.is_ideal());
            // The generated sim-plant.toml carries the arm's keys.
            let p = PlantConfig::from_toml_str(&s.plant_toml(), "p", &Default::default()).unwrap();
            assert_eq!(p.to_raw(), s.plant.to_raw(), "{f:?}");
        }
        assert!(real >= 5, "{real} non-ideal arms");
    }

    #[test]
    fn bad_real_arm_values_name_the_scenario_key() {
        for (extra, key) in [
            (
                "[plant.arm]
velocity_lag_ms = -10.0
",
                "plant.arm.velocity_lag_ms",
            ),
            (
                "[plant.arm]
control_rate_hz = 333.0
",
                "plant.arm.control_rate_hz",
            ),
            (
                "[plant.arm]
stalls = [[1.0, inf]]
",
                "plant.arm.stalls[0][1]",
            ),
            (
                "[plant.arm]
command_rule = \"mean\"
",
                "command_rule",
            ),
        ] {
            let e = load(&format!("{OK}{extra}")).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(key), "{extra}: {e}");
        }
    }

    #[test]
    fn bad_real_camera_values_name_the_scenario_key() {
        for (extra, key) in [
            (
                "[plant.camera]\nframe_jitter_ms = 6.0\n",
                "plant.camera.frame_jitter_ms",
            ),
            (
                "[plant.camera]\ndropouts = [[1.0, -0.1]]\n",
                "plant.camera.dropouts[0][1]",
            ),
            (
                "[plant.camera]\ndrop_probability = 2.0\n",
                "plant.camera.drop_probability",
            ),
            (
                "[plant.object]\nphase_deg = [0.0, 0.0, nan]\n",
                "plant.object.phase_deg[2]",
            ),
        ] {
            let e = load(&format!("{OK}{extra}")).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(key), "{extra}: {e}");
        }
    }
}

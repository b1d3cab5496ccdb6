//! The `[mapping]` controller keys, validated into the controllers' own parameter types, and the
//! start-up loading of the configured mapping (the network's weights, or the calibrated
//! controllers' plant config).

use crate::daemon::{DaemonConfig, RawMapping, WeightsSource};
use crate::plant::PlantConfig;
use crate::{Check, ConfigError, IpcOverrides};
use handeye_control::mapping::adaptive::AdaptiveParams;
use handeye_control::mapping::broyden::BroydenParams;
use handeye_control::mapping::dynamic_broyden::RlsParams;
use handeye_control::mapping::explore::ExploreParams;
use handeye_control::mapping::p_ibvs::PIbvsParams;
use handeye_control::mapping::{Mapping, MappingSettings};
use handeye_control::network::{Mlp, WeightsError};
use std::path::PathBuf;

/// Validates the controller keys of a raw `[mapping]` section. `max_accel` is
/// `limits.max_accel` (the exploration must stay within it).
pub fn validate_mapping(
    m: &RawMapping,
    c: &Check,
    max_accel: f64,
) -> Result<MappingSettings, ConfigError> {
    let controller = m.controller;
    let oracle_plant = (!m.oracle_plant.is_empty()).then(|| PathBuf::from(&m.oracle_plant));
    if controller.calibrated() && oracle_plant.is_none() {
        return Err(c.err(
            "mapping.oracle_plant",
            format!(
                "controller \"{}\" is calibrated: name the plant config it may read",
                controller.name()
            ),
        ));
    }
    // Like every command, the exploration is clamped to limits.max_accel by the controller.
    let _ = max_accel;
    let explore_accel = c.positive("mapping.explore_accel", m.explore_accel, 1000.0)?;
    let explore = ExploreParams {
        accel: explore_accel,
        step_s: c.positive("mapping.explore_step_s", m.explore_step_s, 10.0)?,
    };
    let min_conditioning = c.positive(
        "mapping.broyden_min_conditioning",
        m.broyden_min_conditioning,
        1.0,
    )?;
    let broyden = BroydenParams {
        step: c.positive("mapping.broyden_step", m.broyden_step, 1.0)?,
        min_motion_m: c.positive("mapping.broyden_min_motion_m", m.broyden_min_motion_m, 1.0)?,
        min_conditioning,
        explore,
    };
    let rls = RlsParams {
        forgetting: c.positive("mapping.rls_forgetting", m.rls_forgetting, 1.0)?,
        initial_covariance: c.positive(
            "mapping.rls_initial_covariance",
            m.rls_initial_covariance,
            1e12,
        )?,
        max_covariance: c.positive("mapping.rls_max_covariance", m.rls_max_covariance, 1e15)?,
        min_conditioning,
        explore,
    };
    if rls.max_covariance < 4.0 * rls.initial_covariance {
        return Err(c.err(
            "mapping.rls_max_covariance",
            format!(
                "{} must be at least 4 × rls_initial_covariance (the initial trace)",
                rls.max_covariance
            ),
        ));
    }
    let p_ibvs = PIbvsParams {
        gain: c.positive("mapping.p_ibvs_gain", m.p_ibvs_gain, 1e4)?,
        velocity_time_s: c.positive(
            "mapping.p_ibvs_velocity_time_s",
            m.p_ibvs_velocity_time_s,
            100.0,
        )?,
    };
    let adaptive = AdaptiveParams {
        min_motion_m: c.positive("mapping.adapt_min_motion_m", m.adapt_min_motion_m, 1.0)?,
        max_baseline_s: c.positive("mapping.adapt_max_baseline_s", m.adapt_max_baseline_s, 10.0)?,
        prior_std: c.positive("mapping.adapt_prior_std", m.adapt_prior_std, 100.0)?,
        recall_time_s: c.positive("mapping.adapt_recall_time_s", m.adapt_recall_time_s, 1e9)?,
        max_correction: c.positive(
            "mapping.adapt_max_correction",
            m.adapt_max_correction,
            100.0,
        )?,
        min_conditioning: c.positive(
            "mapping.adapt_min_conditioning",
            m.adapt_min_conditioning,
            1.0,
        )?,
        max_sigma: c.positive("mapping.adapt_max_sigma", m.adapt_max_sigma, 10.0)?,
        model_error: c.range("mapping.adapt_model_error", m.adapt_model_error, 0.0, 10.0)?,
        target_rate: c.positive("mapping.adapt_target_rate", m.adapt_target_rate, 100.0)?,
        target_accel: c.range(
            "mapping.adapt_target_accel",
            m.adapt_target_accel,
            0.0,
            100.0,
        )?,
        deadband: c.range("mapping.adapt_deadband", m.adapt_deadband, 0.0, 10.0)?,
        min_relative_m: c.range(
            "mapping.adapt_min_relative_m",
            m.adapt_min_relative_m,
            0.0,
            1.0,
        )?,
        object_accel: c.range(
            "mapping.adapt_object_accel",
            m.adapt_object_accel,
            0.0,
            100.0,
        )?,
        min_snr: c.range("mapping.adapt_min_snr", m.adapt_min_snr, 0.0, 1e6)?,
        max_nis: c.positive("mapping.adapt_max_nis", m.adapt_max_nis, 1e9)?,
        shrink: m.adapt_shrink,
    };
    if adaptive.deadband >= adaptive.max_correction {
        return Err(c.err(
            "mapping.adapt_deadband",
            format!(
                "{} must be below adapt_max_correction = {} (no correction could apply)",
                adaptive.deadband, adaptive.max_correction
            ),
        ));
    }
    Ok(MappingSettings {
        controller,
        oracle_plant,
        broyden,
        rls,
        p_ibvs,
        extrapolation: m.extrapolation,
        plan_reach: m.plan_reach,
        adaptive,
    })
}

/// Errors while building a mapping at start-up.
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    /// The network's weights could not be loaded.
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// The calibrated controllers' plant config could not be loaded.
    #[error("mapping.oracle_plant: {0}")]
    Plant(#[from] ConfigError),
}

/// Builds the configured mapping: loads the network (`builtin_weights` is the compiled-in
/// JSON) or the calibrated controllers' plant config. `None`: no network (`weights = "none"`
/// with the network controller), so the daemon can collect but not track.
pub fn load_mapping(
    cfg: &DaemonConfig,
    builtin_weights: &str,
) -> Result<Option<Mapping>, MappingError> {
    let s = &cfg.mapping;
    if s.controller.uses_network() {
        let mut net = match &cfg.weights {
            WeightsSource::None => return Ok(None),
            WeightsSource::Builtin => Mlp::from_json(builtin_weights, "<builtin weights>")?,
            WeightsSource::File(p) => Mlp::load(p)?,
        };
        net.set_extrapolation(s.extrapolation);
        net.set_plan_reach(s.plan_reach);
        return Ok(Mapping::from_network(s, net));
    }
    let plant = match &s.oracle_plant {
        Some(p) => Some(PlantConfig::from_file(Some(p), &IpcOverrides::default())?),
        None => None,
    };
    Ok(Mapping::baseline(
        s,
        plant.as_ref().map(PlantConfig::oracle),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_control::mapping::ControllerKind;

    #[test]
    fn adaptive_controller_loads_the_network_with_its_correction() {
        let cfg =
            load_cfg("[mapping]\ncontroller = \"network-adaptive\"\nadapt_max_sigma = 2e-3\n")
                .unwrap();
        assert_eq!(cfg.mapping.adaptive.max_sigma, 2e-3);
        assert!(cfg.policy(true).adaptive && !cfg.policy(false).adaptive);
        let builtin = include_str!("../../../../config/weights/default.json");
        let m = load_mapping(&cfg, builtin).unwrap().unwrap();
        assert_eq!(m.kind(), ControllerKind::NetworkAdaptive);
        assert!(m.describe().starts_with("network-adaptive 9-40-3"));
        // Without a network there is nothing to adapt.
        let none =
            load_cfg("[mapping]\ncontroller = \"network-adaptive\"\nweights = \"none\"\n").unwrap();
        assert!(load_mapping(&none, builtin).unwrap().is_none());
        let e = load_cfg("[mapping]\nadapt_deadband = 5.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("d.toml") && e.contains("mapping.adapt_deadband"),
            "{e}"
        );
    }

    fn load_cfg(text: &str) -> Result<DaemonConfig, ConfigError> {
        DaemonConfig::from_toml_str(text, "d.toml", &IpcOverrides::default())
    }

    #[test]
    fn default_controller_is_network() {
        assert_eq!(
            load_cfg("").unwrap().mapping.controller,
            ControllerKind::Network
        );
    }

    #[test]
    fn bad_controller_keys_are_refused() {
        for (text, key) in [
            ("[mapping]\ncontroller = \"magic\"\n", "mapping.controller"),
            (
                "[mapping]\ncontroller = \"jacobian-oracle\"\n",
                "mapping.oracle_plant",
            ),
            (
                "[mapping]\ncontroller = \"p-ibvs\"\n",
                "mapping.oracle_plant",
            ),
            ("[mapping]\nexplore_accel = 0.0\n", "mapping.explore_accel"),
            ("[mapping]\nbroyden_step = 1.5\n", "mapping.broyden_step"),
            (
                "[mapping]\nrls_forgetting = 0.0\n",
                "mapping.rls_forgetting",
            ),
            ("[mapping]\np_ibvs_gain = -1.0\n", "mapping.p_ibvs_gain"),
            (
                "[mapping]\nadapt_max_correction = 0.0\n",
                "mapping.adapt_max_correction",
            ),
            (
                "[mapping]\nadapt_min_conditioning = 1.5\n",
                "mapping.adapt_min_conditioning",
            ),
            (
                "[mapping]\nadapt_model_error = -0.1\n",
                "mapping.adapt_model_error",
            ),
            (
                "[mapping]\nadapt_min_motion_m = nan\n",
                "mapping.adapt_min_motion_m",
            ),
            (
                "[mapping]\nrls_max_covariance = 10.0\n",
                "mapping.rls_max_covariance",
            ),
        ] {
            let e = load_cfg(text).unwrap_err().to_string();
            assert!(e.contains("d.toml") && e.contains(key), "{text}: {e}");
        }
    }

    #[test]
    fn calibrated_mapping_reads_the_named_plant_file() {
        let dir = std::env::temp_dir().join(format!("handeye-mapping-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plant = dir.join("plant.toml");
        std::fs::write(&plant, "[camera]\nrate_hz = 50.0\n").unwrap();
        let cfg = load_cfg(&format!(
            "[mapping]\ncontroller = \"jacobian-oracle\"\noracle_plant = {:?}\n",
            plant.display().to_string()
        ))
        .unwrap();
        let m = load_mapping(&cfg, "").unwrap().unwrap();
        assert_eq!(m.kind(), ControllerKind::JacobianOracle);
        assert!(m.describe().contains("calibrated"));
        let missing = load_cfg(
            "[mapping]\ncontroller = \"p-ibvs\"\noracle_plant = \"/nonexistent/p.toml\"\n",
        )
        .unwrap();
        let e = load_mapping(&missing, "").unwrap_err().to_string();
        assert!(
            e.contains("oracle_plant") && e.contains("/nonexistent/p.toml"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

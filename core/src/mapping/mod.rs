//! The inverse mappings behind [`InverseMapping`], selectable by `mapping.controller`: the
//! paper's network and the baselines it is compared with (issue 3). Every one but `p-ibvs` sits
//! behind the same velocity generator; they differ only in how a planned feature acceleration
//! becomes a hand acceleration.
//!
//! | `mapping.controller` | Module | What it knows |
//! |---|---|---|
//! | `network` | [`crate::network`] | nothing: trained offline on random motion (the paper) |
//! | `jacobian-oracle` | [`oracle`] | **calibrated**: the plant's real mount and stick |
//! | `broyden` | [`broyden`] | nothing: rank-1 online estimate after an exploratory motion |
//! | `dynamic-broyden` | [`dynamic_broyden`] | nothing: RLS with forgetting plus the target-motion term |
//! | `p-ibvs` | [`p_ibvs`] | **calibrated**: proportional IBVS, no generator, no PI |
//!
//! [`Mapping`] is an enum (static dispatch, no allocation in the cycle). The update formulas
//! and their sources are in `docs/method.md` §10.

pub mod broyden;
pub mod dynamic_broyden;
pub mod explore;
pub mod history;
pub mod mat3;
pub mod oracle;
pub mod p_ibvs;

use crate::config::daemon::{DaemonConfig, RawMapping, WeightsSource};
use crate::config::plant::PlantConfig;
use crate::config::{Check, ConfigError, IpcOverrides};
use crate::controller::{InverseMapping, Observation};
use crate::network::{Mlp, WeightsError};
use crate::vec3::V3;
use broyden::{Broyden, BroydenParams};
use dynamic_broyden::{DynamicBroyden, RlsParams};
use explore::ExploreParams;
use oracle::Oracle;
use p_ibvs::{PIbvs, PIbvsParams};
use std::path::PathBuf;

/// Which controller maps the plan to the hand (`mapping.controller`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The paper's neural network.
    #[default]
    Network,
    /// Calibrated IBVS: the true interaction relation (a yardstick, not the method).
    JacobianOracle,
    /// Online rank-1 Broyden estimate of the image Jacobian.
    Broyden,
    /// RLS Jacobian estimate with forgetting plus the target-motion term.
    DynamicBroyden,
    /// Proportional IBVS with the calibrated Jacobian, no generator and no PI.
    PIbvs,
}

impl ControllerKind {
    /// Every kind, in the order of the results tables.
    pub const ALL: [ControllerKind; 5] = [
        Self::Network,
        Self::JacobianOracle,
        Self::Broyden,
        Self::DynamicBroyden,
        Self::PIbvs,
    ];

    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Network => "network",
            Self::JacobianOracle => "jacobian-oracle",
            Self::Broyden => "broyden",
            Self::DynamicBroyden => "dynamic-broyden",
            Self::PIbvs => "p-ibvs",
        }
    }

    /// The label shown to people: the calibrated ones say so.
    pub fn label(self) -> &'static str {
        match self {
            Self::Network => "network",
            Self::JacobianOracle => "calibrated (jacobian-oracle)",
            Self::Broyden => "broyden",
            Self::DynamicBroyden => "dynamic-broyden",
            Self::PIbvs => "calibrated p-ibvs",
        }
    }

    /// True for the controllers that read the plant's real parameters.
    pub fn calibrated(self) -> bool {
        matches!(self, Self::JacobianOracle | Self::PIbvs)
    }

    /// Parses the config spelling.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// The validated `[mapping]` controller keys.
#[derive(Debug, Clone, PartialEq)]
pub struct MappingSettings {
    /// The controller.
    pub controller: ControllerKind,
    /// The plant config the calibrated controllers read (required for them).
    pub oracle_plant: Option<PathBuf>,
    /// Broyden.
    pub broyden: BroydenParams,
    /// Dynamic Broyden.
    pub rls: RlsParams,
    /// P-IBVS.
    pub p_ibvs: PIbvsParams,
}

impl Default for MappingSettings {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Network,
            oracle_plant: None,
            broyden: BroydenParams::default(),
            rls: RlsParams::default(),
            p_ibvs: PIbvsParams::default(),
        }
    }
}

/// Validates the controller keys of a raw `[mapping]` section. `max_accel` is
/// `limits.max_accel` (the exploration must stay within it).
pub fn validate(m: &RawMapping, c: &Check, max_accel: f64) -> Result<MappingSettings, ConfigError> {
    let controller = ControllerKind::parse(&m.controller).ok_or_else(|| {
        c.err(
            "mapping.controller",
            format!(
                "unknown controller {:?}; use one of {}",
                m.controller,
                ControllerKind::ALL
                    .map(|k| format!("\"{}\"", k.name()))
                    .join(", ")
            ),
        )
    })?;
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
    Ok(MappingSettings {
        controller,
        oracle_plant,
        broyden,
        rls,
        p_ibvs,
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

/// One of the controllers, statically dispatched.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum Mapping {
    /// The paper's network.
    Network(Mlp),
    /// Calibrated IBVS.
    Calibrated(Oracle),
    /// Static Broyden.
    Broyden(Broyden),
    /// Dynamic Broyden (RLS).
    DynamicBroyden(DynamicBroyden),
    /// Calibrated proportional IBVS.
    PIbvs(PIbvs),
}

impl Mapping {
    /// Which controller this is.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Network(_) => ControllerKind::Network,
            Self::Calibrated(_) => ControllerKind::JacobianOracle,
            Self::Broyden(_) => ControllerKind::Broyden,
            Self::DynamicBroyden(_) => ControllerKind::DynamicBroyden,
            Self::PIbvs(_) => ControllerKind::PIbvs,
        }
    }

    /// A one-line description for logs and `--check`.
    pub fn describe(&self) -> String {
        match self {
            Self::Network(n) => format!("network 9-{}-3", n.hidden()),
            m => m.kind().label().to_string(),
        }
    }

    /// A non-network mapping from validated settings and, for the calibrated ones, a plant.
    pub fn baseline(s: &MappingSettings, plant: Option<&PlantConfig>) -> Option<Self> {
        Some(match s.controller {
            ControllerKind::Network => return None,
            ControllerKind::JacobianOracle => Self::Calibrated(Oracle::from_plant(plant?)),
            ControllerKind::PIbvs => Self::PIbvs(PIbvs::new(Oracle::from_plant(plant?), s.p_ibvs)),
            ControllerKind::Broyden => Self::Broyden(Broyden::new(s.broyden)),
            ControllerKind::DynamicBroyden => Self::DynamicBroyden(DynamicBroyden::new(s.rls)),
        })
    }
}

/// Builds the configured mapping: loads the network (`builtin_weights` is the compiled-in
/// JSON) or the calibrated controllers' plant config. `None`: no network (`weights = "none"`
/// with the network controller), so the daemon can collect but not track.
pub fn load(cfg: &DaemonConfig, builtin_weights: &str) -> Result<Option<Mapping>, MappingError> {
    let s = &cfg.mapping;
    if s.controller == ControllerKind::Network {
        return Ok(match &cfg.weights {
            WeightsSource::None => None,
            WeightsSource::Builtin => Some(Mapping::Network(Mlp::from_json(
                builtin_weights,
                "<builtin weights>",
            )?)),
            WeightsSource::File(p) => Some(Mapping::Network(Mlp::load(p)?)),
        });
    }
    let plant = match &s.oracle_plant {
        Some(p) => Some(PlantConfig::from_file(Some(p), &IpcOverrides::default())?),
        None => None,
    };
    Ok(Mapping::baseline(s, plant.as_ref()))
}

impl InverseMapping for Mapping {
    #[inline]
    fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        match self {
            Self::Network(n) => n.forward(s, v, dv),
            Self::Calibrated(o) => o.accel(s, v, dv),
            Self::Broyden(b) => b.map(dv),
            Self::DynamicBroyden(d) => d.map(dv),
            Self::PIbvs(p) => p.oracle.accel(s, v, dv),
        }
    }

    #[inline]
    fn observe(&mut self, o: &Observation) -> Option<V3> {
        match self {
            Self::Network(_) | Self::Calibrated(_) => None,
            Self::Broyden(b) => b.observe(o),
            Self::DynamicBroyden(d) => d.observe(o),
            Self::PIbvs(p) => Some(p.command(o)),
        }
    }

    #[inline]
    fn has_bias(&self) -> bool {
        matches!(self, Self::Network(_))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::daemon::DaemonConfig;

    fn load_cfg(text: &str) -> Result<DaemonConfig, ConfigError> {
        DaemonConfig::from_toml_str(text, "d.toml", &IpcOverrides::default())
    }

    #[test]
    fn controller_names_round_trip_and_default_is_network() {
        for k in ControllerKind::ALL {
            assert_eq!(ControllerKind::parse(k.name()), Some(k));
        }
        assert_eq!(
            load_cfg("").unwrap().mapping.controller,
            ControllerKind::Network
        );
        assert!(ControllerKind::JacobianOracle
            .label()
            .contains("calibrated"));
        assert!(ControllerKind::PIbvs.label().contains("calibrated"));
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
        let m = load(&cfg, "").unwrap().unwrap();
        assert_eq!(m.kind(), ControllerKind::JacobianOracle);
        assert!(m.describe().contains("calibrated"));
        let missing = load_cfg(
            "[mapping]\ncontroller = \"p-ibvs\"\noracle_plant = \"/nonexistent/p.toml\"\n",
        )
        .unwrap();
        let e = load(&missing, "").unwrap_err().to_string();
        assert!(
            e.contains("oracle_plant") && e.contains("/nonexistent/p.toml"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

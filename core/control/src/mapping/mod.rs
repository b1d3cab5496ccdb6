//! The inverse mappings behind [`InverseMapping`], selectable by `mapping.controller`: the
//! paper's network and the baselines it is compared with (issue 3). Every one but `p-ibvs` sits
//! behind the same velocity generator; they differ only in how a planned feature acceleration
//! becomes a hand acceleration.
//!
//! | `mapping.controller` | Module | What it knows |
//! |---|---|---|
//! | `network` | [`crate::network`] | nothing: trained offline on random motion (the paper) |
//! | `network-adaptive` | [`adaptive`] | nothing: the network, with an output correction identified online |
//! | `jacobian-oracle` | [`oracle`] | **calibrated**: the plant's real mount and stick |
//! | `broyden` | [`broyden`] | nothing: rank-1 online estimate after an exploratory motion |
//! | `dynamic-broyden` | [`dynamic_broyden`] | nothing: RLS with forgetting plus the target-motion term |
//! | `p-ibvs` | [`p_ibvs`] | **calibrated**: proportional IBVS, no generator, no PI |
//!
//! [`Mapping`] is an enum (static dispatch, no allocation in the cycle). The update formulas
//! and their sources are in `docs/method.md` §10.

pub mod adaptive;
pub mod broyden;
pub mod dynamic_broyden;
pub mod explore;
pub mod history;
pub mod mat3;
pub mod oracle;
pub mod p_ibvs;

mod inverse;
pub use inverse::{InverseMapping, Observation};

use crate::network::Mlp;
use adaptive::{AdaptiveNetwork, AdaptiveParams, AdaptiveStatus};
use broyden::{Broyden, BroydenParams};
use dynamic_broyden::{DynamicBroyden, RlsParams};
use handeye_contract::vec3::V3;
use oracle::Oracle;
use p_ibvs::{PIbvs, PIbvsParams};
use std::path::PathBuf;

/// Which controller maps the plan to the hand (`mapping.controller`). Read and written by
/// serde as its config spelling ([`ControllerKind::name`]).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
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
    /// The network with a constant output correction identified online (issue 13).
    NetworkAdaptive,
}

impl ControllerKind {
    /// Every kind, in the order of the results tables.
    pub const ALL: [ControllerKind; 6] = [
        Self::Network,
        Self::NetworkAdaptive,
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
            Self::NetworkAdaptive => "network-adaptive",
        }
    }

    /// True for the controllers that run the trained network (and need its weights).
    pub fn uses_network(self) -> bool {
        matches!(self, Self::Network | Self::NetworkAdaptive)
    }

    /// The label shown to people: the calibrated ones say so.
    pub fn label(self) -> &'static str {
        match self {
            Self::Network => "network",
            Self::JacobianOracle => "calibrated (jacobian-oracle)",
            Self::Broyden => "broyden",
            Self::DynamicBroyden => "dynamic-broyden",
            Self::PIbvs => "calibrated p-ibvs",
            Self::NetworkAdaptive => "network-adaptive",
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
    /// The network outside its training range (`mapping.extrapolation`).
    pub extrapolation: crate::network::Extrapolation,
    /// A plan beyond the network's box of trained accelerations (`mapping.plan_reach`).
    pub plan_reach: crate::network::PlanReach,
    /// The adaptive network's online correction.
    pub adaptive: AdaptiveParams,
}

impl Default for MappingSettings {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Network,
            oracle_plant: None,
            broyden: BroydenParams::default(),
            rls: RlsParams::default(),
            p_ibvs: PIbvsParams::default(),
            extrapolation: crate::network::Extrapolation::default(),
            plan_reach: crate::network::PlanReach::default(),
            adaptive: AdaptiveParams::default(),
        }
    }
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
    /// The network with its online output correction.
    NetworkAdaptive(AdaptiveNetwork),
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
            Self::NetworkAdaptive(_) => ControllerKind::NetworkAdaptive,
        }
    }

    /// A one-line description for logs and `--check`.
    pub fn describe(&self) -> String {
        match self {
            Self::Network(n) => format!("network 9-{}-3", n.hidden()),
            Self::NetworkAdaptive(a) => {
                format!("network-adaptive 9-{}-3", a.network().hidden())
            }
            m => m.kind().label().to_string(),
        }
    }

    /// A non-network mapping from validated settings and, for the calibrated ones, the
    /// plant's calibrated model (`handeye-config` builds it from a plant config).
    pub fn baseline(s: &MappingSettings, oracle: Option<Oracle>) -> Option<Self> {
        Some(match s.controller {
            ControllerKind::Network | ControllerKind::NetworkAdaptive => return None,
            ControllerKind::JacobianOracle => Self::Calibrated(oracle?),
            ControllerKind::PIbvs => Self::PIbvs(PIbvs::new(oracle?, s.p_ibvs)),
            ControllerKind::Broyden => Self::Broyden(Broyden::new(s.broyden)),
            ControllerKind::DynamicBroyden => Self::DynamicBroyden(DynamicBroyden::new(s.rls)),
        })
    }
}

impl Mapping {
    /// The mapping of `s.controller` for a trained network: the network itself, or the
    /// network with its online correction. None for the other controllers.
    pub fn from_network(s: &MappingSettings, net: Mlp) -> Option<Self> {
        match s.controller {
            ControllerKind::Network => Some(Self::Network(net)),
            ControllerKind::NetworkAdaptive => {
                Some(Self::NetworkAdaptive(AdaptiveNetwork::new(net, s.adaptive)))
            }
            _ => None,
        }
    }
}

impl InverseMapping for Mapping {
    #[inline]
    fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        match self {
            Self::Network(n) => n.evaluate_plan(s, v, dv),
            Self::Calibrated(o) => o.accel(s, v, dv),
            Self::Broyden(b) => b.map(dv),
            Self::DynamicBroyden(d) => d.map(dv),
            Self::PIbvs(p) => p.oracle.accel(s, v, dv),
            Self::NetworkAdaptive(a) => a.map(s, v, dv),
        }
    }

    #[inline]
    fn observe(&mut self, o: &Observation) -> Option<V3> {
        match self {
            Self::Network(_) | Self::Calibrated(_) => None,
            Self::Broyden(b) => b.observe(o),
            Self::DynamicBroyden(d) => d.observe(o),
            Self::PIbvs(p) => Some(p.command(o)),
            Self::NetworkAdaptive(a) => {
                a.observe(o);
                None
            }
        }
    }

    #[inline]
    fn has_bias(&self) -> bool {
        matches!(self, Self::Network(_) | Self::NetworkAdaptive(_))
    }

    fn adaptation(&self) -> Option<AdaptiveStatus> {
        match self {
            Self::NetworkAdaptive(a) => Some(a.status()),
            _ => None,
        }
    }

    fn reset_adaptation(&mut self) -> bool {
        match self {
            Self::NetworkAdaptive(a) => {
                a.reset();
                true
            }
            _ => false,
        }
    }

    #[inline]
    fn outside(&self) -> u32 {
        match self {
            Self::Network(n) => n.outside(),
            Self::NetworkAdaptive(a) => a.outside(),
            _ => 0,
        }
    }

    #[inline]
    fn feedforward(&self) -> bool {
        !matches!(self, Self::Broyden(_) | Self::DynamicBroyden(_))
    }

    #[inline]
    fn learns_online(&self) -> bool {
        match self {
            Self::Broyden(_) | Self::DynamicBroyden(_) => true,
            Self::NetworkAdaptive(a) => a.learns_online(),
            _ => false,
        }
    }

    #[inline]
    fn plan_scale(&self, s: V3, dv: V3) -> f64 {
        match self {
            Self::Network(n) => n.plan_scale(s, dv),
            Self::NetworkAdaptive(a) => a.plan_scale(s, dv),
            _ => 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_names_round_trip() {
        for k in ControllerKind::ALL {
            assert_eq!(ControllerKind::parse(k.name()), Some(k));
        }
        assert_eq!(ControllerKind::parse("magic"), None);
        // serde's spelling is the same.
        for k in ControllerKind::ALL {
            let json = serde_json::to_string(&k).unwrap();
            assert_eq!(json, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<ControllerKind>(&json).unwrap(), k);
        }
        assert!(ControllerKind::JacobianOracle
            .label()
            .contains("calibrated"));
        assert!(ControllerKind::PIbvs.label().contains("calibrated"));
        assert!(ControllerKind::ALL
            .iter()
            .all(|k| k.calibrated() == k.label().contains("calibrated")));
    }
}

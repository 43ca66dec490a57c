//! fg-assoc: data association of anonymous detections to targets, behind one
//! [`Associator`] trait, registered by name (`jpda`, `gnn`, `pda`, `none`, `oracle`).
//!
//! - [`problem`]: one scan (targets, detections, `P_D`, `P_G`, gate, clutter density);
//! - [`gating`]: the shared front half: innovations on the measurement manifold, gates, log
//!   scores, clusters;
//! - [`jpda`], [`gnn`], [`pda`], [`none`], [`oracle`]: the methods; [`assignment`]: Hungarian
//!   and Murty;
//! - [`weights`]: from probabilities to factor weights; [`metrics`]: identity metrics.

pub mod assignment;
pub mod gating;
pub mod gnn;
pub mod jpda;
pub mod metrics;
pub mod none;
pub mod oracle;
pub mod pda;
pub mod problem;
pub mod weights;

use fg_core::registry::{deserialize_section, BuildError};
use serde::Serialize;

pub use gating::Hypotheses;
pub use jpda::JpdaSettings;
pub use problem::{Scan, Space};

/// Errors of association, naming the field or targets.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssocError {
    #[error("{path}: {message}")]
    Field { path: String, message: String },
    #[error(
        "no feasible joint event for targets {targets:?} (P_D·P_G = 1 and too few detections)"
    )]
    Infeasible { targets: Vec<usize> },
}

/// The result for one scan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Association {
    /// `beta[j][t]`: probability that detection `j` comes from target `t`.
    pub beta: Vec<Vec<f64>>,
    /// `beta0[t]`: probability that target `t` was not detected.
    pub beta0: Vec<f64>,
    /// GNN: per target the detection index, or `None` for missed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub assignment: Option<Vec<Option<usize>>>,
    /// GNN: the assignment's total cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cost: Option<f64>,
    /// Approximate JPDA: a lower bound on the probability mass the kept events cover.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covered_mass: Option<f64>,
    #[serde(skip)]
    pub clusters: usize,
}

impl Association {
    pub fn empty(n_detections: usize, n_targets: usize) -> Self {
        Self {
            beta: vec![vec![0.0; n_targets]; n_detections],
            beta0: vec![0.0; n_targets],
            assignment: None,
            cost: None,
            covered_mass: None,
            clusters: 0,
        }
    }
}

/// An association method.
pub trait Associator: Send + Sync {
    fn name(&self) -> &'static str;
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError>;
}

struct Jpda(JpdaSettings);
struct Gnn;
struct Pda;
struct NoAssociation;
struct Oracle;

impl Associator for Jpda {
    fn name(&self) -> &'static str {
        "jpda"
    }
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError> {
        jpda::jpda(&Hypotheses::new(scan), &self.0)
    }
}
impl Associator for Gnn {
    fn name(&self) -> &'static str {
        "gnn"
    }
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError> {
        gnn::gnn(&Hypotheses::new(scan))
    }
}
impl Associator for Pda {
    fn name(&self) -> &'static str {
        "pda"
    }
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError> {
        Ok(pda::pda(&Hypotheses::new(scan)))
    }
}
impl Associator for NoAssociation {
    fn name(&self) -> &'static str {
        "none"
    }
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError> {
        Ok(none::none(&Hypotheses::new(scan)))
    }
}
impl Associator for Oracle {
    fn name(&self) -> &'static str {
        "oracle"
    }
    fn associate(&self, scan: &Scan) -> Result<Association, AssocError> {
        oracle::oracle(scan)
    }
}

/// Builds an associator from its configuration.
pub type AssociatorBuildFn = fn(&serde_json::Value) -> Result<Box<dyn Associator>, BuildError>;

fg_core::plugin_category!(
    /// A registered association method.
    AssociatorPlugin,
    "associator",
    AssociatorBuildFn
);

/// All registered associators.
pub fn associator_plugins() -> Vec<&'static AssociatorPlugin> {
    AssociatorPlugin::all()
}

/// Builds the associator registered under `name`.
pub fn build_associator(
    name: &str,
    config: &serde_json::Value,
) -> Result<Box<dyn Associator>, BuildError> {
    (AssociatorPlugin::find(name)?.build)(config)
}

#[derive(Serialize, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct NoSettings {}

fn empty() -> serde_json::Value {
    serde_json::json!({})
}

macro_rules! simple {
    ($f:ident, $ty:expr) => {
        fn $f(v: &serde_json::Value) -> Result<Box<dyn Associator>, BuildError> {
            let _: NoSettings = deserialize_section("config", v)?;
            Ok(Box::new($ty))
        }
    };
}
simple!(build_gnn, Gnn);
simple!(build_pda, Pda);
simple!(build_none, NoAssociation);
simple!(build_oracle, Oracle);

fn build_jpda(v: &serde_json::Value) -> Result<Box<dyn Associator>, BuildError> {
    let s: JpdaSettings = deserialize_section("config", v)?;
    let field = |path: &str, message: String| BuildError::Field {
        section: "config",
        path: path.into(),
        message,
    };
    if s.k_best == 0 || s.k_best > jpda::MAX_K_BEST {
        return Err(field(
            "k_best",
            format!(
                "must be 1 to {} (each kept event is one more assignment solve and holds its \
                 matching), found {}",
                jpda::MAX_K_BEST,
                s.k_best
            ),
        ));
    }
    if s.max_exact_targets > jpda::MAX_EXACT_TARGETS {
        return Err(field(
            "max_exact_targets",
            format!(
                "must be at most {} (the exact sum visits 2^n target sets per detection), found {}",
                jpda::MAX_EXACT_TARGETS,
                s.max_exact_targets
            ),
        ));
    }
    Ok(Box::new(Jpda(s)))
}

fn jpda_default() -> serde_json::Value {
    serde_json::to_value(JpdaSettings::default()).unwrap_or_default()
}

inventory::submit! {
    AssociatorPlugin {
        name: "jpda",
        description: "Joint probabilistic data association, exact per cluster (Murty k-best above max_exact_targets)",
        config_fields: <JpdaSettings as fg_core::Schema>::fields,
        default_config: jpda_default,
        build: build_jpda,
    }
}
inventory::submit! {
    AssociatorPlugin { name: "gnn", description: "Global nearest neighbour: optimal joint assignment (Hungarian) on the augmented cost matrix", config_fields: <fg_core::NoConfig as fg_core::Schema>::fields, default_config: empty, build: build_gnn }
}
inventory::submit! {
    AssociatorPlugin { name: "pda", description: "Probabilistic data association, each target on its own", config_fields: <fg_core::NoConfig as fg_core::Schema>::fields, default_config: empty, build: build_pda }
}
inventory::submit! {
    AssociatorPlugin { name: "none", description: "No association: every gated detection to every target with weight 1 (the paper's case 3)", config_fields: <fg_core::NoConfig as fg_core::Schema>::fields, default_config: empty, build: build_none }
}
inventory::submit! {
    AssociatorPlugin { name: "oracle", description: "True identities (the paper's case 2); needs the scan's truth", config_fields: <fg_core::NoConfig as fg_core::Schema>::fields, default_config: empty, build: build_oracle }
}

/// Call once from a binary so the linker keeps this crate's registrations.
#[inline(never)]
pub fn link() {
    std::hint::black_box(associator_plugins as fn() -> _);
}

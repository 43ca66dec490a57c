//! The factor graph: factors under stable handles, its cost and its sparsity structure.
//!
//! Cost convention (GTSAM's `NonlinearFactorGraph::error`): `½ Σ ‖W r‖²` over the factors, with
//! each factor's weight and robust kernel applied (see [`crate::factor`]).

use serde::{Deserialize, Serialize};

use crate::factor::{error_with, format_keys, validate_factor, Factor, FactorError};
use crate::key::Key;
use crate::values::Values;

/// A stable handle to a factor: it stays valid while other factors are added or removed, and
/// is never reused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FactorId(pub u64);

impl std::fmt::Display for FactorId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "f{}", self.0)
    }
}

/// Errors of graph operations, naming the factor.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    #[error("factor {id} ({kind} on [{keys}]): {source}")]
    Factor {
        id: FactorId,
        kind: &'static str,
        keys: String,
        source: FactorError,
    },
    #[error("{0}")]
    Format(String),
    #[error("graph file version {found} is not supported (this build reads version {supported})")]
    Version { found: u32, supported: u32 },
}

/// The serialised format's name and version.
pub const GRAPH_FORMAT: &str = "fg-graph";
pub const GRAPH_VERSION: u32 = 1;

/// Factors under handles that are never reused. Removal is `O(live)` and iteration visits only
/// live factors, so a sliding window that adds and removes factors for hours costs the same per
/// step as in its first minute (the dead prefix of the slots is trimmed).
#[derive(Default, Clone)]
pub struct FactorGraph {
    /// Slot `i` holds the factor with handle `base + i`.
    slots: std::collections::VecDeque<Option<Box<dyn Factor>>>,
    base: u64,
    /// Handles of the live factors, increasing.
    live: Vec<FactorId>,
}

impl std::fmt::Debug for FactorGraph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FactorGraph")
            .field("factors", &self.live.len())
            .finish()
    }
}

impl FactorGraph {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.live.len()
    }

    pub fn is_empty(&self) -> bool {
        self.live.is_empty()
    }

    /// Adds a validated factor.
    pub fn add(&mut self, factor: Box<dyn Factor>) -> Result<FactorId, GraphError> {
        let id = FactorId(self.base + self.slots.len() as u64);
        validate_factor(factor.as_ref()).map_err(|source| GraphError::Factor {
            id,
            kind: factor.kind(),
            keys: format_keys(factor.keys()),
            source,
        })?;
        self.slots.push_back(Some(factor));
        self.live.push(id);
        Ok(id)
    }

    fn slot(&self, id: FactorId) -> Option<usize> {
        id.0.checked_sub(self.base).map(|i| i as usize)
    }

    pub fn remove(&mut self, id: FactorId) -> Option<Box<dyn Factor>> {
        let i = self.slot(id)?;
        let f = self.slots.get_mut(i)?.take()?;
        if let Ok(p) = self.live.binary_search(&id) {
            self.live.remove(p);
        }
        while let Some(None) = self.slots.front() {
            self.slots.pop_front();
            self.base += 1;
        }
        Some(f)
    }

    pub fn get(&self, id: FactorId) -> Option<&dyn Factor> {
        self.slots.get(self.slot(id)?)?.as_deref()
    }

    pub fn get_mut(&mut self, id: FactorId) -> Option<&mut Box<dyn Factor>> {
        let i = self.slot(id)?;
        self.slots.get_mut(i)?.as_mut()
    }

    /// Live factors in handle order.
    pub fn iter(&self) -> impl Iterator<Item = (FactorId, &dyn Factor)> {
        self.live.iter().map(|&id| {
            let f = self.slots[(id.0 - self.base) as usize]
                .as_deref()
                .expect("live handle has a factor");
            (id, f)
        })
    }

    /// The sparsity structure: the keys each live factor touches.
    pub fn structure(&self) -> impl Iterator<Item = (FactorId, &[Key])> {
        self.iter().map(|(id, f)| (id, f.keys()))
    }

    /// Handles of the factors touching `key`.
    pub fn factors_of(&self, key: Key) -> Vec<FactorId> {
        self.iter()
            .filter(|(_, f)| f.keys().contains(&key))
            .map(|(id, _)| id)
            .collect()
    }

    /// `Σ_f w_f ρ_f(‖W_f r_f‖)`, `½‖W r‖²` for factors without a kernel.
    pub fn error(&self, values: &Values) -> Result<f64, GraphError> {
        let mut buf = Vec::new();
        let mut total = 0.0;
        for (id, f) in self.iter() {
            buf.resize(f.dim(), 0.0);
            total += error_with(f, values, &mut buf).map_err(|source| GraphError::Factor {
                id,
                kind: f.kind(),
                keys: format_keys(f.keys()),
                source,
            })?;
        }
        Ok(total)
    }

    /// Saves the graph and values as versioned JSON. Handles are renumbered densely on load.
    pub fn to_json(&self, values: &Values) -> Result<String, GraphError> {
        let doc = GraphDocRef {
            format: GRAPH_FORMAT,
            version: GRAPH_VERSION,
            factors: self.iter().map(|(_, f)| f).collect(),
            values,
        };
        serde_json::to_string_pretty(&doc).map_err(|e| GraphError::Format(e.to_string()))
    }

    /// Loads what [`FactorGraph::to_json`] wrote; every factor is validated.
    pub fn from_json(s: &str) -> Result<(FactorGraph, Values), GraphError> {
        let head: GraphHead = serde_json::from_str(s)
            .map_err(|e| GraphError::Format(format!("not an fg-graph document: {e}")))?;
        if head.format != GRAPH_FORMAT {
            return Err(GraphError::Format(format!(
                "format is {:?}, expected {GRAPH_FORMAT:?}",
                head.format
            )));
        }
        if head.version != GRAPH_VERSION {
            return Err(GraphError::Version {
                found: head.version,
                supported: GRAPH_VERSION,
            });
        }
        let de = &mut serde_json::Deserializer::from_str(s);
        let doc: GraphDoc = serde_path_to_error::deserialize(de)
            .map_err(|e| GraphError::Format(format!("at {}: {}", e.path(), e.inner())))?;
        let mut g = FactorGraph::new();
        for f in doc.factors {
            g.add(f)?;
        }
        Ok((g, doc.values))
    }
}

#[derive(Deserialize)]
struct GraphHead {
    format: String,
    version: u32,
}

#[derive(Serialize)]
struct GraphDocRef<'a> {
    format: &'static str,
    version: u32,
    factors: Vec<&'a dyn Factor>,
    values: &'a Values,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphDoc {
    #[allow(dead_code)]
    format: String,
    #[allow(dead_code)]
    version: u32,
    factors: Vec<Box<dyn Factor>>,
    values: Values,
}

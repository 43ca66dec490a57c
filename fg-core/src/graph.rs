//! The factor graph: factors under stable handles, its cost and its sparsity structure.
//!
//! Cost convention (GTSAM's `NonlinearFactorGraph::error`): `½ Σ ‖W r‖²` over the factors, with
//! each factor's weight and robust kernel applied (see [`crate::factor`]).

use serde::{Deserialize, Serialize};

use crate::factor::{evaluate_whitened, format_keys, validate_factor, Factor, FactorError};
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

/// Factors under handles that are never reused. Only live factors are stored, in handle order
/// (lookup by binary search, removal `O(live)`), so a sliding window that adds and removes
/// factors for hours costs the same per step as in its first minute.
#[derive(Default, Clone)]
pub struct FactorGraph {
    /// The live factors, by increasing handle.
    factors: Vec<(FactorId, Box<dyn Factor>)>,
    /// The next handle.
    next: u64,
}

impl std::fmt::Debug for FactorGraph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FactorGraph")
            .field("factors", &self.factors.len())
            .finish()
    }
}

impl FactorGraph {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.factors.len()
    }

    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }

    /// Adds a validated factor.
    pub fn add(&mut self, factor: Box<dyn Factor>) -> Result<FactorId, GraphError> {
        let id = FactorId(self.next);
        validate_factor(factor.as_ref()).map_err(|source| GraphError::Factor {
            id,
            kind: factor.kind(),
            keys: format_keys(factor.keys()),
            source,
        })?;
        self.factors.push((id, factor));
        self.next += 1;
        Ok(id)
    }

    fn position(&self, id: FactorId) -> Option<usize> {
        self.factors.binary_search_by_key(&id, |(i, _)| *i).ok()
    }

    pub fn remove(&mut self, id: FactorId) -> Option<Box<dyn Factor>> {
        let p = self.position(id)?;
        Some(self.factors.remove(p).1)
    }

    /// Removes every factor of `ids` in one pass (`O(live + ids log ids)`); returns how many
    /// were live.
    pub fn remove_all(&mut self, ids: &[FactorId]) -> usize {
        let mut sorted = ids.to_vec();
        sorted.sort_unstable();
        let before = self.factors.len();
        self.factors
            .retain(|(id, _)| sorted.binary_search(id).is_err());
        before - self.factors.len()
    }

    pub fn get(&self, id: FactorId) -> Option<&dyn Factor> {
        self.position(id).map(|p| self.factors[p].1.as_ref())
    }

    /// [`get`](Self::get) when the caller knows where the factor probably is (its position in
    /// [`iter`](Self::iter) order): `O(1)` when right, a binary search otherwise.
    pub fn get_hinted(&self, id: FactorId, hint: usize) -> Option<&dyn Factor> {
        match self.factors.get(hint) {
            Some((i, f)) if *i == id => Some(f.as_ref()),
            _ => self.get(id),
        }
    }

    pub fn get_mut(&mut self, id: FactorId) -> Option<&mut Box<dyn Factor>> {
        let p = self.position(id)?;
        Some(&mut self.factors[p].1)
    }

    /// Live factors in handle order.
    pub fn iter(&self) -> impl Iterator<Item = (FactorId, &dyn Factor)> {
        self.factors.iter().map(|(id, f)| (*id, f.as_ref()))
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
            total += evaluate_whitened(f, values, &mut buf, None).map_err(|source| {
                GraphError::Factor {
                    id,
                    kind: f.kind(),
                    keys: format_keys(f.keys()),
                    source,
                }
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

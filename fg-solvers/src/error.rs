//! Solver errors, naming the variables and factors involved.

use fg_core::{BuildError, GraphError, Key, ValuesError};

/// A variable the factors do not determine, with the tangent directions left free and the
/// factors around it.
#[derive(Debug, Clone, PartialEq)]
pub struct Unconstrained {
    pub key: Key,
    /// Tangent components (0-based) without information.
    pub directions: Vec<usize>,
    /// The factors touching it (up to eight), as `f12 kind [keys]`.
    pub factors: Vec<String>,
}

pub(crate) fn list(vars: &[Unconstrained]) -> String {
    vars.iter()
        .take(10)
        .map(|u| {
            let around = if u.factors.is_empty() {
                "no factor touches it".to_string()
            } else {
                format!("factors: {}", u.factors.join("; "))
            };
            format!(
                "{} (tangent directions {:?}; {around})",
                u.key, u.directions
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
        + if vars.len() > 10 { " ..." } else { "" }
}

#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error("key {key} used by factor {factor} has no initial value")]
    MissingValue { key: Key, factor: String },
    #[error("factor {factor} uses key {key} twice")]
    DuplicateKey { factor: String, key: Key },
    #[error("the system is under-constrained (rank deficient): {} variable(s) not determined by the factors: {}; add a prior or more measurements", variables.len(), list(variables))]
    Unconstrained { variables: Vec<Unconstrained> },
    #[error(
        "the optimisation diverged at iteration {iteration}: cost {cost:e} (initial {initial:e})"
    )]
    Diverged {
        iteration: usize,
        cost: f64,
        initial: f64,
    },
    #[error("linear algebra: {0}")]
    Linear(String),
    #[error("invalid settings: {0}")]
    Settings(String),
    #[error(transparent)]
    Config(#[from] BuildError),
    /// The values do not have the variables the system was built for.
    #[error(transparent)]
    Values(#[from] ValuesError),
    #[error("the graph has no factors")]
    Empty,
}

//! Every measurement and message ends in one counted outcome.

use std::collections::BTreeMap;

use serde::Serialize;

/// Measurements by outcome (`uwb.used`, `detection.rejected.late`, ...).
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Counts(pub BTreeMap<String, usize>);

impl Counts {
    pub fn add(&mut self, what: &str, n: usize) {
        if n == 0 {
            return;
        }
        match self.0.get_mut(what) {
            Some(v) => *v += n,
            None => {
                self.0.insert(what.to_string(), n);
            }
        }
    }

    pub fn get(&self, what: &str) -> usize {
        self.0.get(what).copied().unwrap_or(0)
    }

    pub fn merge(&mut self, o: &Counts) {
        for (k, v) in &o.0 {
            self.add(k, *v);
        }
    }

    /// Sum over the outcomes under `prefix.` (not `prefix.input`).
    pub fn outcomes(&self, prefix: &str) -> usize {
        self.0
            .iter()
            .filter(|(k, _)| {
                k.strip_prefix(prefix)
                    .is_some_and(|r| r.starts_with('.') && r != ".input")
            })
            .map(|(_, v)| v)
            .sum()
    }
}

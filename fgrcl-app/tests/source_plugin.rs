//! A source registered from outside the app, as another crate would: its settings are read from
//! `source.<its name>`, checked, documented and used, with no change to the app.

use fg_core::FieldError;
use fgrcl_app::config::{Config, ConfigError};
use fgrcl_app::scenario::recording::{Recording, SensorNoise};
use fgrcl_app::scenario::simulation::SimulationConfig;
use fgrcl_app::scenario::{Source, SourcePlugin};
use serde::{Deserialize, Serialize};

/// A short simulated column.
#[derive(Clone, Debug, Serialize, Deserialize, fg_core::Schema)]
#[serde(default, deny_unknown_fields)]
struct Column {
    /// Robots of the column.
    robots: usize,
    /// Keyframes.
    steps: usize,
    /// Seed of the simulation.
    seed: u64,
    /// A label (none by default: a field that is left out when saved).
    label: Option<String>,
    /// The robots the source says it has, when not `robots` (a faulty source, for the test).
    claimed_robots: Option<usize>,
}

impl Default for Column {
    fn default() -> Self {
        Self {
            robots: 4,
            steps: 12,
            seed: 7,
            label: None,
            claimed_robots: None,
        }
    }
}

impl Column {
    fn simulation(&self) -> SimulationConfig {
        SimulationConfig {
            robots: self.robots,
            steps: self.steps,
            seed: self.seed,
            ..SimulationConfig::default()
        }
    }
}

impl Source for Column {
    const NAME: &'static str = "column";
    const DESCRIPTION: &'static str = "a short simulated column (a test)";
    fn check(&self) -> Result<(), FieldError> {
        match self.robots >= 2 {
            true => Ok(()),
            false => Err(FieldError::new("robots", "at least 2")),
        }
    }
    fn robots(&self) -> usize {
        self.claimed_robots.unwrap_or(self.robots)
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }
    fn noise(&self) -> SensorNoise {
        self.simulation().noise()
    }
    fn recording(&self) -> Result<Recording, ConfigError> {
        self.simulation().recording()
    }
}

fgrcl_app::register_source!(Column);

fn load(sets: &[&str]) -> Result<Config, ConfigError> {
    fg_factors::link();
    fg_solvers::link();
    fg_assoc::link();
    let mut all = vec!["source.kind=column".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Config::load(None, &all)
}

#[test]
fn a_registered_source_reads_its_own_section() {
    let c = load(&["source.column.robots=5"]).unwrap();
    assert_eq!((c.robots(), c.seed()), (5, 7));
    let mut d = c.clone();
    d.set_seed(9);
    assert_eq!((d.robots(), d.seed()), (5, 9));
    let rec = c.source().unwrap().recording().unwrap();
    assert_eq!(rec.truth.len(), 5);
    // The other sources' sections keep their defaults.
    assert_eq!(
        c.source.sections["simulation"]["robots"].as_integer(),
        Some(3)
    );
    // Its schema comes from the type.
    let p = SourcePlugin::find("column").unwrap();
    let fields: Vec<&str> = (p.config_fields)().iter().map(|f| f.name).collect();
    assert_eq!(
        fields,
        ["robots", "steps", "seed", "label", "claimed_robots"]
    );
    // Overrides on a loaded configuration (every section written out and read back).
    let e = c.with_sets(&["source.column.steps=20".into()]).unwrap();
    assert_eq!(e.source.sections["column"]["steps"].as_integer(), Some(20));
}

#[test]
fn a_source_that_miscounts_its_robots_is_an_error() {
    let e = load(&["source.column.claimed_robots=0"])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("source.column: the source has no robots"),
        "{e}"
    );
    let c = load(&["source.column.claimed_robots=7"]).unwrap();
    let e = c.source().unwrap().recording().unwrap_err().to_string();
    assert!(e.contains("says 7 robots but its recording holds 4"), "{e}");
}

#[test]
fn a_registered_source_names_its_bad_fields() {
    for (set, want) in [
        ("source.column.robots=1", "source.column.robots: at least 2"),
        (
            "source.column.speed=1",
            "source.column.speed: unknown field `speed`",
        ),
        ("source.column.steps=\"x\"", "source.column.steps"),
        ("source.nowhere.x=1", "source.nowhere"),
    ] {
        let e = load(&[set]).unwrap_err().to_string();
        assert!(e.starts_with(want), "{set}: {e}");
    }
    let e = load(&["source.nowhere.x=1"]).unwrap_err().to_string();
    assert!(e.contains("column, mrclam, simulation"), "{e}");
}

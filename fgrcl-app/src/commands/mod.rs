//! One module per subcommand.

pub mod assoc;
pub mod bench;
pub mod check_jacobians;
pub mod graph;
#[cfg(feature = "zenoh")]
pub mod node;
pub mod plugins;
#[cfg(feature = "zenoh")]
pub mod replay;
pub mod run;
pub mod solve;
#[cfg(feature = "zenoh")]
pub mod team;

/// A command-line value spelt as in the configuration files (the type's serde names, e.g.
/// `--prior-jacobian exact`); an unknown one is an error listing the known ones.
pub fn by_name<T: serde::de::DeserializeOwned>(s: &str) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|e| e.to_string())
}

/// The configuration a command runs: a TOML file (default: the built-in paper simulation) and
/// `--set` overrides.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigFile {
    /// TOML configuration (default: the built-in paper simulation).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Override a field: `--set association.method=gnn` (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub sets: Vec<String>,
}

impl ConfigFile {
    pub fn load(&self) -> Result<crate::config::Config, crate::config::ConfigError> {
        crate::config::Config::load(self.config.as_deref(), &self.sets)
    }
}

#[cfg(test)]
mod tests {
    use fg_factors::io::Toro3Info;
    use fg_factors::linearized_prior::PriorJacobian;

    #[test]
    fn values_by_their_configuration_names() {
        assert_eq!(super::by_name("exact"), Ok(PriorJacobian::Exact));
        assert_eq!(super::by_name("gtsam"), Ok(Toro3Info::Gtsam));
        let e = super::by_name::<PriorJacobian>("exat").unwrap_err();
        assert!(e.contains("`exat`") && e.contains("transported"), "{e}");
    }
}

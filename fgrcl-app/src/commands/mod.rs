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

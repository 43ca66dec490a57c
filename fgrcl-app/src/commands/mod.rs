//! One module per subcommand.

pub mod check_jacobians;
pub mod plugins;
pub mod solve;

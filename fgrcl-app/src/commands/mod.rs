//! One module per subcommand.

pub mod assoc;
pub mod bench;
pub mod check_jacobians;
pub mod plugins;
pub mod run;
pub mod solve;

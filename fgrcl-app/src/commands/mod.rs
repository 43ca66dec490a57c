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

//! fg-factors: the FG-RCL factors as registered plugins, one file per family.
//!
//! | file | kinds |
//! |---|---|
//! | [`between`] | `between_pose3`, `between_pose2` (odometry, local state estimation) |
//! | [`between_scaled`] | `between_pose2_scaled` (wheel odometry with an estimated scale) |
//! | [`range`] | `range_pose3`, `range_pose2` (UWB) |
//! | [`direction`] | `direction_world`, `direction_body` (visual detection) |
//! | [`prior`] | `prior_pose3`, `prior_pose2`, `prior_point2`, `prior_point3` |
//! | [`range_bearing`] | `range_bearing_pose2`, `bearing_pose2`, `bearing_world_pose2`, `range_bearing_landmark2` |
//! | [`linearized_prior`] | `linearized_prior` (what marginalisation leaves) |
//! | [`io`] | g2o and TORO pose-graph files |

pub mod between;
pub mod between_scaled;
mod common;
pub mod direction;
pub mod io;
pub mod linearized_prior;
pub mod pose;
pub mod prior;
pub mod range;
pub mod range_bearing;

pub use common::{PoseSettings, MIN_DISTANCE};

/// Every kind this crate ships; a test fails if one is missing from the registry.
pub const SHIPPED_KINDS: &[&str] = &[
    "between_pose2",
    "between_pose2_scaled",
    "between_pose3",
    "bearing_pose2",
    "bearing_world_pose2",
    "direction_body",
    "direction_world",
    "linearized_prior",
    "prior_point2",
    "prior_point3",
    "prior_pose2",
    "prior_pose3",
    "range_bearing_landmark2",
    "range_bearing_pose2",
    "range_direction_pose3",
    "range_pose2",
    "range_pose3",
];

/// Call once from a binary so the linker keeps this crate's registrations.
#[inline(never)]
pub fn link() {
    std::hint::black_box(SHIPPED_KINDS);
}

//! fg-factors: the FG-RCL factors as registered plugins, one file per family; each family is
//! one typed model ([`fg_core::Model`]) for every variable type it applies to ([`pose`]).
//!
//! | file | kinds |
//! |---|---|
//! | [`between`] | `between_pose3`, `between_pose2` (odometry, local state estimation) |
//! | [`between_scaled`] | `between_pose2_scaled` (wheel odometry with an estimated scale) |
//! | [`range`] | `range_pose3`, `range_pose2` (UWB) |
//! | [`direction`] | `direction_world`, `direction_body`, `range_direction_pose3` (visual detection in 3-D) |
//! | [`pose`] | what the models need of a variable type (`Pose`, `Position`, `Point`) |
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

fg_core::plugin_crate!(
    /// Every kind this crate ships, checked at start-up (`fg_core::registry::check_linked`).
    pub static PLUGINS = [
        between::Between<fg_core::Pose2>,
        between::Between<fg_core::Pose3>,
        between_scaled::ScaledBetween,
        direction::Direction<direction::Body>,
        direction::Direction<direction::World>,
        direction::RangeDirection,
        linearized_prior::LinearizedPrior,
        prior::PointPrior<fg_core::Point2>,
        prior::PointPrior<fg_core::Point3>,
        prior::Prior<fg_core::Pose2>,
        prior::Prior<fg_core::Pose3>,
        range::Range<fg_core::Pose2>,
        range::Range<fg_core::Pose3>,
        range_bearing::Bearing,
        range_bearing::BearingWorld,
        range_bearing::RangeBearing<fg_core::Point2>,
        range_bearing::RangeBearing<fg_core::Pose2>,
    ];
);

/// The kinds of [`PLUGINS`].
pub const SHIPPED_KINDS: &[&str] = PLUGINS.factors;

/// Call once from a binary so the linker keeps this crate's registrations.
#[inline(never)]
pub fn link() {
    std::hint::black_box(&PLUGINS);
}

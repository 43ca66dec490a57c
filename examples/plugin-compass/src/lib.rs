//! An example third-party plugin crate: it lives outside the framework's crates and touches
//! none of them. Each sensor is a typed model and one registration line; `fgrcl plugins`,
//! `fgrcl check-jacobians`, the registry sweep and configs then know it.
//!
//! - [`compass`]: `compass_pose3`, a heading on one Pose3;
//! - [`height`]: `height_pose3`, a height difference between two Pose3;
//! - [`between_autodiff`]: `between_pose3_autodiff`, the SE(3) between factor written once over
//!   any scalar, its Jacobian by automatic differentiation;
//! - [`range_bias`]: a variable type, `range_bias` (a UWB radio's range bias), and
//!   `range_biased_pose3`, a range that estimates it.

pub mod between_autodiff;
pub mod compass;
pub mod height;
pub mod range_bias;

pub use between_autodiff::BetweenAutodiff;
pub use compass::Compass;
pub use height::Height;
pub use range_bias::{BiasedRange, RangeBias};

/// The `compass_pose3` factor.
pub type CompassPose3 = fg_core::Typed<Compass>;

fg_core::plugin_crate!(
    /// What this crate registers: `fgrcl_app::main_with(&[&plugin_compass::PLUGINS])`.
    pub static PLUGINS = [Compass, Height, BetweenAutodiff, BiasedRange], variables = [RangeBias];
);

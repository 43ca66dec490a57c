//! Sources of data for the estimator, registered as plugins (`fgrcl plugins`): the paper's
//! simulation and the MRCLAM dataset, each producing a [`recording::Recording`]. A source in
//! another crate implements [`Source`] for its settings, registers it with
//! [`register_source!`](crate::register_source) and reads them from `source.<its name>`, as
//! the built-in ones do.

pub mod mrclam;
pub mod recording;
pub mod simulation;
mod source;

pub use source::{ConfiguredSource, Source, SourceFns, SourcePlugin};

#[doc(hidden)]
pub use fg_core::inventory as __inventory;

/// All registered sources.
pub fn source_plugins() -> Vec<&'static SourcePlugin> {
    SourcePlugin::all()
}

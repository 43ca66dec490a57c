//! The integration tests, one module per concern, in one test binary.

mod core_types;
mod key_index;
mod manifold_laws;
mod registry;
mod text;

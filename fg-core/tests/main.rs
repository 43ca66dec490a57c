//! The integration tests, one module per concern, in one test binary.

mod core_types;
mod manifold_laws;
mod text;
mod key_index;

//! The integration tests, one module per concern, in one test binary.

mod manifold_fixture;
mod plugins;

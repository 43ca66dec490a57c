//! The integration tests, one module per concern, in one test binary.

mod bad_input;
mod registry_sweep;

//! The integration tests, one module per concern, in one test binary.

mod bad_input;
mod prior_jacobian;
mod registry_sweep;

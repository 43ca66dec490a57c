//! The integration tests, one module per concern, in one test binary.

mod calibration;
mod common;
mod constrained;
mod gauge;
mod gnc;
mod incremental;
mod io;
mod marginalization;
mod solvers;

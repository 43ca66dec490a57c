//! The example plugin crate's tests, one binary.

mod autodiff;
mod binary;
mod compass;
mod pairs;
mod range_bias;

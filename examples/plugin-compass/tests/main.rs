//! The example plugin crate's tests, one binary.

mod binary;
mod compass;

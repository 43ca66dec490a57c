//! fg-assoc: data association of anonymous detections to targets.
//!
//! This crate will hold the shared gating and likelihood front half and the JPDA, GNN, PDA,
//! `none` and `oracle` associators as registered plugins. It holds nothing yet.

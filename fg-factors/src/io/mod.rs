//! Pose-graph files: g2o (`VERTEX_SE2`, `EDGE_SE2`, `VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`), TORO
//! (`VERTEX2`, `EDGE2`, `VERTEX3`, `EDGE3`) and the benchmark extensions (`PRIOR_SE2`,
//! `PRIOR_SE3:QUAT`, `EDGE_RANGE`).
//!
//! Information layouts, as published:
//! - `EDGE_SE2`/`PRIOR_SE2`: upper triangle row-major of Ω in `(x, y, θ)`:
//!   `I11 I12 I13 I22 I23 I33`.
//! - `EDGE2` (TORO): `I11 I12 I22 I33 I13 I23`. The distributed `w20000.txt` writes the g2o
//!   order under the TORO tag while `w100.graph` uses TORO's; like GTSAM's reader, each `EDGE2`
//!   takes the layout whose matrix is positive definite (TORO's when both are) and the
//!   summary counts which was used.
//! - `EDGE_SE3:QUAT`/`PRIOR_SE3:QUAT`: upper triangle row-major of Ω in `(tx ty tz rx ry rz)`;
//!   quaternions `qx qy qz qw`, normalised on reading.
//! - `EDGE3` (TORO): `x y z roll pitch yaw`, `R = Rz(yaw) Ry(pitch) Rx(roll)`, then the upper
//!   triangle of Ω in the order [`Toro3Info`] names: `pose` (TORO's: `x y z roll pitch yaw`)
//!   or `gtsam` (rotation first, GTSAM's reading of `sphere2500.txt`).
//! - `EDGE_RANGE id1 id2 range sigma`: `r = (‖t1 − t2‖ − range)/σ`.
//!
//! Residuals are ordered `[rotation; translation]` (3-D) and `(x, y, θ)` (2-D); Ω is reordered
//! accordingly. Poses without a vertex line get initial values by composing the between edges
//! along a breadth-first spanning tree from the first pose (priors seed their own poses).
//! `EQUIV` lines (TORO vertex merges) are not supported: they are counted and reported.
//!
//! [`write_pose_graph`] writes either format ([`Format`]), in the layouts above, so that the
//! reader reads back what it wrote (TORO's `EDGE2` layout; `EDGE3` in the given order).

mod g2o;
mod write;

pub use g2o::{
    read_pose_graph, read_pose_graph_str, IoError, LoadSummary, PoseGraph, ReadOptions, Toro3Info,
};
pub use write::{write_g2o, write_pose_graph, Format};

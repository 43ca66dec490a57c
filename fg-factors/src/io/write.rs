//! The g2o and TORO writers (see the module doc of [`crate::io`] for the layouts).

use std::fmt::Write as _;
use std::path::Path;

use fg_core::{FactorGraph, Key, Pose2, Pose3, Value, Values};
use nalgebra::DMatrix;

use super::g2o::{swap_blocks, IoError, Toro3Info};

fn upper_of(m: &DMatrix<f64>) -> String {
    let mut out = String::new();
    for i in 0..m.nrows() {
        for j in i..m.ncols() {
            let _ = write!(out, " {:?}", m[(i, j)]);
        }
    }
    out
}

/// A pose-graph file format to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `VERTEX_SE2`/`EDGE_SE2`, `VERTEX_SE3:QUAT`/`EDGE_SE3:QUAT`.
    G2o,
    /// `VERTEX2`/`EDGE2` (information `I11 I12 I22 I33 I13 I23`), `VERTEX3`/`EDGE3` (roll,
    /// pitch, yaw; the information in the order the [`Toro3Info`] names).
    Toro(Toro3Info),
}

impl Format {
    fn name(self) -> &'static str {
        match self {
            Format::G2o => "g2o",
            Format::Toro(_) => "TORO",
        }
    }
}

/// Writes values and the between, prior and range factors as g2o (with the extension lines).
pub fn write_g2o(path: &Path, graph: &FactorGraph, values: &Values) -> Result<(), IoError> {
    write_pose_graph(path, graph, values, Format::G2o)
}

/// TORO's upper triangle `I11 I12 I22 I33 I13 I23` of a 3×3 information.
fn toro2_of(m: &DMatrix<f64>) -> String {
    [(0, 0), (0, 1), (1, 1), (2, 2), (0, 2), (1, 2)]
        .iter()
        .map(|&(i, j)| format!(" {:?}", m[(i, j)]))
        .collect()
}

fn vertex(format: Format, k: Key, v: &Value) -> Option<String> {
    Some(match (format, v) {
        (Format::G2o, Value::Pose2(p)) => {
            format!("VERTEX_SE2 {} {:?} {:?} {:?}", k, p.t.x, p.t.y, p.theta)
        }
        (Format::Toro(_), Value::Pose2(p)) => {
            format!("VERTEX2 {} {:?} {:?} {:?}", k, p.t.x, p.t.y, p.theta)
        }
        (Format::G2o, Value::Pose3(p)) => {
            let [w, x, y, z] = p.rot.wxyz();
            format!(
                "VERTEX_SE3:QUAT {} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                k, p.t.x, p.t.y, p.t.z, x, y, z, w
            )
        }
        (Format::Toro(_), Value::Pose3(p)) => {
            let [r, pi, y] = p.rot.rpy();
            format!(
                "VERTEX3 {} {:?} {:?} {:?} {:?} {:?} {:?}",
                k, p.t.x, p.t.y, p.t.z, r, pi, y
            )
        }
        _ => return None,
    })
}

/// Writes values and the between, prior and range factors in `format` (priors and ranges as
/// the extension lines `PRIOR_SE2`, `PRIOR_SE3:QUAT`, `EDGE_RANGE` in both formats).
pub fn write_pose_graph(
    path: &Path,
    graph: &FactorGraph,
    values: &Values,
    format: Format,
) -> Result<(), IoError> {
    let file = path.display().to_string();
    let err = |message: String| IoError::File {
        file: file.clone(),
        message,
    };
    let mut out = String::new();
    let mut keys: Vec<(Key, &Value)> = values.iter().collect();
    keys.sort_by_key(|(k, _)| *k);
    for (k, v) in keys {
        let fmt = format.name();
        if k.kind().is_some() {
            return Err(err(format!(
                "key {k}: {fmt} vertex ids are plain integers; a graph with symbol keys has no {fmt} form (its JSON form holds it)"
            )));
        }
        let line = vertex(format, k, v).ok_or_else(|| {
            err(format!(
                "value {k} is a {}, which {fmt} cannot hold",
                v.kind()
            ))
        })?;
        out.push_str(&line);
        out.push('\n');
    }
    for (id, f) in graph.iter() {
        let j = serde_json::to_value(f).map_err(|e| err(e.to_string()))?;
        let info = f.noise().information_matrix();
        let ks = f.keys();
        let line = match f.kind() {
            "between_pose2" => {
                let z: Pose2 =
                    serde_json::from_value(j["z"].clone()).map_err(|e| err(e.to_string()))?;
                let (tag, info) = match format {
                    Format::G2o => ("EDGE_SE2", upper_of(&info)),
                    Format::Toro(_) => ("EDGE2", toro2_of(&info)),
                };
                format!(
                    "{tag} {} {} {:?} {:?} {:?}{info}",
                    ks[0], ks[1], z.t.x, z.t.y, z.theta
                )
            }
            "between_pose3" if format != Format::G2o => {
                let z: Pose3 =
                    serde_json::from_value(j["z"].clone()).map_err(|e| err(e.to_string()))?;
                let [r, p, y] = z.rot.rpy();
                let info = match format {
                    Format::Toro(Toro3Info::Gtsam) => upper_of(&info),
                    _ => upper_of(&swap_blocks(&info)),
                };
                format!(
                    "EDGE3 {} {} {:?} {:?} {:?} {:?} {:?} {:?}{info}",
                    ks[0], ks[1], z.t.x, z.t.y, z.t.z, r, p, y
                )
            }
            "prior_pose2" => {
                let z: Pose2 =
                    serde_json::from_value(j["z"].clone()).map_err(|e| err(e.to_string()))?;
                format!(
                    "PRIOR_SE2 {} {:?} {:?} {:?}{}",
                    ks[0],
                    z.t.x,
                    z.t.y,
                    z.theta,
                    upper_of(&info)
                )
            }
            "between_pose3" | "prior_pose3" => {
                let z: Pose3 =
                    serde_json::from_value(j["z"].clone()).map_err(|e| err(e.to_string()))?;
                let [w, x, y, qz] = z.rot.wxyz();
                let head = if f.kind() == "between_pose3" {
                    format!("EDGE_SE3:QUAT {} {}", ks[0], ks[1])
                } else {
                    format!("PRIOR_SE3:QUAT {}", ks[0])
                };
                format!(
                    "{head} {:?} {:?} {:?} {:?} {:?} {:?} {:?}{}",
                    z.t.x,
                    z.t.y,
                    z.t.z,
                    x,
                    y,
                    qz,
                    w,
                    upper_of(&swap_blocks(&info))
                )
            }
            "range_pose2" | "range_pose3" => {
                format!(
                    "EDGE_RANGE {} {} {:?} {:?}",
                    ks[0],
                    ks[1],
                    j["range"].as_f64().unwrap_or(f64::NAN),
                    1.0 / info[(0, 0)].sqrt()
                )
            }
            other => {
                return Err(err(format!(
                    "factor {id} of kind {other} has no {} form",
                    format.name()
                )))
            }
        };
        out.push_str(&line);
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| err(e.to_string()))
}

//! The g2o writer (see the module doc of [`crate::io`]).

use std::fmt::Write as _;
use std::path::Path;

use fg_core::{FactorGraph, Key, Pose2, Pose3, Value, Values};
use nalgebra::DMatrix;

use super::g2o::{swap_blocks, IoError};

fn upper_of(m: &DMatrix<f64>) -> String {
    let mut out = String::new();
    for i in 0..m.nrows() {
        for j in i..m.ncols() {
            let _ = write!(out, " {:?}", m[(i, j)]);
        }
    }
    out
}

/// Writes values and the between, prior and range factors as g2o (with the extension lines).
pub fn write_g2o(path: &Path, graph: &FactorGraph, values: &Values) -> Result<(), IoError> {
    let file = path.display().to_string();
    let err = |message: String| IoError::File {
        file: file.clone(),
        message,
    };
    let mut out = String::new();
    let mut keys: Vec<(Key, &Value)> = values.iter().collect();
    keys.sort_by_key(|(k, _)| *k);
    for (k, v) in keys {
        if k.kind().is_some() {
            return Err(err(format!(
                "key {k}: g2o vertex ids are plain integers; a graph with symbol keys has no g2o form (its JSON form holds it)"
            )));
        }
        match v {
            Value::Pose2(p) => writeln!(
                out,
                "VERTEX_SE2 {} {:?} {:?} {:?}",
                k, p.t.x, p.t.y, p.theta
            ),
            Value::Pose3(p) => {
                let [w, x, y, z] = p.rot.wxyz();
                writeln!(
                    out,
                    "VERTEX_SE3:QUAT {} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                    k, p.t.x, p.t.y, p.t.z, x, y, z, w
                )
            }
            other => {
                return Err(err(format!(
                    "value {k} is a {}, which g2o cannot hold",
                    other.kind()
                )))
            }
        }
        .map_err(|e| err(e.to_string()))?;
    }
    for (id, f) in graph.iter() {
        let j = serde_json::to_value(f).map_err(|e| err(e.to_string()))?;
        let info = f.noise().information_matrix();
        let ks = f.keys();
        let line = match f.kind() {
            "between_pose2" => {
                let z: Pose2 =
                    serde_json::from_value(j["z"].clone()).map_err(|e| err(e.to_string()))?;
                format!(
                    "EDGE_SE2 {} {} {:?} {:?} {:?}{}",
                    ks[0],
                    ks[1],
                    z.t.x,
                    z.t.y,
                    z.theta,
                    upper_of(&info)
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
            other => return Err(err(format!("factor {id} of kind {other} has no g2o form"))),
        };
        out.push_str(&line);
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| err(e.to_string()))
}

//! Reader and writer (see the module doc of [`crate::io`]).

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::Path;

use fg_core::text::{clip, strip_bom};
use fg_core::{Factor, FactorGraph, Key, NoiseModel, Pose2, Pose3, PoseChart, Rot3, Value, Values};
use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::between::{BetweenPose2, BetweenPose3};
use crate::prior::{PriorPose2, PriorPose3};
use crate::range::{RangePose2, RangePose3};

/// A malformed file: where and what.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{file}:{line}: {message}")]
    Line {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}: {message}")]
    File { file: String, message: String },
}

/// How `EDGE3` information is ordered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Toro3Info {
    /// TORO's published order, that of the pose: `x y z roll pitch yaw`.
    #[default]
    Pose,
    /// Rotation first (`roll pitch yaw x y z`), as GTSAM reads `sphere2500.txt`.
    Gtsam,
}

#[derive(Clone, Debug, Default)]
pub struct ReadOptions {
    /// Residual chart of the between and prior factors.
    pub chart: PoseChart,
    pub toro3_info: Toro3Info,
}

/// What was read.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LoadSummary {
    /// Lines per tag.
    pub lines: BTreeMap<String, usize>,
    /// Lines read but not turned into factors, per tag (with the reason in `notes`).
    pub ignored: BTreeMap<String, usize>,
    pub vertices: usize,
    pub between: usize,
    pub priors: usize,
    pub ranges: usize,
    /// Poses initialised along the spanning tree (no vertex line).
    pub initialized_from_edges: usize,
    /// Poses initialised from their prior (no vertex line).
    pub initialized_from_priors: usize,
    /// `EDGE2` lines read in TORO's layout and in the g2o layout.
    pub edge2_toro_layout: usize,
    pub edge2_g2o_layout: usize,
    pub dimension: usize,
    pub notes: Vec<String>,
}

/// A pose graph with its initial values.
pub struct PoseGraph {
    pub graph: FactorGraph,
    pub values: Values,
    pub summary: LoadSummary,
}

struct Line<'a> {
    file: &'a str,
    no: usize,
    toks: Vec<&'a str>,
}

impl Line<'_> {
    fn err(&self, message: impl Into<String>) -> IoError {
        IoError::Line {
            file: self.file.into(),
            line: self.no,
            message: message.into(),
        }
    }

    fn need(&self, n: usize) -> Result<(), IoError> {
        if self.toks.len() == n {
            Ok(())
        } else {
            Err(self.err(format!(
                "{} expects {} fields, found {}",
                self.toks[0],
                n - 1,
                self.toks.len() - 1
            )))
        }
    }

    fn f(&self, i: usize) -> Result<f64, IoError> {
        let t = self.toks[i];
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.err(format!(
                "field {i} of {}: expected a finite number, found `{}`",
                self.toks[0],
                clip(t)
            ))),
        }
    }

    fn id(&self, i: usize) -> Result<Key, IoError> {
        let t = self.toks[i];
        t.parse::<u64>()
            .ok()
            .and_then(|v| Key::plain(v).ok())
            .ok_or_else(|| {
                self.err(format!(
                    "field {i} of {}: expected a vertex id, found `{}`",
                    self.toks[0],
                    clip(t)
                ))
            })
    }

    /// The two vertex ids of an edge, which must differ.
    fn pair(&self) -> Result<(Key, Key), IoError> {
        let (a, b) = (self.id(1)?, self.id(2)?);
        if a == b {
            return Err(self.err(format!("{} joins vertex {a} to itself", self.toks[0])));
        }
        Ok((a, b))
    }

    fn fs(&self, from: usize, n: usize) -> Result<Vec<f64>, IoError> {
        (from..from + n).map(|i| self.f(i)).collect()
    }

    fn quat(&self, i: usize) -> Result<Rot3, IoError> {
        let (x, y, z, w) = (self.f(i)?, self.f(i + 1)?, self.f(i + 2)?, self.f(i + 3)?);
        Rot3::from_quaternion(w, x, y, z)
            .ok_or_else(|| self.err(format!("fields {i}-{}: zero quaternion", i + 3)))
    }

    fn info(&self, m: DMatrix<f64>) -> Result<NoiseModel, IoError> {
        NoiseModel::information(&m).map_err(|e| self.err(format!("information matrix: {e}")))
    }
}

/// Symmetric matrix from an upper triangle listed row by row.
fn upper(n: usize, v: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    let mut k = 0;
    for i in 0..n {
        for j in i..n {
            m[(i, j)] = v[k];
            m[(j, i)] = v[k];
            k += 1;
        }
    }
    m
}

/// Reorders a 6×6 matrix from `(t, r)` to `(r, t)` (the same permutation both ways).
pub(super) fn swap_blocks(m: &DMatrix<f64>) -> DMatrix<f64> {
    let p = [3, 4, 5, 0, 1, 2];
    DMatrix::from_fn(6, 6, |i, j| m[(p[i], p[j])])
}

fn is_pd(m: &DMatrix<f64>) -> bool {
    m.clone().cholesky().is_some()
}

enum Edge {
    Se2(Key, Key, Pose2),
    Se3(Key, Key, Pose3),
}

/// Reads a g2o or TORO file.
pub fn read_pose_graph(path: &Path, options: &ReadOptions) -> Result<PoseGraph, IoError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| IoError::File {
        file: file.clone(),
        message: e.to_string(),
    })?;
    read_pose_graph_str(&text, &file, options)
}

/// Reads pose-graph text; `file` names it in errors.
pub fn read_pose_graph_str(
    text: &str,
    file: &str,
    options: &ReadOptions,
) -> Result<PoseGraph, IoError> {
    let mut r = Reader {
        options,
        s: LoadSummary::default(),
        values: Values::new(),
        factors: Vec::new(),
        edges: Vec::new(),
        dims: (None, None),
        ranges: Vec::new(),
        seeds: Vec::new(),
    };
    for (i, raw) in strip_bom(text).lines().enumerate() {
        let toks: Vec<&str> = raw.split_whitespace().collect();
        if toks.is_empty() || toks[0].starts_with('#') {
            continue;
        }
        let l = Line {
            file,
            no: i + 1,
            toks,
        };
        let tag = l.toks[0];
        *r.s.lines.entry(tag.to_string()).or_default() += 1;
        match tag {
            "VERTEX_SE2" | "VERTEX2" | "VERTEX_SE3:QUAT" | "VERTEX3" => r.vertex(&l, tag)?,
            "EDGE_SE2" | "EDGE2" => r.edge2(&l, tag)?,
            "EDGE_SE3:QUAT" | "EDGE3" => r.edge3(&l, tag)?,
            "PRIOR_SE2" | "PRIOR_SE3:QUAT" => r.prior(&l, tag)?,
            "EDGE_RANGE" => r.range(&l)?,
            "EQUIV" => *r.s.ignored.entry(tag.into()).or_default() += 1,
            other => return Err(l.err(format!("unsupported line type `{}`", clip(other)))),
        }
    }
    r.finish(file)
}

/// The pose graph as read so far.
struct Reader<'a> {
    options: &'a ReadOptions,
    s: LoadSummary,
    values: Values,
    factors: Vec<Box<dyn Factor>>,
    edges: Vec<(Edge, usize)>,
    /// The first line of a 2-D and of a 3-D pose.
    dims: (Option<usize>, Option<usize>),
    /// `(a, b, range, σ, line)`: built once the dimension is known.
    ranges: Vec<(Key, Key, f64, f64, usize)>,
    /// Priors seed their poses when no vertex line gives one (applied after reading).
    seeds: Vec<(Key, Value)>,
}

impl Reader<'_> {
    fn saw(&mut self, three_d: bool, line: usize) {
        match three_d {
            true => self.dims.1.get_or_insert(line),
            false => self.dims.0.get_or_insert(line),
        };
    }

    fn vertex(&mut self, l: &Line, tag: &str) -> Result<(), IoError> {
        l.need(match tag {
            "VERTEX_SE3:QUAT" => 9,
            "VERTEX3" => 8,
            _ => 5,
        })?;
        let k = l.id(1)?;
        let v = match tag {
            "VERTEX_SE3:QUAT" => Value::Pose3(Pose3::new(
                l.quat(5)?,
                Vector3::new(l.f(2)?, l.f(3)?, l.f(4)?),
            )),
            "VERTEX3" => Value::Pose3(Pose3::new(
                Rot3::from_rpy(l.f(5)?, l.f(6)?, l.f(7)?),
                Vector3::new(l.f(2)?, l.f(3)?, l.f(4)?),
            )),
            _ => Value::Pose2(Pose2::new(l.f(2)?, l.f(3)?, l.f(4)?)),
        };
        let three_d = matches!(v, Value::Pose3(_));
        self.values
            .insert_value(k, v)
            .map_err(|_| l.err(format!("vertex {k} is defined twice")))?;
        self.s.vertices += 1;
        self.saw(three_d, l.no);
        Ok(())
    }

    fn edge2(&mut self, l: &Line, tag: &str) -> Result<(), IoError> {
        l.need(12)?;
        let (a, b) = l.pair()?;
        let z = Pose2::new(l.f(3)?, l.f(4)?, l.f(5)?);
        let v = l.fs(6, 6)?;
        let info = if tag == "EDGE_SE2" {
            upper(3, &v)
        } else {
            // TORO: I11 I12 I22 I33 I13 I23.
            let toro = upper(3, &[v[0], v[1], v[4], v[2], v[5], v[3]]);
            let g2o = upper(3, &v);
            if is_pd(&toro) || !is_pd(&g2o) {
                self.s.edge2_toro_layout += 1;
                toro
            } else {
                self.s.edge2_g2o_layout += 1;
                g2o
            }
        };
        let model = crate::between::Between {
            z,
            chart: self.options.chart,
        };
        let f = BetweenPose2::new([a, b], model, l.info(info)?);
        self.between(Box::new(f), Edge::Se2(a, b, z), l.no);
        Ok(())
    }

    /// A between factor read from line `no`.
    fn between(&mut self, f: Box<dyn Factor>, edge: Edge, no: usize) {
        self.saw(matches!(edge, Edge::Se3(..)), no);
        self.factors.push(f);
        self.edges.push((edge, no));
        self.s.between += 1;
    }

    fn edge3(&mut self, l: &Line, tag: &str) -> Result<(), IoError> {
        let toro = tag == "EDGE3";
        l.need(if toro { 30 } else { 31 })?;
        let (a, b) = l.pair()?;
        let (z, info) = if toro {
            let z = Pose3::new(
                Rot3::from_rpy(l.f(6)?, l.f(7)?, l.f(8)?),
                Vector3::new(l.f(3)?, l.f(4)?, l.f(5)?),
            );
            let m = upper(6, &l.fs(9, 21)?);
            match self.options.toro3_info {
                Toro3Info::Pose => (z, swap_blocks(&m)),
                Toro3Info::Gtsam => (z, m),
            }
        } else {
            let z = Pose3::new(l.quat(6)?, Vector3::new(l.f(3)?, l.f(4)?, l.f(5)?));
            (z, swap_blocks(&upper(6, &l.fs(10, 21)?)))
        };
        let model = crate::between::Between {
            z,
            chart: self.options.chart,
        };
        let f = BetweenPose3::new([a, b], model, l.info(info)?);
        self.between(Box::new(f), Edge::Se3(a, b, z), l.no);
        Ok(())
    }

    fn prior(&mut self, l: &Line, tag: &str) -> Result<(), IoError> {
        let chart = self.options.chart;
        let three_d = tag == "PRIOR_SE3:QUAT";
        l.need(if three_d { 30 } else { 11 })?;
        let k = l.id(1)?;
        let (factor, seed): (Box<dyn Factor>, Value) = if three_d {
            let z = Pose3::new(l.quat(5)?, Vector3::new(l.f(2)?, l.f(3)?, l.f(4)?));
            let noise = l.info(swap_blocks(&upper(6, &l.fs(9, 21)?)))?;
            let model = crate::prior::Prior { z, chart };
            (
                Box::new(PriorPose3::new([k], model, noise)),
                Value::Pose3(z),
            )
        } else {
            let z = Pose2::new(l.f(2)?, l.f(3)?, l.f(4)?);
            let noise = l.info(upper(3, &l.fs(5, 6)?))?;
            let model = crate::prior::Prior { z, chart };
            (
                Box::new(PriorPose2::new([k], model, noise)),
                Value::Pose2(z),
            )
        };
        self.factors.push(factor);
        self.s.priors += 1;
        self.saw(three_d, l.no);
        self.seeds.push((k, seed));
        Ok(())
    }

    fn range(&mut self, l: &Line) -> Result<(), IoError> {
        l.need(5)?;
        let (a, b) = l.pair()?;
        let (r, sigma) = (l.f(3)?, l.f(4)?);
        if sigma <= 0.0 {
            return Err(l.err(format!("sigma must be positive, found {sigma}")));
        }
        self.ranges.push((a, b, r, sigma, l.no));
        self.s.ranges += 1;
        Ok(())
    }

    /// The dimension checked, the ranges built, the poses no vertex gave seeded from priors
    /// and composed along the edges.
    fn finish(mut self, file: &str) -> Result<PoseGraph, IoError> {
        let s = &mut self.s;
        if let (Some(a), Some(b)) = self.dims {
            return Err(IoError::Line {
                file: file.into(),
                line: a.max(b),
                message: format!(
                    "mixes 2-D and 3-D poses (the first {} line is line {})",
                    if a < b { "2-D" } else { "3-D" },
                    a.min(b)
                ),
            });
        }
        s.dimension = if self.dims.1.is_some() { 3 } else { 2 };
        for (a, b, r, sigma, no) in self.ranges {
            let noise = NoiseModel::isotropic(1, sigma).map_err(|e| IoError::Line {
                file: file.into(),
                line: no,
                message: e.to_string(),
            })?;
            let f: Box<dyn Factor> = if s.dimension == 3 {
                Box::new(RangePose3::new([a, b], crate::range::Range::new(r), noise))
            } else {
                Box::new(RangePose2::new([a, b], crate::range::Range::new(r), noise))
            };
            self.factors.push(f);
        }
        let values = &mut self.values;
        for (k, v) in self.seeds {
            if !values.contains(k) {
                values.set_value(k, v);
                s.initialized_from_priors += 1;
            }
        }
        initialize_along_edges(values, &self.edges, s);
        if let Some(n) = s.ignored.get("EQUIV") {
            s.notes
                .push(format!("{n} EQUIV lines (TORO vertex merges) ignored"));
        }
        let mut graph = FactorGraph::new();
        for f in self.factors {
            graph.add(f).map_err(|e| IoError::File {
                file: file.into(),
                message: e.to_string(),
            })?;
        }
        Ok(PoseGraph {
            graph,
            values: self.values,
            summary: self.s,
        })
    }
}

/// Breadth-first over the between edges from every pose that has a value.
/// Each pose composed so is counted, with the first line naming one, as a warning note.
fn initialize_along_edges(values: &mut Values, edges: &[(Edge, usize)], s: &mut LoadSummary) {
    // The first line naming each pose.
    let mut first_line: HashMap<Key, usize> = HashMap::new();
    let mut adj: HashMap<Key, Vec<(usize, bool)>> = HashMap::new();
    for (i, (e, line)) in edges.iter().enumerate() {
        let (a, b) = match e {
            Edge::Se2(a, b, _) | Edge::Se3(a, b, _) => (*a, *b),
        };
        first_line.entry(a).or_insert(*line);
        first_line.entry(b).or_insert(*line);
        adj.entry(a).or_default().push((i, true));
        adj.entry(b).or_default().push((i, false));
    }
    let mut missing: Vec<Key> = adj
        .keys()
        .copied()
        .filter(|k| !values.contains(*k))
        .collect();
    if missing.is_empty() {
        return;
    }
    missing.sort();
    if let Some((line, k)) = missing.iter().map(|k| (first_line[k], *k)).min() {
        s.notes.push(format!(
            "warning: {} poses have no vertex line (the first, {k}, is named at line {line}); \
             their initial values are composed along the edges",
            missing.len()
        ));
    }
    let mut queue: VecDeque<Key> = values.keys().filter(|k| adj.contains_key(k)).collect();
    loop {
        if queue.is_empty() {
            // A component with no value at all: start it at the identity at its smallest id.
            match missing.iter().find(|k| !values.contains(**k)) {
                Some(&k) => {
                    let v = match edges.first() {
                        Some((Edge::Se3(..), _)) => Value::Pose3(Pose3::identity()),
                        _ => Value::Pose2(Pose2::identity()),
                    };
                    values.set_value(k, v);
                    s.initialized_from_edges += 1;
                    queue.push_back(k);
                }
                None => break,
            }
        }
        while let Some(k) = queue.pop_front() {
            for &(i, forward) in adj.get(&k).map(Vec::as_slice).unwrap_or(&[]) {
                let (other, v) = match (&edges[i].0, values.value(k)) {
                    (Edge::Se2(a, b, z), Ok(Value::Pose2(x))) => {
                        if forward {
                            (*b, Value::Pose2(x.compose(z)))
                        } else {
                            (*a, Value::Pose2(x.compose(&z.inverse())))
                        }
                    }
                    (Edge::Se3(a, b, z), Ok(Value::Pose3(x))) => {
                        if forward {
                            (*b, Value::Pose3(x.compose(z)))
                        } else {
                            (*a, Value::Pose3(x.compose(&z.inverse())))
                        }
                    }
                    _ => continue,
                };
                if !values.contains(other) {
                    values.set_value(other, v);
                    s.initialized_from_edges += 1;
                    queue.push_back(other);
                }
            }
        }
    }
}

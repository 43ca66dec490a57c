//! One scan of one observer: targets with predicted measurements and innovation covariances,
//! detections, and the detection, gate and clutter parameters.
//!
//! JSON form (numbers f64, indices 0-based, `id` a label):
//! `{"d": 2, "targets": [{"id": 2, "zhat": [..], "S": [[..], ..]}], "detections": [[..], ..],
//!   "p_d": 0.9, "p_g": 0.99, "gate": 9.21, "clutter_density": 0.01}`
//! with optional `"space"` (`euclidean`, `bearing`, `direction`, `range_bearing`) and `"truth"` (per detection
//! the true target `id`, or `null` for clutter; the oracle and the metrics use it).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::AssocError;

/// The manifold of the measurements, which decides how innovations are taken.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Space {
    /// `ν = z − ẑ`.
    #[default]
    Euclidean,
    /// Angles (rad), `ν = wrap(z − ẑ)` per component.
    Bearing,
    /// Unit 3-vectors: `ν = z − ẑ` projected on the tangent plane at `ẑ` (`(I − ẑẑᵀ)(z − ẑ)`),
    /// with `S` taken on the same plane (`d = 3`, rank 2: the normal direction is ignored).
    Direction,
    /// `[range (m), bearing (rad)]`: `ν = [z₀ − ẑ₀, wrap(z₁ − ẑ₁)]` (`d = 2`).
    RangeBearing,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetInput {
    #[serde(default)]
    pub id: Option<serde_json::Value>,
    pub zhat: Vec<f64>,
    #[serde(rename = "S")]
    pub s: Vec<Vec<f64>>,
}

/// The input of one scan, as read.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanInput {
    pub d: usize,
    pub targets: Vec<TargetInput>,
    pub detections: Vec<Vec<f64>>,
    pub p_d: f64,
    pub p_g: f64,
    /// Chi-square gate on the squared Mahalanobis distance; derived from `p_g` when absent.
    #[serde(default)]
    pub gate: Option<f64>,
    pub clutter_density: f64,
    #[serde(default)]
    pub space: Space,
    #[serde(default)]
    pub truth: Option<Vec<Option<serde_json::Value>>>,
}

/// A validated target.
#[derive(Clone, Debug)]
pub struct Target {
    pub id: Option<serde_json::Value>,
    pub zhat: DVector<f64>,
    pub s: DMatrix<f64>,
}

/// A validated scan.
#[derive(Clone, Debug)]
pub struct Scan {
    pub d: usize,
    pub targets: Vec<Target>,
    pub detections: Vec<DVector<f64>>,
    pub p_d: f64,
    pub p_g: f64,
    pub gate: f64,
    pub clutter_density: f64,
    pub space: Space,
    /// Per detection, the index of its true target (None: clutter), when known.
    pub truth: Option<Vec<Option<usize>>>,
}

fn field(path: impl Into<String>, message: impl Into<String>) -> AssocError {
    AssocError::Field {
        path: path.into(),
        message: message.into(),
    }
}

fn finite(path: &str, xs: &[f64]) -> Result<(), AssocError> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(field(
            format!("{path}[{i}]"),
            format!("must be finite, got {}", xs[i]),
        )),
        None => Ok(()),
    }
}

/// Directions are unit vectors (to 1e-3: typed ones carry a few digits).
fn unit(path: &str, xs: &[f64]) -> Result<(), AssocError> {
    let norm = xs.iter().map(|x| x * x).sum::<f64>().sqrt();
    match (norm - 1.0).abs() <= 1e-3 {
        true => Ok(()),
        false => Err(field(
            path,
            format!("a direction must be a unit vector, its norm is {norm}"),
        )),
    }
}

impl TargetInput {
    /// Target `p` (`targets[t]`) of a scan of dimension `d` in `space`: `zhat` of length `d`,
    /// `S` a finite symmetric `d × d` matrix (positive definite but on the sphere), a direction
    /// a unit vector.
    fn checked(self, p: &str, d: usize, space: Space) -> Result<Target, AssocError> {
        if self.zhat.len() != d {
            return Err(field(
                format!("{p}.zhat"),
                format!("has {} entries, d is {d}", self.zhat.len()),
            ));
        }
        finite(&format!("{p}.zhat"), &self.zhat)?;
        if self.s.len() != d || self.s.iter().any(|r| r.len() != d) {
            return Err(field(format!("{p}.S"), format!("must be {d} x {d}")));
        }
        for (r, row) in self.s.iter().enumerate() {
            finite(&format!("{p}.S[{r}]"), row)?;
        }
        let s = DMatrix::from_fn(d, d, |a, b| self.s[a][b]);
        for a in 0..d {
            for b in 0..a {
                let (x, y) = (s[(a, b)], s[(b, a)]);
                if (x - y).abs() > 1e-9 * (1.0 + x.abs().max(y.abs())) {
                    return Err(field(
                        format!("{p}.S"),
                        format!("is not symmetric: ({a}, {b}) = {x} but ({b}, {a}) = {y}"),
                    ));
                }
            }
        }
        let s = (&s + s.transpose()) * 0.5;
        if space != Space::Direction && s.clone().cholesky().is_none() {
            return Err(field(format!("{p}.S"), "is not positive definite"));
        }
        if space == Space::Direction {
            unit(&format!("{p}.zhat"), &self.zhat)?;
        }
        Ok(Target {
            id: self.id,
            zhat: DVector::from_vec(self.zhat),
            s,
        })
    }
}

impl ScanInput {
    /// `d`, the space, the probabilities and the gate (`χ²_{d'}(p_g)` when absent, `d'` the
    /// measurement's degrees of freedom; none when `p_g = 1`).
    fn gate(&self) -> Result<f64, AssocError> {
        if !(1..=3).contains(&self.d) {
            return Err(field("d", format!("must be 1, 2 or 3, got {}", self.d)));
        }
        if self.space == Space::Direction && self.d != 3 {
            return Err(field("space", "direction measurements need d = 3"));
        }
        if self.space == Space::RangeBearing && self.d != 2 {
            return Err(field("space", "range_bearing measurements need d = 2"));
        }
        for (name, p) in [("p_d", self.p_d), ("p_g", self.p_g)] {
            if !(p.is_finite() && p > 0.0 && p <= 1.0) {
                return Err(field(name, format!("must be in (0, 1], got {p}")));
            }
        }
        positive("clutter_density", self.clutter_density)?;
        let dof = self.d as f64 - f64::from(u8::from(self.space == Space::Direction));
        match self.gate {
            Some(g) => positive("gate", g).map(|_| g),
            None if self.p_g < 1.0 => Ok(crate::gating::chi2_quantile(self.p_g, dof)),
            None => Ok(f64::INFINITY),
        }
    }
}

fn positive(path: &str, v: f64) -> Result<(), AssocError> {
    match v.is_finite() && v > 0.0 {
        true => Ok(()),
        false => Err(field(path, format!("must be finite and positive, got {v}"))),
    }
}

/// Each detection's true target, by id, as an index into `targets`.
fn truth_of(
    truth: Vec<Option<serde_json::Value>>,
    targets: &[Target],
    detections: usize,
) -> Result<Vec<Option<usize>>, AssocError> {
    if truth.len() != detections {
        return Err(field(
            "truth",
            format!("has {} entries for {detections} detections", truth.len()),
        ));
    }
    let index = |j: usize, id: serde_json::Value| {
        targets
            .iter()
            .position(|tg| tg.id.as_ref() == Some(&id))
            .ok_or_else(|| field(format!("truth[{j}]"), format!("no target has id {id}")))
    };
    truth
        .into_iter()
        .enumerate()
        .map(|(j, id)| id.map(|id| index(j, id)).transpose())
        .collect()
}

impl TryFrom<ScanInput> for Scan {
    type Error = AssocError;
    fn try_from(i: ScanInput) -> Result<Self, AssocError> {
        let gate = i.gate()?;
        let mut targets: Vec<Target> = Vec::with_capacity(i.targets.len());
        for (t, ti) in i.targets.into_iter().enumerate() {
            let p = format!("targets[{t}]");
            let target = ti.checked(&p, i.d, i.space)?;
            if let Some(id) = &target.id {
                if let Some(t0) = targets.iter().position(|o| o.id.as_ref() == Some(id)) {
                    return Err(field(
                        format!("{p}.id"),
                        format!("{id} is also the id of targets[{t0}]"),
                    ));
                }
            }
            targets.push(target);
        }
        let mut detections = Vec::with_capacity(i.detections.len());
        for (j, z) in i.detections.into_iter().enumerate() {
            if z.len() != i.d {
                return Err(field(
                    format!("detections[{j}]"),
                    format!("has {} entries, d is {}", z.len(), i.d),
                ));
            }
            finite(&format!("detections[{j}]"), &z)?;
            if i.space == Space::Direction {
                unit(&format!("detections[{j}]"), &z)?;
            }
            detections.push(DVector::from_vec(z));
        }
        let truth = i
            .truth
            .map(|t| truth_of(t, &targets, detections.len()))
            .transpose()?;
        Ok(Scan {
            d: i.d,
            targets,
            detections,
            p_d: i.p_d,
            p_g: i.p_g,
            gate,
            clutter_density: i.clutter_density,
            space: i.space,
            truth,
        })
    }
}

impl Scan {
    /// Parses and validates one scan from JSON; errors name the field.
    pub fn from_json(v: &serde_json::Value) -> Result<Self, AssocError> {
        let input: ScanInput = serde_path_to_error::deserialize(v)
            .map_err(|e| field(e.path().to_string(), e.into_inner().to_string()))?;
        Scan::try_from(input)
    }
}

//! Constraints on the variables, registered as plugins: `c(x) = 0` (equality) or `c(x) ≤ 0`
//! (inequality), with Jacobians in the factor layout (column-major, one block per key, with
//! respect to the canonical right perturbation `p ← p + R v`, `R ← R Exp(ω)`).
//!
//! | kind | `c(x)` |
//! |---|---|
//! | `planar` | Pose3: `[p_z − h; (R e₃)_x; (R e₃)_y] = 0` (on the plane `z = h`, roll = pitch = 0); `∂p_z/∂v = R₂,:`, `∂(R e₃)/∂ω = −R ⌊e₃⌋×` |
//! | `box` | Pose3/Pose2/points: `[p − max; min − p] ≤ 0` per axis; `∂p/∂v = R` (`I` for points) |
//! | `max_range` | `‖p_j − p_i‖ − r_max ≤ 0`; `∂/∂v_i = −uᵀR_i`, `∂/∂v_j = uᵀR_j` |

use fg_core::factor::{FactorError, FactorResult};
use fg_core::manifold::skew;
use fg_core::registry::{deserialize_section, BuildError};
use fg_core::Schema;
use fg_core::{Key, Value, Values, VariableKind};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// One constraint on some variables.
pub trait Constraint: Send + Sync + std::fmt::Debug {
    fn kind(&self) -> &'static str;
    fn keys(&self) -> &[Key];
    fn dim(&self) -> usize;
    /// `c(x) = 0` if true, `c(x) ≤ 0` otherwise.
    fn is_equality(&self) -> bool;
    fn evaluate(
        &self,
        values: &Values,
        c: &mut [f64],
        jacobian: Option<&mut [f64]>,
    ) -> FactorResult;
}

/// Builds constraints from a configuration over the variables of `values`.
pub type ConstraintBuildFn =
    fn(&serde_json::Value, &Values) -> Result<Vec<Box<dyn Constraint>>, BuildError>;

fg_core::plugin_category!(
    /// A registered constraint kind.
    ConstraintPlugin,
    "constraint",
    ConstraintBuildFn
);

fn no_settings() -> serde_json::Value {
    serde_json::json!({})
}

fn planar_default() -> serde_json::Value {
    serde_json::to_value(PlanarConfig::default()).unwrap_or_default()
}

/// Builds every constraint of a list `[{"kind": ..., ...}, ...]`.
pub fn build_constraints(
    specs: &[serde_json::Value],
    values: &Values,
) -> Result<Vec<Box<dyn Constraint>>, BuildError> {
    let mut out = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let kind = spec
            .get("kind")
            .and_then(|k| k.as_str())
            .ok_or_else(|| BuildError::Field {
                section: "config",
                path: format!("constraints[{i}].kind"),
                message: "missing constraint kind".into(),
            })?;
        let p = ConstraintPlugin::find(kind)?;
        let mut cfg = spec.clone();
        if let Some(o) = cfg.as_object_mut() {
            o.remove("kind");
        }
        out.extend((p.build)(&cfg, values).map_err(|e| match e {
            BuildError::Field {
                section,
                path,
                message,
            } => BuildError::Field {
                section,
                path: format!("constraints[{i}].{path}"),
                message,
            },
            other => other,
        })?);
    }
    Ok(out)
}

fn pose_keys(
    keys: &Option<Vec<Key>>,
    values: &Values,
    kinds: &[VariableKind],
) -> Result<Vec<Key>, BuildError> {
    match keys {
        Some(ks) => {
            for &k in ks {
                let kind = values
                    .value(k)
                    .map(|v| v.kind())
                    .map_err(|e| BuildError::Field {
                        section: "config",
                        path: "keys".into(),
                        message: e.to_string(),
                    })?;
                if !kinds.contains(&kind) {
                    return Err(BuildError::Field {
                        section: "config",
                        path: "keys".into(),
                        message: format!("{k} is a {kind}; expected one of {kinds:?}"),
                    });
                }
            }
            Ok(ks.clone())
        }
        None => Ok(values
            .keys()
            .filter(|&k| {
                values
                    .value(k)
                    .map(|v| kinds.contains(&v.kind()))
                    .unwrap_or(false)
            })
            .collect()),
    }
}

/// Position and its derivative with respect to the key's tangent (`R` for poses, `I` for
/// points), as 3-vectors / 3 × d (2-D values pad z with 0).
fn position(v: &Value) -> Option<(Vector3<f64>, Vec<[f64; 3]>)> {
    match v {
        Value::Pose3(p) => {
            let r = p.rot.matrix();
            let mut cols = vec![[0.0; 3]; 6];
            for j in 0..3 {
                cols[3 + j] = [r[(0, j)], r[(1, j)], r[(2, j)]];
            }
            Some((p.t, cols))
        }
        Value::Pose2(p) => {
            let r = p.rotation();
            Some((
                Vector3::new(p.t.x, p.t.y, 0.0),
                vec![
                    [r[(0, 0)], r[(1, 0)], 0.0],
                    [r[(0, 1)], r[(1, 1)], 0.0],
                    [0.0; 3],
                ],
            ))
        }
        Value::Point3(p) => Some((*p, vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),
        Value::Point2(p) => Some((
            Vector3::new(p.x, p.y, 0.0),
            vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        )),
        _ => None,
    }
}

// ---- planar ----

#[derive(Clone, Debug, Default, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
struct PlanarConfig {
    /// Constrained poses (null: every Pose3).
    #[schema(ty = "[key] or null")]
    keys: Option<Vec<Key>>,
    /// Plane height (m).
    height: f64,
}

/// Ground-robot motion on the plane `z = h` with roll = pitch = 0.
#[derive(Clone, Debug)]
pub struct Planar {
    pub keys: [Key; 1],
    pub height: f64,
}

impl Constraint for Planar {
    fn kind(&self) -> &'static str {
        "planar"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        3
    }
    fn is_equality(&self) -> bool {
        true
    }
    fn evaluate(&self, values: &Values, c: &mut [f64], jac: Option<&mut [f64]>) -> FactorResult {
        let x: &fg_core::Pose3 = values.get(self.keys[0])?;
        let r = x.rot.matrix();
        c[0] = x.t.z - self.height;
        c[1] = r[(0, 2)];
        c[2] = r[(1, 2)];
        if let Some(j) = jac {
            j.fill(0.0);
            let d: Matrix3<f64> = -r * skew(&Vector3::z());
            for col in 0..3 {
                j[col * 3 + 1] = d[(0, col)];
                j[col * 3 + 2] = d[(1, col)];
                j[(3 + col) * 3] = r[(2, col)];
            }
        }
        Ok(())
    }
}

fn build_planar(
    v: &serde_json::Value,
    values: &Values,
) -> Result<Vec<Box<dyn Constraint>>, BuildError> {
    let c: PlanarConfig = deserialize_section("config", v)?;
    if !c.height.is_finite() {
        return Err(BuildError::Field {
            section: "config",
            path: "height".into(),
            message: "must be finite".into(),
        });
    }
    Ok(pose_keys(&c.keys, values, &[VariableKind::Pose3])?
        .into_iter()
        .map(|k| {
            Box::new(Planar {
                keys: [k],
                height: c.height,
            }) as Box<dyn Constraint>
        })
        .collect())
}

// ---- box ----

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
struct BoxConfig {
    #[serde(default)]
    /// Constrained variables (null: every pose or point of the dimension).
    #[schema(ty = "[key] or null")]
    keys: Option<Vec<Key>>,
    /// Lower corner (m).
    #[schema(ty = "[f64; 2 or 3]")]
    min: Vec<f64>,
    /// Upper corner (m).
    #[schema(ty = "[f64; 2 or 3]")]
    max: Vec<f64>,
}

/// Axis-aligned bounds on a position (an arena).
#[derive(Clone, Debug)]
pub struct BoxBounds {
    pub keys: [Key; 1],
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

impl Constraint for BoxBounds {
    fn kind(&self) -> &'static str {
        "box"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        2 * self.min.len()
    }
    fn is_equality(&self) -> bool {
        false
    }
    fn evaluate(&self, values: &Values, c: &mut [f64], jac: Option<&mut [f64]>) -> FactorResult {
        let v = values.value(self.keys[0])?;
        let (p, dp) = position(v).ok_or(FactorError::Invalid {
            field: "keys".into(),
            reason: format!("{} has no position", v.kind()),
        })?;
        let a = self.min.len();
        for i in 0..a {
            c[i] = p[i] - self.max[i];
            c[a + i] = self.min[i] - p[i];
        }
        if let Some(j) = jac {
            let m = 2 * a;
            for (col, d) in dp.iter().enumerate() {
                for i in 0..a {
                    j[col * m + i] = d[i];
                    j[col * m + a + i] = -d[i];
                }
            }
        }
        Ok(())
    }
}

fn build_box(
    v: &serde_json::Value,
    values: &Values,
) -> Result<Vec<Box<dyn Constraint>>, BuildError> {
    let c: BoxConfig = deserialize_section("config", v)?;
    let bad = |path: &str, message: String| BuildError::Field {
        section: "config",
        path: path.into(),
        message,
    };
    if c.min.len() != c.max.len() || !(2..=3).contains(&c.min.len()) {
        return Err(bad(
            "min",
            format!(
                "min and max need 2 or 3 entries each, got {} and {}",
                c.min.len(),
                c.max.len()
            ),
        ));
    }
    for i in 0..c.min.len() {
        if !(c.min[i].is_finite() && c.max[i].is_finite() && c.min[i] < c.max[i]) {
            return Err(bad(
                "max",
                format!(
                    "axis {i}: need finite min < max, got {} and {}",
                    c.min[i], c.max[i]
                ),
            ));
        }
    }
    let kinds = if c.min.len() == 3 {
        vec![VariableKind::Pose3, VariableKind::Point3]
    } else {
        vec![VariableKind::Pose2, VariableKind::Point2]
    };
    Ok(pose_keys(&c.keys, values, &kinds)?
        .into_iter()
        .map(|k| {
            Box::new(BoxBounds {
                keys: [k],
                min: c.min.clone(),
                max: c.max.clone(),
            }) as Box<dyn Constraint>
        })
        .collect())
}

// ---- max_range ----

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
struct MaxRangeConfig {
    /// Constrained pairs.
    #[schema(ty = "[[key, key]]")]
    pairs: Vec<[Key; 2]>,
    /// Largest distance (m).
    max: f64,
}

/// A largest distance between two positions.
#[derive(Clone, Debug)]
pub struct MaxRange {
    pub keys: [Key; 2],
    pub max: f64,
}

impl Constraint for MaxRange {
    fn kind(&self) -> &'static str {
        "max_range"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        1
    }
    fn is_equality(&self) -> bool {
        false
    }
    fn evaluate(&self, values: &Values, c: &mut [f64], jac: Option<&mut [f64]>) -> FactorResult {
        let (a, b) = (values.value(self.keys[0])?, values.value(self.keys[1])?);
        let none = |v: &Value| FactorError::Invalid {
            field: "pairs".into(),
            reason: format!("{} has no position", v.kind()),
        };
        let (pa, da) = position(a).ok_or_else(|| none(a))?;
        let (pb, db) = position(b).ok_or_else(|| none(b))?;
        let d = pb - pa;
        let n = d.norm();
        c[0] = n - self.max;
        if let Some(j) = jac {
            let u = if n > 1e-12 { d / n } else { Vector3::zeros() };
            for (col, dd) in da.iter().enumerate() {
                j[col] = -(u.x * dd[0] + u.y * dd[1] + u.z * dd[2]);
            }
            for (col, dd) in db.iter().enumerate() {
                j[da.len() + col] = u.x * dd[0] + u.y * dd[1] + u.z * dd[2];
            }
        }
        Ok(())
    }
}

fn build_max_range(
    v: &serde_json::Value,
    values: &Values,
) -> Result<Vec<Box<dyn Constraint>>, BuildError> {
    let c: MaxRangeConfig = deserialize_section("config", v)?;
    if !(c.max.is_finite() && c.max > 0.0) {
        return Err(BuildError::Field {
            section: "config",
            path: "max".into(),
            message: format!("must be finite and positive, got {}", c.max),
        });
    }
    for (i, p) in c.pairs.iter().enumerate() {
        for k in p {
            if !values.contains(*k) {
                return Err(BuildError::Field {
                    section: "config",
                    path: format!("pairs[{i}]"),
                    message: format!("no variable {k}"),
                });
            }
        }
    }
    Ok(c.pairs
        .iter()
        .map(|&keys| Box::new(MaxRange { keys, max: c.max }) as Box<dyn Constraint>)
        .collect())
}

inventory::submit! {
    ConstraintPlugin {
        name: "planar",
        description: "Pose3 on the plane z = height with roll = pitch = 0 (ground robots); equality",
        default_config: planar_default,
        config_fields: <PlanarConfig as fg_core::Schema>::fields,
        build: build_planar,
    }
}

inventory::submit! {
    ConstraintPlugin {
        name: "box",
        description: "Axis-aligned bounds min <= p <= max on positions (an arena); inequality",
        default_config: no_settings,
        config_fields: <BoxConfig as fg_core::Schema>::fields,
        build: build_box,
    }
}

inventory::submit! {
    ConstraintPlugin {
        name: "max_range",
        description: "Largest distance between two positions, |p_j - p_i| <= max; inequality",
        default_config: no_settings,
        config_fields: <MaxRangeConfig as fg_core::Schema>::fields,
        build: build_max_range,
    }
}

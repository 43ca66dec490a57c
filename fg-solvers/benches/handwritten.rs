//! The factors as they were written by hand before the typed container (`fg_core::Typed`),
//! under the same kind names: the reference of the `container` benchmarks. Each evaluates
//! straight into the solver's buffers; the typed container fills fixed-size blocks and copies
//! them.

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::{FactorGraph, Key, NoiseModel, Pose3, PoseChart, RobustKernel, Values};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Between3 {
    keys: [Key; 2],
    z: Pose3,
    noise: NoiseModel,
    chart: PoseChart,
    robust: Option<RobustKernel>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Prior3 {
    #[serde(alias = "key", deserialize_with = "one")]
    keys: [Key; 1],
    z: Pose3,
    noise: NoiseModel,
    chart: PoseChart,
    robust: Option<RobustKernel>,
}

fn one<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[Key; 1], D::Error> {
    Ok([Key::deserialize(d)?])
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Range3 {
    keys: [Key; 2],
    range: f64,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
}

/// `impl Factor` for a hand-written factor: the methods every one has alike, and `evaluate`
/// with the given body (`$s` is `self`, `$v` the values, `$r` the residual, `$j` the Jacobian).
macro_rules! hand_written {
    ($ty:ident, $kind:literal, $dim:literal, |$s:ident, $v:ident, $r:ident, $j:ident| $body:block) => {
        impl Factor for $ty {
            fn kind(&self) -> &'static str {
                $kind
            }
            fn keys(&self) -> &[Key] {
                &self.keys
            }
            fn dim(&self) -> usize {
                $dim
            }
            fn noise(&self) -> &NoiseModel {
                &self.noise
            }
            fn robust(&self) -> Option<&RobustKernel> {
                self.robust.as_ref()
            }
            fn validate(&self) -> Result<(), FactorError> {
                Ok(())
            }
            fn clone_box(&self) -> Box<dyn Factor> {
                Box::new(self.clone())
            }
            fn evaluate(
                &$s,
                $v: &Values,
                $r: &mut [f64],
                $j: Option<&mut [f64]>,
            ) -> Result<(), FactorError> {
                $body
            }
        }
    };
}

hand_written!(Between3, "between_pose3", 6, |self, v, r, j| {
    let xi: &Pose3 = v.get(self.keys[0])?;
    let xj: &Pose3 = v.get(self.keys[1])?;
    let Some(j) = j else {
        r.copy_from_slice(xi.between_residual(xj, &self.z, self.chart).as_slice());
        return Ok(());
    };
    let (e, hi, hj) = xi.between_error(xj, &self.z, self.chart);
    r.copy_from_slice(e.as_slice());
    put_block(j, 0, &hi);
    put_block(j, 6, &hj);
    Ok(())
});

hand_written!(Prior3, "prior_pose3", 6, |self, v, r, j| {
    let x: &Pose3 = v.get(self.keys[0])?;
    let (e, h) = Pose3::chart_coordinates(&self.z.between(x), self.chart);
    r.copy_from_slice(e.as_slice());
    if let Some(j) = j {
        put_block(j, 0, &h);
    }
    Ok(())
});

hand_written!(Range3, "range_pose3", 1, |self, v, r, j| {
    let xi: &Pose3 = v.get(self.keys[0])?;
    let xj: &Pose3 = v.get(self.keys[1])?;
    let d = xj.t - xi.t;
    let n = d.norm();
    let u = if n < 1e-9 { d * 0.0 } else { d / n };
    r[0] = n - self.range;
    if let Some(j) = j {
        let gi = -(xi.rot.unrotate(&u));
        let gj = xj.rot.unrotate(&u);
        j[..3].fill(0.0);
        j[3..6].copy_from_slice(gi.as_slice());
        j[6..9].fill(0.0);
        j[9..12].copy_from_slice(gj.as_slice());
    }
    Ok(())
});

/// The hand-written counterpart of a typed factor, through its saved fields.
pub fn handwritten(f: &dyn Factor) -> Option<Box<dyn Factor>> {
    let v = serde_json::to_value(f).ok()?;
    Some(match f.kind() {
        "between_pose3" => Box::new(serde_json::from_value::<Between3>(v).ok()?),
        "prior_pose3" => Box::new(serde_json::from_value::<Prior3>(v).ok()?),
        "range_pose3" => Box::new(serde_json::from_value::<Range3>(v).ok()?),
        _ => f.clone_box(),
    })
}

/// The graph with every factor replaced by its hand-written counterpart (`hand`) or by its
/// reloaded self: both through the same saved fields, so the noise models are built alike.
pub fn rebuilt_graph(g: &FactorGraph, hand: bool) -> Option<FactorGraph> {
    let mut h = FactorGraph::new();
    for (_, f) in g.iter() {
        let f = if hand {
            handwritten(f)?
        } else {
            serde_json::from_value::<Box<dyn Factor>>(serde_json::to_value(f).ok()?).ok()?
        };
        h.add(f).ok()?;
    }
    Some(h)
}

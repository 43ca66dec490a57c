//! Serialised forms: `Rot3` as `[w, x, y, z]`; `Pose3` as `{"q": [w, x, y, z], "t": [x, y, z]}`;
//! `Pose2` as `{"t": [x, y], "theta": θ}`. Quaternions must be unit to 1e-6 and are
//! renormalised; every component must be finite.

use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

use super::{Pose2, Pose3, Rot3};

pub(crate) fn rot_from(q: [f64; 4]) -> Result<Rot3, String> {
    if q.iter().any(|c| !c.is_finite()) {
        return Err(format!(
            "quaternion [w, x, y, z] = {q:?} has a non-finite component"
        ));
    }
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if (n - 1.0).abs() > 1e-6 {
        return Err(format!(
            "quaternion [w, x, y, z] = {q:?} is not unit (norm {n})"
        ));
    }
    Rot3::from_quaternion(q[0], q[1], q[2], q[3]).ok_or_else(|| "zero quaternion".to_string())
}

fn finite<E: Error>(what: &str, xs: &[f64]) -> Result<(), E> {
    match xs.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(E::custom(format!(
            "{what} has a non-finite component ({x})"
        ))),
        None => Ok(()),
    }
}

impl Serialize for Rot3 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.wxyz().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Rot3 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        rot_from(<[f64; 4]>::deserialize(d)?).map_err(D::Error::custom)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Pose3Repr {
    q: [f64; 4],
    t: [f64; 3],
}

impl Serialize for Pose3 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Pose3Repr {
            q: self.rot.wxyz(),
            t: [self.t.x, self.t.y, self.t.z],
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Pose3 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = Pose3Repr::deserialize(d)?;
        finite("translation t", &r.t)?;
        Ok(Pose3::new(
            rot_from(r.q).map_err(D::Error::custom)?,
            r.t.into(),
        ))
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Pose2Repr {
    t: [f64; 2],
    theta: f64,
}

impl Serialize for Pose2 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Pose2Repr {
            t: [self.t.x, self.t.y],
            theta: self.theta,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Pose2 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = Pose2Repr::deserialize(d)?;
        finite("pose2", &[r.t[0], r.t[1], r.theta])?;
        // Keep the stored heading bits when it is already wrapped.
        let theta = if r.theta > -std::f64::consts::PI && r.theta <= std::f64::consts::PI {
            r.theta
        } else {
            super::wrap_angle(r.theta)
        };
        Ok(Pose2 {
            t: r.t.into(),
            theta,
        })
    }
}

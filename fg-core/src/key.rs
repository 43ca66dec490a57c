//! Keys naming variables.
//!
//! A symbolic key has a kind letter, a robot and a time step (`x2:15` is the pose of robot 2 at
//! step 15), or a letter and an index alone (`l7`, landmark 7). Imported graphs use plain
//! integer keys (`42`). Keys pack into one `u64`: bits 56-63 the kind letter (0 for plain keys),
//! bits 40-55 the robot (`0xFFFF` for none), bits 0-39 the step or index.

use std::fmt;
use std::str::FromStr;

const NO_ROBOT: u64 = 0xFFFF;
const INDEX_BITS: u32 = 40;
const INDEX_MASK: u64 = (1 << INDEX_BITS) - 1;
/// The largest step or index a symbolic key holds.
pub const MAX_INDEX: u64 = INDEX_MASK;

/// A variable's name.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Key(u64);

impl std::hash::Hash for Key {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        state.write_u64(self.0);
    }
}

/// Why a key could not be made or parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("key kind must be a lowercase ASCII letter, got {0:?}")]
    Kind(char),
    #[error("robot {0} is out of range (0..65535)")]
    Robot(u64),
    #[error("index {0} is out of range (at most 2^40 - 1)")]
    Index(u64),
    #[error("plain key {0} is out of range (at most 2^56 - 1)")]
    Plain(u64),
    #[error("cannot parse key {0:?}: expected `x2:15`, `l7` or an integer")]
    Parse(String),
}

impl Key {
    /// A plain integer key, as in g2o and TORO files.
    pub fn plain(id: u64) -> Result<Self, KeyError> {
        if id >> 56 != 0 {
            return Err(KeyError::Plain(id));
        }
        Ok(Self(id))
    }

    /// `kind` letter, robot and step, printed `x2:15`.
    pub fn new(kind: char, robot: u16, step: u64) -> Result<Self, KeyError> {
        if !kind.is_ascii_lowercase() {
            return Err(KeyError::Kind(kind));
        }
        if u64::from(robot) == NO_ROBOT {
            return Err(KeyError::Robot(u64::from(robot)));
        }
        if step > INDEX_MASK {
            return Err(KeyError::Index(step));
        }
        Ok(Self(
            ((kind as u64) << 56) | (u64::from(robot) << INDEX_BITS) | step,
        ))
    }

    /// `kind` letter and index, printed `l7`.
    pub fn symbol(kind: char, index: u64) -> Result<Self, KeyError> {
        if !kind.is_ascii_lowercase() {
            return Err(KeyError::Kind(kind));
        }
        if index > INDEX_MASK {
            return Err(KeyError::Index(index));
        }
        Ok(Self(
            ((kind as u64) << 56) | (NO_ROBOT << INDEX_BITS) | index,
        ))
    }

    /// The pose of `robot` at `step`: `x{robot}:{step}`. Panics only if `step ≥ 2^40`.
    pub fn pose(robot: u16, step: u64) -> Self {
        Self::new('x', robot, step).expect("step below 2^40")
    }

    /// Landmark `id`: `l{id}`.
    pub fn landmark(id: u64) -> Self {
        Self::symbol('l', id).expect("landmark index below 2^40")
    }

    pub fn raw(self) -> u64 {
        self.0
    }

    /// The key of packed bits (no checks: for names derived from valid keys).
    pub(crate) fn from_raw(raw: u64) -> Self {
        Self(raw)
    }

    /// The kind letter, `None` for plain keys.
    pub fn kind(self) -> Option<char> {
        let c = (self.0 >> 56) as u8;
        (c != 0).then_some(c as char)
    }

    /// The robot of a `x2:15`-style key.
    pub fn robot(self) -> Option<u16> {
        let r = (self.0 >> INDEX_BITS) & 0xFFFF;
        (self.kind().is_some() && r != NO_ROBOT).then_some(r as u16)
    }

    /// The step, index, or plain integer.
    pub fn index(self) -> u64 {
        if self.kind().is_some() {
            self.0 & INDEX_MASK
        } else {
            self.0
        }
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.kind(), self.robot()) {
            (None, _) => write!(f, "{}", self.0),
            (Some(k), Some(r)) => write!(f, "{k}{r}:{}", self.index()),
            (Some(k), None) => write!(f, "{k}{}", self.index()),
        }
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl FromStr for Key {
    type Err = KeyError;
    fn from_str(s: &str) -> Result<Self, KeyError> {
        let bad = || KeyError::Parse(s.to_string());
        let first = s.chars().next().ok_or_else(bad)?;
        if first.is_ascii_digit() {
            return Key::plain(s.parse().map_err(|_| bad())?);
        }
        let rest = &s[first.len_utf8()..];
        match rest.split_once(':') {
            Some((r, k)) => {
                let r: u64 = r.parse().map_err(|_| bad())?;
                let r = u16::try_from(r).map_err(|_| KeyError::Robot(r))?;
                Key::new(first, r, k.parse().map_err(|_| bad())?)
            }
            None => Key::symbol(first, rest.parse().map_err(|_| bad())?),
        }
    }
}

impl serde::Serialize for Key {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.kind() {
            None => s.serialize_u64(self.0),
            Some(_) => s.collect_str(self),
        }
    }
}

impl<'de> serde::Deserialize<'de> for Key {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Key;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a key: an integer, or a string like \"x2:15\" or \"l7\"")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Key, E> {
                Key::plain(v).map_err(E::custom)
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Key, E> {
                u64::try_from(v)
                    .map_err(E::custom)
                    .and_then(|v| Key::plain(v).map_err(E::custom))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Key, E> {
                v.parse().map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_starting_with_a_multibyte_character_is_refused_not_a_panic() {
        for s in ["é1", "é1:2", "€", "x€", "ß:1"] {
            assert!(s.parse::<Key>().is_err(), "{s}");
        }
        assert_eq!(
            "x2:15".parse::<Key>().unwrap(),
            Key::new('x', 2, 15).unwrap()
        );
    }
}

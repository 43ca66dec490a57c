//! The start-up check refuses a kind whose own field takes a name the container reads: a
//! measurement's `weight` would be read as the association weight and never reach the model.

use fg_core::{Inputs, JacobiansOut, Model, Point2, Schema};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
struct Scale {
    /// Clashes with the association weight.
    weight: f64,
    /// Clashes with the configuration's kernel.
    robust: f64,
}

/// test: a field under a reserved name
#[fg_core::model(vars = (Point2,), sigmas = [1.0])]
impl Model for Scale {
    fn residual(&self, (p,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        if let Some((h,)) = j {
            h[0] = 1.0;
        }
        Vector1::new(p.x - self.weight - self.robust)
    }
    fn sample(_: &mut dyn rand::RngCore) -> (Self, (Point2,)) {
        (
            Self {
                weight: 1.0,
                robust: 0.0,
            },
            (Point2::zeros(),),
        )
    }
}

fg_core::register_model!("reserved_field_test" => Scale);

#[test]
fn a_field_under_a_reserved_name_fails_the_start_up_check() {
    let e = fg_core::registry::check_linked(&[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("reserved_field_test") && e.contains("that the container reads itself"),
        "{e}"
    );
}

/// Settings without `#[serde(default)]`: a partial configuration is read over the default.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
struct Offsets {
    /// First offset.
    a: f64,
    /// Second offset.
    b: f64,
}

impl Default for Offsets {
    fn default() -> Self {
        Self { a: 1.0, b: 2.0 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
struct Shifted {
    #[serde(default)]
    #[schema(skip)]
    shift: f64,
}

/// test: settings read over their default
#[fg_core::model(vars = (Point2,), config = Offsets, sigmas = [1.0])]
impl Model for Shifted {
    fn residual(&self, (p,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        if let Some((h,)) = j {
            h[0] = 1.0;
        }
        Vector1::new(p.x - self.shift)
    }
    fn configure(&mut self, c: &Offsets) -> Result<(), fg_core::FactorError> {
        self.shift = c.a + c.b;
        Ok(())
    }
    fn sample(_: &mut dyn rand::RngCore) -> (Self, (Point2,)) {
        (Self { shift: 0.0 }, (Point2::zeros(),))
    }
}

fg_core::register_model!("partial_config_test" => Shifted);

#[test]
fn a_partial_configuration_is_read_over_the_default() {
    use fg_core::registry::build_factor;
    use serde_json::json;
    let f = build_factor(
        "partial_config_test",
        &json!({"a": 5.0}),
        &json!({"key": "p0"}),
    )
    .unwrap();
    let mut v = fg_core::Values::new();
    v.set("p0".parse().unwrap(), Point2::new(10.0, 0.0));
    let mut r = [0.0];
    f.evaluate(&v, &mut r, None).unwrap();
    assert_eq!(r[0], 10.0 - 5.0 - 2.0);
    let e = build_factor(
        "partial_config_test",
        &json!({"c": 1.0}),
        &json!({"key": "p0"}),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("config") && e.contains("unknown field `c`"),
        "{e}"
    );
}

/// A plugin variable saving a field under the entry's own `type`, and one taking a built-in
/// type's name: both would not survive a save and load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
struct Clock {
    /// Clashes with the saved entry's type.
    r#type: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
struct Shadow {
    /// A value.
    v: f64,
}

macro_rules! scalar_manifold {
    ($t:ty, $name:literal, $f:ident) => {
        impl fg_core::Manifold for $t {
            const NAME: &'static str = $name;
            const DESCRIPTION: &'static str = "test";
            const DIM: usize = 1;
            fn retract(&self, d: &[f64]) -> Self {
                Self { $f: self.$f + d[0] }
            }
            fn local(&self, o: &Self, out: &mut [f64]) {
                out[0] = o.$f - self.$f;
            }
            fn is_finite(&self) -> bool {
                self.$f.is_finite()
            }
        }
        fg_core::register_variable!($t);
    };
}
scalar_manifold!(Clock, "clock_test", r#type);
scalar_manifold!(Shadow, "pose2", v);

#[test]
fn every_field_clash_is_found() {
    let all: Vec<String> = fg_core::registry::field_problems()
        .iter()
        .map(|e| e.to_string())
        .collect();
    for want in [
        "`reserved_field_test` has a measurement field `weight`",
        "`reserved_field_test` has a measurement field `robust`",
        "`clock_test` has a saved field `type`",
        "variable type `pose2` takes the name of a built-in type",
    ] {
        assert!(all.iter().any(|e| e.contains(want)), "{want}: {all:?}");
    }
}

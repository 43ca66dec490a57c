//! The start-up check refuses a kind whose own field takes a name the container reads: a
//! measurement's `weight` would be read as the association weight and never reach the model.

use fg_core::{Inputs, Jacobians, Model, NoConfig, Point2, Schema};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
struct Scale {
    /// Clashes with the association weight.
    weight: f64,
}

impl Model for Scale {
    type Vars = (Point2,);
    type Residual = Vector1<f64>;
    type Config = NoConfig;
    const DESCRIPTION: &'static str = "test: a field under a reserved name";
    const SIGMAS: &'static [f64] = &[1.0];
    fn residual(&self, (p,): Inputs<'_, Self>, j: Option<&mut Jacobians<Self>>) -> Vector1<f64> {
        if let Some((h,)) = j {
            h[0] = 1.0;
        }
        Vector1::new(p.x - self.weight)
    }
    fn sample(_: &mut dyn rand::RngCore) -> (Self, (Point2,)) {
        (Self { weight: 1.0 }, (Point2::zeros(),))
    }
}

fg_core::register_model!("reserved_field_test" => Scale);

#[test]
fn a_field_under_a_reserved_name_fails_the_start_up_check() {
    let e = fg_core::registry::check_linked(&[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("reserved_field_test") && e.contains("measurement field `weight`"),
        "{e}"
    );
}

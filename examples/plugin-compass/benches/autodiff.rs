//! One linearisation of `between_pose3` (hand-written Jacobian) and of the same factor by
//! automatic differentiation (`between_pose3_autodiff`), side by side on the same 256 random
//! pose pairs: `cargo bench -p plugin-compass`.

use criterion::{criterion_group, criterion_main, Criterion};
use fg_core::factor::{linearize, Factor};
use fg_core::Values;

#[path = "../tests/pairs.rs"]
mod pairs;

type Case = (Box<dyn Factor>, Box<dyn Factor>, Values);

fn cases() -> Vec<Case> {
    pairs::pairs(5, 256)
        .into_iter()
        .map(|(hand, auto, v)| (Box::new(hand) as Box<dyn Factor>, Box::new(auto) as _, v))
        .collect()
}

fn between(c: &mut Criterion) {
    let cases = cases();
    let mut group = c.benchmark_group("between_pose3_linearize_256");
    let (mut r, mut j) = ([0.0; 6], [0.0; 72]);
    for round in 0..2 {
        group.bench_function(format!("hand-written/{round}"), |b| {
            b.iter(|| {
                for (f, _, v) in &cases {
                    linearize(f.as_ref(), v, &mut r, &mut j).unwrap();
                }
            })
        });
        group.bench_function(format!("autodiff/{round}"), |b| {
            b.iter(|| {
                for (_, f, v) in &cases {
                    linearize(f.as_ref(), v, &mut r, &mut j).unwrap();
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, between);
criterion_main!(benches);

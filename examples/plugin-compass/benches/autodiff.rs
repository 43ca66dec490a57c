//! One linearisation of `between_pose3` (hand-written Jacobian) and of the same factor by
//! automatic differentiation (`between_pose3_autodiff`), side by side on the same 256 random
//! pose pairs: `cargo bench -p plugin-compass`.

use criterion::{criterion_group, criterion_main, Criterion};
use fg_core::factor::{linearize, Factor};
use fg_core::{random, Key, NoiseModel, PoseChart, Typed, Values};
use fg_factors::between::{Between, BetweenPose3};
use plugin_compass::BetweenAutodiff;
use rand::rngs::StdRng;
use rand::SeedableRng;

type Case = (Box<dyn Factor>, Box<dyn Factor>, Values);

fn cases() -> Vec<Case> {
    let mut rng = StdRng::seed_from_u64(5);
    let keys = [Key::pose(0, 0), Key::pose(0, 1)];
    let noise = NoiseModel::isotropic(6, 0.1).unwrap();
    (0..256)
        .map(|_| {
            let (xi, xj, e) = (
                random::pose3(&mut rng),
                random::pose3(&mut rng),
                random::pose3(&mut rng),
            );
            let z = xi.between(&xj).compose(&e.inverse());
            let mut v = Values::new();
            v.set(keys[0], xi);
            v.set(keys[1], xj);
            let hand: BetweenPose3 = Typed::new(
                keys,
                Between {
                    z,
                    chart: PoseChart::Lie,
                },
                noise.clone(),
            );
            let auto = Typed::new(keys, BetweenAutodiff { z }, noise.clone());
            (
                Box::new(hand) as Box<dyn Factor>,
                Box::new(auto) as Box<dyn Factor>,
                v,
            )
        })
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

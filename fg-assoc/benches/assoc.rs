//! criterion benchmarks of one scan (gating, likelihoods, clustering and joint probabilities):
//! 5 targets × 20 detections and 10 × 40 with heavily overlapping gates, GNN on the same, and
//! how exact JPDA grows with the cluster size (n targets, 2n detections, one cluster), and the
//! k-best approximation on crowded scans up to 100 targets × 200 detections.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use fg_assoc::{build_associator, Scan};
use serde_json::json;

/// `n` targets 0.5 apart on a line (unit covariances, so every gate overlaps its neighbours')
/// and `m` detections spread among them.
pub fn crowded_scan(n: usize, m: usize) -> Scan {
    let targets: Vec<_> = (0..n)
        .map(|i| json!({"id": i, "zhat": [0.5 * i as f64, 0.0], "S": [[1.0, 0.1], [0.1, 1.0]]}))
        .collect();
    let detections: Vec<_> = (0..m)
        .map(|j| {
            let x = 0.5 * (n as f64 - 1.0) * (j as f64 / (m.max(2) - 1) as f64);
            json!([
                x + 0.1 * ((j * 7) % 5) as f64 - 0.2,
                0.3 * ((j * 3) % 4) as f64 - 0.45
            ])
        })
        .collect();
    Scan::from_json(&json!({"d": 2, "targets": targets, "detections": detections, "p_d": 0.9, "p_g": 0.999, "clutter_density": 0.05})).unwrap()
}

fn scans(c: &mut Criterion) {
    let mut g = c.benchmark_group("scan");
    for (n, m) in [(5, 20), (10, 40)] {
        let s = crowded_scan(n, m);
        for method in ["jpda", "gnn", "pda"] {
            let a = build_associator(method, &json!({})).unwrap();
            g.bench_function(format!("{method}_{n}x{m}"), |b| {
                b.iter(|| a.associate(&s).unwrap())
            });
        }
        for k in [50, 200] {
            let approx =
                build_associator("jpda", &json!({"max_exact_targets": 0, "k_best": k})).unwrap();
            g.bench_function(format!("jpda_murty{k}_{n}x{m}"), |b| {
                b.iter(|| approx.associate(&s).unwrap())
            });
        }
    }
    g.finish();
}

fn growth(c: &mut Criterion) {
    let mut g = c.benchmark_group("jpda_exact_growth");
    g.sample_size(20);
    let a = build_associator("jpda", &json!({"max_exact_targets": 16})).unwrap();
    for n in [2usize, 4, 6, 8, 10, 12, 14] {
        let s = crowded_scan(n, 2 * n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &s, |b, s| {
            b.iter(|| a.associate(s).unwrap())
        });
    }
    g.finish();
}

/// The default JPDA on crowded scans too large for the exact sum (one cluster of n targets
/// and 2n detections): Murty's 50 best events (the default), and 200.
fn crowded(c: &mut Criterion) {
    let mut g = c.benchmark_group("jpda_kbest_growth");
    g.sample_size(10);
    for k in [50, 200] {
        let a = build_associator("jpda", &json!({ "k_best": k })).unwrap();
        for n in [25usize, 50, 100] {
            let s = crowded_scan(n, 2 * n);
            let id = BenchmarkId::new(format!("k{k}"), format!("{n}x{}", 2 * n));
            g.bench_with_input(id, &s, |b, s| b.iter(|| a.associate(s).unwrap()));
        }
    }
    g.finish();
}

criterion_group!(benches, scans, growth, crowded);
criterion_main!(benches);

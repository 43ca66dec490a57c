//! criterion benchmarks on the standard problems in `data/problems` (or `FG_PROBLEMS`; see docs/data.md):
//! one Gauss-Newton iteration (linearise, factorise, solve) on sphere2500 and w20000, full
//! Levenberg-Marquardt solves of the team problems, and one sliding-window step, batch and
//! incremental (window of 10 keyframes, 3 and 10 robots: add a keyframe, marginalise the
//! oldest, re-solve).
//!
//! The `container` group runs the Gauss-Newton iteration and the window step twice in one run:
//! the shipped (typed) factors and the hand-written ones they replaced (`handwritten.rs`).
//!
//! `cargo bench -p fg-solvers`; set `FG_BENCH_LARGE=1` to add the slow full solves
//! (sphere2500, w20000, N3_K2000, N50_K200). Problems that are not present are skipped.

mod handwritten;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{criterion_group, criterion_main, Criterion};
use fg_core::{FactorGraph, Values};
use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_solvers::linear::Factorization;
use fg_solvers::report::PhaseTimes;
use fg_solvers::system::{Damping, LinearSystem};
use fg_solvers::window::{split_by_step, RecordedStep};
use fg_solvers::{
    build_solver, FixedLagSmoother, IncrementalSettings, IncrementalSmoother, Smoother,
};

fn problems() -> PathBuf {
    std::env::var_os("FG_PROBLEMS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/problems"))
}

fn load(name: &str) -> Option<(FactorGraph, Values)> {
    let p = problems().join(format!("{name}.g2o"));
    let pg = read_pose_graph(&p, &ReadOptions::default()).ok()?;
    Some((pg.graph, pg.values))
}

/// One Gauss-Newton iteration: linearise, factorise, solve.
fn bench_gn(
    group: &mut criterion::BenchmarkGroup<'_, WallTime>,
    id: &str,
    g: &FactorGraph,
    v: &Values,
) {
    let mut sys =
        LinearSystem::new(g, v, None, Factorization::Auto, &mut PhaseTimes::default()).unwrap();
    let mut delta = vec![0.0; sys.structure.n_scalar()];
    group.bench_function(id, |b| {
        b.iter(|| {
            sys.linearize(g, v).unwrap();
            sys.factorize(0.0, Damping::Isotropic, 0.0, 0.0).unwrap();
            sys.solve_step(&mut delta);
        })
    });
}

fn gn_iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("gn_iteration");
    group.sample_size(20);
    for name in ["sphere2500_odom_init", "w20000_init", "multirobot_N10_K200"] {
        let Some((g, v)) = load(name) else { continue };
        bench_gn(&mut group, name, &g, &v);
    }
    group.finish();
}

/// The typed container against the hand-written factors, side by side.
fn container(c: &mut Criterion) {
    let mut group = c.benchmark_group("container");
    group.sample_size(30);
    for name in ["sphere2500_odom_init", "multirobot_N10_K200"] {
        let Some((g, v)) = load(name) else { continue };
        let (Some(g), Some(h)) = (
            handwritten::rebuilt_graph(&g, false),
            handwritten::rebuilt_graph(&g, true),
        ) else {
            continue;
        };
        for round in 0..2 {
            bench_gn(&mut group, &format!("gn/{name}/typed/{round}"), &g, &v);
            bench_gn(
                &mut group,
                &format!("gn/{name}/handwritten/{round}"),
                &h,
                &v,
            );
        }
    }
    if let Some((g, v)) = load("multirobot_N10_K200") {
        let hand = handwritten::rebuilt_graph(&g, true).unwrap();
        let g = handwritten::rebuilt_graph(&g, false).unwrap();
        for round in 0..2 {
            for (label, graph) in [("typed", &g), ("handwritten", &hand)] {
                let steps = split_by_step(graph, &v, 200);
                bench_window(&mut group, &format!("window/N10/{label}/{round}"), &steps);
            }
        }
    }
    group.finish();
}

/// One sliding-window step of the batch window (10 keyframes, Gauss-Newton, marginalising).
fn bench_window(
    group: &mut criterion::BenchmarkGroup<'_, WallTime>,
    id: &str,
    steps: &[RecordedStep],
) {
    let fresh = || {
        FixedLagSmoother::new(
            build_solver("gauss-newton", &serde_json::json!({})).unwrap(),
            10,
            true,
        )
    };
    group.bench_function(id, |b| {
        b.iter_custom(|iters| {
            replay(iters, steps, fresh, |sm, st| {
                sm.update(st.predicted_values(&sm.values), st.factors())
                    .unwrap();
            })
        })
    });
}

fn lm_solve(c: &mut Criterion) {
    let mut group = c.benchmark_group("lm_solve");
    group.sample_size(10);
    let mut names = vec![
        "pose3example_prior",
        "multirobot_N3_K200",
        "multirobot_N10_K200",
    ];
    if std::env::var_os("FG_BENCH_LARGE").is_some() {
        names.extend([
            "sphere2500_odom_init",
            "sphere2500_chordal_init",
            "w20000_init",
            "multirobot_N3_K2000",
            "multirobot_N50_K200",
        ]);
    }
    for name in names {
        let Some((g, v)) = load(name) else { continue };
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let mut lm =
                        build_solver("levenberg-marquardt", &serde_json::json!({})).unwrap();
                    let mut x = v.clone();
                    let t = Instant::now();
                    lm.optimize(&g, &mut x).unwrap();
                    total += t.elapsed();
                }
                total
            })
        });
    }
    group.finish();
}

/// Times `iters` window steps of a replay of `steps` (window of 10): the window is filled first
/// so that every timed step marginalises, and restarted at the end of the recording.
fn replay<S>(
    iters: u64,
    steps: &[RecordedStep],
    fresh: impl Fn() -> S,
    update: impl Fn(&mut S, &RecordedStep),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut sm = fresh();
    let mut s = 0;
    for _ in 0..iters {
        if s == steps.len() {
            sm = fresh();
            s = 0;
        }
        while s < 10 {
            update(&mut sm, &steps[s]);
            s += 1;
        }
        let t = Instant::now();
        update(&mut sm, &steps[s]);
        total += t.elapsed();
        s += 1;
    }
    total
}

fn window_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("window_step");
    for (name, k) in [("multirobot_N3_K200", 200), ("multirobot_N10_K200", 200)] {
        let Some((g, v)) = load(name) else { continue };
        bench_window(&mut group, name, &split_by_step(&g, &v, k));
    }
    group.finish();
}

/// The same replay through the incremental smoother (default settings: iSAM2's relinearisation
/// policy).
fn incremental_window_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("incremental_window_step");
    for (name, k) in [("multirobot_N3_K200", 200), ("multirobot_N10_K200", 200)] {
        let Some((g, v)) = load(name) else { continue };
        let steps = split_by_step(&g, &v, k);
        let fresh = || IncrementalSmoother::new(IncrementalSettings::default(), 10).unwrap();
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                replay(iters, &steps, fresh, |sm, st| {
                    sm.update(st.predicted_values(sm.values()), st.factors())
                        .unwrap();
                })
            })
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    container,
    gn_iteration,
    lm_solve,
    window_step,
    incremental_window_step
);
criterion_main!(benches);

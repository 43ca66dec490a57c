//! JPDA against brute-force enumeration, the probability laws, invariances, gating, PDA, GNN
//! against brute force, Murty's convergence, and bad input.

use fg_assoc::assignment::{murty, FORBIDDEN};
use fg_assoc::gating::Hypotheses;
use fg_assoc::{build_associator, jpda, Association, JpdaSettings, Scan};
use fg_core::random::normal;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;

/// A random scan with overlapping gates: targets near each other, detections near targets or
/// anywhere (clutter).
fn random_scan(seed: u64, max_t: usize, max_d: usize) -> serde_json::Value {
    let mut rng = StdRng::seed_from_u64(seed);
    let d = rng.random_range(1..=3usize);
    let nt = rng.random_range(1..=max_t);
    let nd = rng.random_range(0..=max_d);
    let targets: Vec<serde_json::Value> = (0..nt)
        .map(|i| {
            let zhat: Vec<f64> = (0..d).map(|_| 2.0 * normal(&mut rng)).collect();
            let a: Vec<Vec<f64>> = (0..d)
                .map(|_| (0..d).map(|_| 0.5 * normal(&mut rng)).collect())
                .collect();
            let s: Vec<Vec<f64>> = (0..d)
                .map(|r| {
                    (0..d)
                        .map(|c| {
                            (0..d).map(|k| a[r][k] * a[c][k]).sum::<f64>()
                                + if r == c { 0.3 } else { 0.0 }
                        })
                        .collect()
                })
                .collect();
            json!({"id": i as u64 + 10, "zhat": zhat, "S": s})
        })
        .collect();
    let detections: Vec<Vec<f64>> = (0..nd)
        .map(|_| {
            let t = rng.random_range(0..nt);
            let base: Vec<f64> = targets[t]["zhat"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            if rng.random::<f64>() < 0.7 {
                base.iter().map(|x| x + normal(&mut rng)).collect()
            } else {
                (0..d).map(|_| 4.0 * normal(&mut rng)).collect()
            }
        })
        .collect();
    let lambda = 10f64.powf(rng.random_range(-6.0..0.0));
    json!({"d": d, "targets": targets, "detections": detections, "p_d": rng.random_range(0.5..0.99), "p_g": rng.random_range(0.9..0.999), "clutter_density": lambda})
}

/// β by enumerating every feasible joint event, in log space.
fn brute_force(h: &Hypotheses) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (nt, nd) = (h.n_targets, h.n_detections);
    let mut events: Vec<(Vec<Option<usize>>, f64)> = Vec::new();
    fn rec(
        h: &Hypotheses,
        t: usize,
        used: &mut Vec<bool>,
        cur: &mut Vec<Option<usize>>,
        lw: f64,
        out: &mut Vec<(Vec<Option<usize>>, f64)>,
    ) {
        if t == h.n_targets {
            out.push((cur.clone(), lw));
            return;
        }
        cur.push(None);
        rec(h, t + 1, used, cur, lw + h.log_miss, out);
        cur.pop();
        for j in 0..h.n_detections {
            if let Some(s) = h.log_score[j][t] {
                if !used[j] {
                    used[j] = true;
                    cur.push(Some(j));
                    rec(h, t + 1, used, cur, lw + s, out);
                    cur.pop();
                    used[j] = false;
                }
            }
        }
    }
    rec(
        h,
        0,
        &mut vec![false; nd],
        &mut Vec::new(),
        0.0,
        &mut events,
    );
    let mx = events.iter().map(|e| e.1).fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = events.iter().map(|e| (e.1 - mx).exp()).sum();
    let (mut beta, mut beta0) = (vec![vec![0.0; nt]; nd], vec![0.0; nt]);
    for (ev, lw) in &events {
        let p = (lw - mx).exp() / z;
        for (t, a) in ev.iter().enumerate() {
            match a {
                Some(j) => beta[*j][t] += p,
                None => beta0[t] += p,
            }
        }
    }
    (beta, beta0)
}

/// The association of the scan `v` (its JSON) by `method` with its default settings.
fn assoc(method: &str, v: &serde_json::Value) -> Association {
    associate(method, &Scan::from_json(v).unwrap())
}

/// The association of `scan` by `method` with its default settings.
fn associate(method: &str, scan: &Scan) -> Association {
    build_associator(method, &json!({}))
        .unwrap()
        .associate(scan)
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn exact_jpda_equals_brute_force(seed in any::<u64>()) {
        let v = random_scan(seed, 5, 7);
        let scan = Scan::from_json(&v).unwrap();
        let h = Hypotheses::new(&scan);
        let a = jpda::jpda(&h, &JpdaSettings::default()).unwrap();
        let (b, b0) = brute_force(&h);
        for t in 0..h.n_targets {
            prop_assert!((a.beta0[t] - b0[t]).abs() < 1e-12, "beta0[{t}] {} vs {}", a.beta0[t], b0[t]);
            for (j, row) in b.iter().enumerate() {
                prop_assert!((a.beta[j][t] - row[t]).abs() < 1e-12, "beta[{j}][{t}] {} vs {}", a.beta[j][t], row[t]);
            }
        }
    }

    #[test]
    fn probabilities_sum_and_gates_hold(seed in any::<u64>()) {
        let v = random_scan(seed, 6, 10);
        let scan = Scan::from_json(&v).unwrap();
        let h = Hypotheses::new(&scan);
        for method in ["jpda", "pda"] {
            let a = assoc(method, &v);
            for t in 0..h.n_targets {
                let s: f64 = (0..h.n_detections).map(|j| a.beta[j][t]).sum::<f64>() + a.beta0[t];
                prop_assert!((s - 1.0).abs() < 1e-12, "{method}: target {t} sums to {s}");
                for j in 0..h.n_detections {
                    if !h.gated(j, t) {
                        prop_assert_eq!(a.beta[j][t], 0.0);
                    }
                }
            }
            if method == "jpda" {
                for j in 0..h.n_detections {
                    prop_assert!(a.beta[j].iter().sum::<f64>() <= 1.0 + 1e-12);
                }
            }
        }
    }

    #[test]
    fn permuting_detections_and_targets_permutes_beta(seed in any::<u64>()) {
        let v = random_scan(seed, 5, 7);
        let nt = v["targets"].as_array().unwrap().len();
        let nd = v["detections"].as_array().unwrap().len();
        let pt: Vec<usize> = (0..nt).rev().collect();
        let pd: Vec<usize> = (0..nd).map(|j| (j * 3 + 1) % nd.max(1)).collect();
        let pd: Vec<usize> = if nd > 0 && { let mut s = pd.clone(); s.sort(); s.dedup(); s.len() == nd } { pd } else { (0..nd).rev().collect() };
        let mut w = v.clone();
        w["targets"] = json!(pt.iter().map(|&t| v["targets"][t].clone()).collect::<Vec<_>>());
        w["detections"] = json!(pd.iter().map(|&j| v["detections"][j].clone()).collect::<Vec<_>>());
        let (a, b) = (assoc("jpda", &v), assoc("jpda", &w));
        for (ti, &t) in pt.iter().enumerate() {
            prop_assert!((a.beta0[t] - b.beta0[ti]).abs() < 1e-12);
            for (ji, &j) in pd.iter().enumerate() {
                prop_assert!((a.beta[j][t] - b.beta[ji][ti]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn gnn_cost_equals_brute_force(seed in any::<u64>()) {
        let v = random_scan(seed, 4, 6);
        let scan = Scan::from_json(&v).unwrap();
        let h = Hypotheses::new(&scan);
        let a = assoc("gnn", &v);
        // Brute force: the cheapest feasible joint event.
        let mut best = f64::INFINITY;
        fn rec(h: &Hypotheses, t: usize, used: &mut Vec<bool>, c: f64, best: &mut f64) {
            if t == h.n_targets { *best = best.min(c); return; }
            rec(h, t + 1, used, c - h.log_miss, best);
            for j in 0..h.n_detections {
                if let Some(s) = h.log_score[j][t] {
                    if !used[j] { used[j] = true; rec(h, t + 1, used, c - s, best); used[j] = false; }
                }
            }
        }
        rec(&h, 0, &mut vec![false; h.n_detections], 0.0, &mut best);
        let cost = a.cost.unwrap();
        prop_assert!((cost - best).abs() < 1e-9 * best.abs().max(1.0), "{cost} vs {best}");
        // The assignment attains it.
        let asg = a.assignment.unwrap();
        let c: f64 = asg.iter().enumerate().map(|(t, j)| match j { Some(j) => -h.log_score[*j][t].unwrap(), None => -h.log_miss }).sum();
        prop_assert!((c - cost).abs() < 1e-9 * cost.abs().max(1.0));
    }
}

#[test]
fn jpda_with_one_target_is_pda() {
    for seed in 0..200 {
        let mut v = random_scan(seed, 1, 8);
        v["targets"] = json!([v["targets"][0].clone()]);
        let (a, b) = (assoc("jpda", &v), assoc("pda", &v));
        for j in 0..a.beta.len() {
            assert!((a.beta[j][0] - b.beta[j][0]).abs() < 1e-12);
        }
        assert!((a.beta0[0] - b.beta0[0]).abs() < 1e-12);
    }
}

#[test]
fn murty_converges_to_exact_jpda() {
    for seed in 0..40 {
        let v = random_scan(seed + 1000, 4, 5);
        let scan = Scan::from_json(&v).unwrap();
        let h = Hypotheses::new(&scan);
        let exact = jpda::jpda(&h, &JpdaSettings::default()).unwrap();
        let mut prev_err = f64::INFINITY;
        for k in [1usize, 4, 16, 64, 100_000] {
            let approx = jpda::jpda(
                &h,
                &JpdaSettings {
                    max_exact_targets: 0,
                    k_best: k,
                },
            )
            .unwrap();
            let err = (0..h.n_targets)
                .map(|t| {
                    (approx.beta0[t] - exact.beta0[t]).abs().max(
                        (0..h.n_detections)
                            .map(|j| (approx.beta[j][t] - exact.beta[j][t]).abs())
                            .fold(0.0, f64::max),
                    )
                })
                .fold(0.0, f64::max);
            assert!(
                err <= prev_err + 1e-12,
                "seed {seed}: error grew from {prev_err} to {err} at k = {k}"
            );
            prev_err = err;
            if k == 100_000 {
                assert!(
                    err < 1e-12,
                    "seed {seed}: all events should give the exact answer, error {err}"
                );
                assert!(approx.covered_mass.is_none_or(|m| m > 0.0 && m <= 1.0));
            }
        }
    }
    // Murty's assignments come in non-decreasing cost order.
    let cost = vec![4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
    let sols = murty(&cost, 3, 3, 6);
    assert_eq!(sols.len(), 6);
    assert!(sols.windows(2).all(|w| w[0].1 <= w[1].1 + 1e-12));
    assert_eq!(sols[0].1, 5.0);
}

#[test]
fn tiny_clutter_density_and_distant_detections_do_not_underflow() {
    let v = json!({"d": 2, "targets": [{"id": 1, "zhat": [0.0, 0.0], "S": [[1.0, 0.0], [0.0, 1.0]]}, {"id": 2, "zhat": [0.5, 0.0], "S": [[1.0, 0.0], [0.0, 1.0]]}],
        "detections": [[0.1, 0.0], [0.4, 0.1], [3.0, 3.0]], "p_d": 0.9, "p_g": 0.999999, "clutter_density": 1e-300});
    let a = assoc("jpda", &v);
    assert!(a
        .beta
        .iter()
        .flatten()
        .chain(&a.beta0)
        .all(|x| x.is_finite()));
    let s: f64 = a.beta.iter().map(|r| r[0]).sum::<f64>() + a.beta0[0];
    assert!((s - 1.0).abs() < 1e-12);
    // With λ that small, clutter is implausible: both near detections are taken.
    assert!(a.beta0[0] < 1e-100 && a.beta0[1] < 1e-100);
}

#[test]
fn none_and_oracle() {
    let v = json!({"d": 1, "targets": [{"id": "a", "zhat": [0.0], "S": [[1.0]]}, {"id": "b", "zhat": [1.0], "S": [[1.0]]}],
        "detections": [[0.2], [0.8], [30.0]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1, "truth": ["a", null, null]});
    let n = assoc("none", &v);
    assert_eq!(n.beta, vec![vec![1.0, 1.0], vec![1.0, 1.0], vec![0.0, 0.0]]);
    let o = assoc("oracle", &v);
    assert_eq!(o.beta, vec![vec![1.0, 0.0], vec![0.0, 0.0], vec![0.0, 0.0]]);
    assert_eq!(o.beta0, vec![0.0, 1.0]);
    let m = fg_assoc::metrics::identity_metrics(
        &n,
        Scan::from_json(&v).unwrap().truth.as_deref().unwrap(),
    );
    assert_eq!(
        (m.correct, m.clutter_accepted, m.clutter_rejected),
        (1, 1, 1)
    );
}

#[test]
fn bad_input_names_the_field() {
    let good = json!({"d": 2, "targets": [{"id": 1, "zhat": [0.0, 0.0], "S": [[1.0, 0.0], [0.0, 1.0]]}], "detections": [[0.0, 0.0]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1});
    let check = |patch: &dyn Fn(&mut serde_json::Value), want: &str| {
        let mut v = good.clone();
        patch(&mut v);
        let e = Scan::from_json(&v).unwrap_err().to_string();
        assert!(e.contains(want), "{e} lacks {want}");
    };
    check(
        &|v| v["targets"][0]["S"] = json!([[1.0, 2.0], [2.0, 1.0]]),
        "targets[0].S: is not positive definite",
    );
    check(
        &|v| v["targets"][0]["S"] = json!([[1.0, 0.5], [0.0, 1.0]]),
        "targets[0].S: is not symmetric",
    );
    check(
        &|v| v["detections"] = json!([[0.0]]),
        "detections[0]: has 1 entries, d is 2",
    );
    check(&|v| v["p_d"] = json!(1.5), "p_d: must be in (0, 1]");
    check(
        &|v| {
            let t = v["targets"][0].clone();
            v["targets"].as_array_mut().unwrap().push(t);
        },
        "targets[1].id: 1 is also the id of targets[0]",
    );
    let direction = |v: &mut serde_json::Value| {
        v["d"] = json!(3);
        v["space"] = json!("direction");
        v["targets"][0]["zhat"] = json!([1.0, 0.0, 0.0]);
        v["targets"][0]["S"] = json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        v["detections"] = json!([[0.0, 1.0, 0.0]]);
    };
    let mut v = good.clone();
    direction(&mut v);
    assert!(Scan::from_json(&v).is_ok());
    check(
        &|v| {
            direction(v);
            v["detections"] = json!([[0.0, 0.0, 0.0]]);
        },
        "detections[0]: a direction must be a unit vector, its norm is 0",
    );
    check(&|v| v["p_g"] = json!(0.0), "p_g");
    check(
        &|v| {
            v.as_object_mut().unwrap().remove("clutter_density");
        },
        "missing field `clutter_density`",
    );
    check(
        &|v| v["targets"][0]["zhat"] = json!([0.0, "x"]),
        "targets[0].zhat[1]",
    );
    let e = build_associator("jpdaa", &json!({}))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("unknown associator `jpdaa`") && e.contains("gnn"),
        "{e}"
    );
}

#[test]
fn chi_square_gates() {
    // Known quantiles: 9.21 (d = 2, 0.99), 6.635 (d = 1, 0.99), 11.345 (d = 3, 0.99).
    for (p, k, want) in [
        (0.99, 2.0, 9.2103),
        (0.99, 1.0, 6.6349),
        (0.99, 3.0, 11.3449),
        (0.95, 2.0, 5.9915),
    ] {
        let g = fg_assoc::gating::chi2_quantile(p, k);
        assert!((g - want).abs() < 1e-3, "{p} {k}: {g}");
    }
    assert!((fg_assoc::gating::chi2_quantile(0.99, 2.0) - (-2.0 * 0.01f64.ln())).abs() < 1e-9);
}

#[test]
fn bearings_wrap_and_directions_use_the_tangent_plane() {
    // A target at +179° and a detection at −179°: 2° apart, not 358°.
    let d = |a: f64| a.to_radians();
    let v = json!({"d": 1, "space": "bearing", "targets": [{"id": 0, "zhat": [d(179.0)], "S": [[d(3.0).powi(2)]]}],
        "detections": [[d(-179.0)]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1});
    let h = Hypotheses::new(&Scan::from_json(&v).unwrap());
    assert!(
        (h.mahalanobis2[0][0] - (2.0f64 / 3.0).powi(2)).abs() < 1e-9,
        "{}",
        h.mahalanobis2[0][0]
    );
    // Unit directions: S is rank 2 on the tangent plane (a 3x3 S with no normal component).
    let u = [0.0, 0.0, 1.0];
    let z = [0.02f64.sin(), 0.0, 0.02f64.cos()];
    let v = json!({"d": 3, "space": "direction", "targets": [{"id": 0, "zhat": u, "S": [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 0.0]]}],
        "detections": [z], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1});
    let scan = Scan::from_json(&v).unwrap();
    let h = Hypotheses::new(&scan);
    assert!(
        (h.mahalanobis2[0][0] - (0.02f64.sin()).powi(2) / 1e-4).abs() < 1e-6,
        "{}",
        h.mahalanobis2[0][0]
    );
    // Two degrees of freedom for the gate.
    assert!((scan.gate - fg_assoc::gating::chi2_quantile(0.99, 2.0)).abs() < 1e-9);
}

#[test]
fn weight_rules() {
    use fg_assoc::weights::{factor_weights, WeightRule};
    let v = json!({"d": 1, "space": "bearing", "targets": [{"id": 0, "zhat": [3.1], "S": [[0.01]]}],
        "detections": [[3.12], [-3.12], [1.0]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.05});
    let scan = Scan::from_json(&v).unwrap();
    let a = associate("jpda", &scan);
    let per = factor_weights(&scan, &a, WeightRule::PerDetection, 1e-9);
    assert_eq!(
        per.len(),
        2,
        "two validated detections, the third is outside the gate"
    );
    for w in &per {
        assert!((w.weight - a.beta[w.detections[0].0][0]).abs() < 1e-15);
    }
    let comb = factor_weights(&scan, &a, WeightRule::Combined, 1e-9);
    assert_eq!(comb.len(), 1);
    assert!((comb[0].weight - (1.0 - a.beta0[0])).abs() < 1e-12);
    // The circular mean of 3.12 and −3.12 (equal weights) is π, not 0.
    assert!(
        (comb[0].z[0].abs() - std::f64::consts::PI).abs() < 0.05,
        "{}",
        comb[0].z[0]
    );
    // Directions: the combined measurement is a unit vector.
    let v = json!({"d": 3, "space": "direction", "targets": [{"id": 0, "zhat": [1.0, 0.0, 0.0], "S": [[0.0, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]}],
        "detections": [[0.995, 0.0998, 0.0], [0.995, -0.0998, 0.0]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.05});
    let scan = Scan::from_json(&v).unwrap();
    let a = associate("jpda", &scan);
    let comb = factor_weights(&scan, &a, WeightRule::Combined, 1e-9);
    assert!((comb[0].z.norm() - 1.0).abs() < 1e-12);
}

#[test]
fn clustering_splits_independent_targets_without_changing_beta() {
    // Two far-apart groups: two clusters; the answer equals each group's own JPDA.
    let v = json!({"d": 1, "targets": [{"id": 0, "zhat": [0.0], "S": [[1.0]]}, {"id": 1, "zhat": [0.5], "S": [[1.0]]}, {"id": 2, "zhat": [100.0], "S": [[1.0]]}],
        "detections": [[0.2], [0.4], [100.3]], "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.05});
    let scan = Scan::from_json(&v).unwrap();
    let a = associate("jpda", &scan);
    assert_eq!(a.clusters, 2);
    let (b, b0) = brute_force(&Hypotheses::new(&scan));
    for t in 0..3 {
        assert!((a.beta0[t] - b0[t]).abs() < 1e-12);
        for (j, row) in b.iter().enumerate() {
            assert!((a.beta[j][t] - row[t]).abs() < 1e-12);
        }
    }
}

#[test]
fn range_bearing_wraps_the_bearing_only() {
    // Range 3 m from the prediction: far outside the gate, though 3 wraps to near -3.28 rad.
    // Bearing 2π + 0.01 rad from the prediction: wraps to 0.01 rad, inside.
    let v = json!({"d": 2, "space": "range_bearing",
        "targets": [{"zhat": [2.0, 3.1], "S": [[0.01, 0.0], [0.0, 0.01]]}],
        "detections": [[5.0 + 2.0 * std::f64::consts::PI, 3.1], [2.05, 3.11 - 2.0 * std::f64::consts::PI]],
        "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1});
    let scan = Scan::from_json(&v).unwrap();
    let h = Hypotheses::new(&scan);
    assert!(!h.gated(0, 0));
    assert!(h.gated(1, 0));
    let bad = json!({"d": 1, "space": "range_bearing", "targets": [], "detections": [[1.0]],
        "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.1});
    assert!(Scan::from_json(&bad)
        .unwrap_err()
        .to_string()
        .starts_with("space"));
    // The combined mean: arithmetic in range, circular in bearing.
    let v = json!({"d": 2, "space": "range_bearing",
        "targets": [{"zhat": [2.0, 3.1], "S": [[1.0, 0.0], [0.0, 1.0]]}],
        "detections": [[1.0, 3.0], [3.0, -3.0]],
        "p_d": 0.9, "p_g": 0.999, "clutter_density": 0.1});
    let scan = Scan::from_json(&v).unwrap();
    let a = assoc("jpda", &v);
    let w =
        fg_assoc::weights::factor_weights(&scan, &a, fg_assoc::weights::WeightRule::Combined, 0.0);
    assert_eq!(w.len(), 1);
    let (b0, b1) = (a.beta[0][0], a.beta[1][0]);
    assert!((w[0].z[0] - (b0 * 1.0 + b1 * 3.0) / (b0 + b1)).abs() < 1e-12);
    assert!(
        w[0].z[1].abs() > 3.0,
        "the bearing mean is near ±π, not 0: {}",
        w[0].z[1]
    );
}

/// Every assignment of rows to distinct allowed columns, by brute force: their costs.
fn all_assignment_costs(cost: &[f64], n: usize, m: usize) -> Vec<f64> {
    fn rec(
        cost: &[f64],
        n: usize,
        m: usize,
        i: usize,
        used: &mut [bool],
        c: f64,
        out: &mut Vec<f64>,
    ) {
        if i == n {
            out.push(c);
            return;
        }
        for j in 0..m {
            if !used[j] && cost[i * m + j] < FORBIDDEN * 0.5 {
                used[j] = true;
                rec(cost, n, m, i + 1, used, c + cost[i * m + j], out);
                used[j] = false;
            }
        }
    }
    let mut out = Vec::new();
    rec(cost, n, m, 0, &mut vec![false; m], 0.0, &mut out);
    out.sort_by(f64::total_cmp);
    out
}

#[test]
fn murty_lists_every_assignment_once_in_cost_order() {
    for seed in 0..300u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let n = rng.random_range(1..=4);
        let m = rng.random_range(n..=6);
        let cost: Vec<f64> = (0..n * m)
            .map(|_| match rng.random_bool(0.25) {
                true => FORBIDDEN,
                false => rng.random_range(-3.0..3.0),
            })
            .collect();
        let want = all_assignment_costs(&cost, n, m);
        let got = murty(&cost, n, m, usize::MAX);
        assert_eq!(got.len(), want.len(), "seed {seed}: {n}×{m}");
        for ((a, c), w) in got.iter().zip(&want) {
            assert!((c - w).abs() < 1e-9, "seed {seed}: {c} vs {w}");
            let direct: f64 = a.iter().enumerate().map(|(i, &j)| cost[i * m + j]).sum();
            assert!(
                (direct - c).abs() < 1e-9,
                "seed {seed}: cost of the assignment"
            );
        }
        // A prefix for smaller k.
        let k = want.len().div_ceil(2);
        assert_eq!(murty(&cost, n, m, k).len(), k.min(want.len()));
    }
}

#[test]
fn jpda_settings_beyond_their_cost_bounds_are_refused() {
    for (settings, want) in [
        (json!({"k_best": 0}), "k_best: must be 1 to 10000"),
        (json!({"k_best": 1_000_000}), "k_best: must be 1 to 10000"),
        (
            json!({"max_exact_targets": 30}),
            "max_exact_targets: must be at most 20",
        ),
    ] {
        let e = build_associator("jpda", &settings)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(want), "{e} lacks {want}");
    }
    assert!(build_associator("jpda", &json!({"k_best": 10_000, "max_exact_targets": 20})).is_ok());
}

#[test]
fn a_cluster_too_large_for_the_exact_sum_is_approximated() {
    // 20 targets may be summed exactly, but not with 400 detections ((400 + 1) 2^20 states):
    // the k-best approximation takes it and says so.
    let a = build_associator("jpda", &json!({"max_exact_targets": 20, "k_best": 5})).unwrap();
    let targets: Vec<_> = (0..20)
        .map(|i| json!({"id": i, "zhat": [0.5 * i as f64], "S": [[1.0]]}))
        .collect();
    let detections: Vec<_> = (0..400).map(|j| json!([0.025 * j as f64])).collect();
    let v = json!({"d": 1, "targets": targets, "detections": detections, "p_d": 0.9, "p_g": 0.999, "clutter_density": 0.05});
    let r = a.associate(&Scan::from_json(&v).unwrap()).unwrap();
    assert!(r.covered_mass.is_some_and(|m| m < 1.0));
}

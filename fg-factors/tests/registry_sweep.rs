//! Every registered factor kind, built from its default configuration with random
//! measurements, against central differences on 256 random inputs; the product chart too;
//! the `d → 0` guard; JSON round trips inside a graph.

use fg_core::jacobian_check::{check_jacobians, check_plugin_case, CheckOptions};
use fg_core::registry::{check_unique, factor_plugin, factor_plugins, FactorPlugin};
use fg_core::{factor, strategies, FactorGraph, Key, Measured, Pose2, Pose3, Reading, Values};
use fg_factors::SHIPPED_KINDS;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

fn shipped() -> Vec<&'static FactorPlugin> {
    fg_factors::link();
    factor_plugins()
        .into_iter()
        .filter(|p| SHIPPED_KINDS.contains(&p.name))
        .collect()
}

#[test]
fn every_shipped_kind_is_registered_once() {
    fg_factors::link();
    for k in SHIPPED_KINDS {
        assert!(
            factor_plugin(k).is_ok(),
            "shipped kind {k} is missing from the registry"
        );
    }
    check_unique::<FactorPlugin>().unwrap();
    let e = factor_plugin("no_such_factor").unwrap_err().to_string();
    assert!(
        e.contains("unknown factor `no_such_factor`") && e.contains("between_pose3"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn jacobians_of_every_kind(seed in strategies::seed()) {
        for p in shipped() {
            let rep = check_plugin_case(p, seed, &CheckOptions::default()).unwrap();
            prop_assert!(rep.passed(), "{} seed {seed}:\n{rep}", p.name);
        }
    }

    #[test]
    fn jacobians_in_the_product_chart(seed in strategies::seed()) {
        for name in ["between_pose3", "between_pose2", "prior_pose3", "prior_pose2"] {
            let p = factor_plugin(name).unwrap();
            let mut rng = StdRng::seed_from_u64(seed);
            let s = (p.sample)(&mut rng);
            let f = (p.build)(&serde_json::json!({"chart": "product"}), &s.measurement).unwrap();
            let rep = check_jacobians(f.as_ref(), &s.values, &CheckOptions::default()).unwrap();
            prop_assert!(rep.passed(), "{name} (product) seed {seed}:\n{rep}");
        }
    }

    #[test]
    fn product_chart_between_is_the_papers_residual(xi in strategies::pose3(), xj in strategies::pose3(), z in strategies::pose3()) {
        // r = [Log(R_z^T R_i^T R_j); R_z^T (R_i^T (p_j − p_i) − t_z)] (eq. 12 with eqs. 13-20).
        let p = factor_plugin("between_pose3").unwrap();
        let m = serde_json::json!({"keys": ["x0:0", "x0:1"], "z": serde_json::to_value(z).unwrap()});
        let f = (p.build)(&serde_json::json!({"chart": "so3xr3"}), &m).unwrap();
        let mut v = Values::new();
        v.set(Key::pose(0, 0), xi);
        v.set(Key::pose(0, 1), xj);
        let mut r = [0.0; 6];
        f.evaluate(&v, &mut r, None).unwrap();
        let rot = z.rot.inverse().compose(&xi.rot.inverse()).compose(&xj.rot).log();
        let t = z.rot.unrotate(&(xi.rot.unrotate(&(xj.t - xi.t)) - z.t));
        for i in 0..3 {
            prop_assert!((r[i] - rot[i]).abs() < 1e-9);
            prop_assert!((r[3 + i] - t[i]).abs() < 1e-9 * (1.0 + t.norm()));
        }
    }
}

#[test]
fn graph_json_round_trip_keeps_every_kind_and_the_cost() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut g = FactorGraph::new();
    let mut values = Values::new();
    for p in shipped() {
        for _ in 0..3 {
            let s = (p.sample)(&mut rng);
            // Each sample uses its own keys namespace: re-key to avoid clashes of types.
            let f = p.build_default(&s.measurement).unwrap();
            let mut local = FactorGraph::new();
            local.add(f).unwrap();
            let (lg, lv) = FactorGraph::from_json(&local.to_json(&s.values).unwrap()).unwrap();
            assert_eq!(
                lg.error(&lv).unwrap().to_bits(),
                local.error(&s.values).unwrap().to_bits(),
                "{}",
                p.name
            );
        }
        // One of each kind in one graph, on distinct keys.
        let s = (p.sample)(&mut rng);
        let mut m = s.measurement.clone();
        let offset = g.len() as u64 * 10;
        let mut sv = Values::new();
        let remap = |k: Key| Key::new('y', 0, k.raw() % 1000 + offset).unwrap();
        let keys: Vec<Key> = s.values.keys().collect();
        for (k, val) in s.values.iter() {
            sv.set_value(remap(k), val.clone());
        }
        let rekey = |v: &serde_json::Value| {
            let k: Key = serde_json::from_value(v.clone()).unwrap();
            assert!(keys.contains(&k));
            serde_json::to_value(remap(k)).unwrap()
        };
        if let Some(ks) = m.get_mut("keys").and_then(|k| k.as_array_mut()) {
            for k in ks.iter_mut() {
                *k = rekey(k);
            }
        }
        if let Some(k) = m.get_mut("key") {
            *k = rekey(k);
        }
        g.add(p.build_default(&m).unwrap()).unwrap();
        for (k, val) in sv.iter() {
            values.set_value(k, val.clone());
        }
    }
    let json = g.to_json(&values).unwrap();
    let (g2, v2) = FactorGraph::from_json(&json).unwrap();
    assert_eq!(g2.len(), SHIPPED_KINDS.len());
    assert_eq!(
        g2.error(&v2).unwrap().to_bits(),
        g.error(&values).unwrap().to_bits()
    );
    let mut kinds: Vec<&str> = g2.iter().map(|(_, f)| f.kind()).collect();
    kinds.sort();
    let mut want = SHIPPED_KINDS.to_vec();
    want.sort();
    assert_eq!(kinds, want);
    // The serialised kind tag is the registry name.
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(doc["format"], "fg-graph");
    assert_eq!(doc["version"], 1);
    for f in doc["factors"].as_array().unwrap() {
        assert!(SHIPPED_KINDS.contains(&f["kind"].as_str().unwrap()));
    }
}

#[test]
fn wrong_version_is_refused() {
    let e = FactorGraph::from_json(
        r#"{"format": "fg-graph", "version": 99, "factors": [], "values": []}"#,
    )
    .unwrap_err();
    assert!(e.to_string().contains("version 99"), "{e}");
}

#[test]
fn range_and_direction_are_finite_at_zero_distance() {
    let same = Pose3::identity();
    let mut v = Values::new();
    v.set(Key::pose(0, 0), same);
    v.set(Key::pose(1, 0), same);
    let keys = serde_json::json!(["x0:0", "x1:0"]);
    let cases = [
        (
            "range_pose3",
            serde_json::json!({"keys": keys, "range": 2.0}),
        ),
        (
            "direction_world",
            serde_json::json!({"keys": keys, "z": [1.0, 0.0, 0.0]}),
        ),
        (
            "direction_body",
            serde_json::json!({"keys": keys, "z": [0.0, 1.0, 0.0]}),
        ),
    ];
    for (kind, m) in cases {
        let f = (factor_plugin(kind).unwrap().build)(&serde_json::json!({}), &m).unwrap();
        let (mut r, mut j) = (vec![0.0; f.dim()], vec![0.0; f.dim() * 12]);
        factor::linearize(f.as_ref(), &v, &mut r, &mut j).unwrap();
        assert!(r.iter().chain(&j).all(|x| x.is_finite()), "{kind}");
        assert!(
            j.iter().all(|&x| x == 0.0),
            "{kind}: the guard gives a zero Jacobian"
        );
        assert!(r.iter().any(|&x| x != 0.0), "{kind}: the residual stays −z");
    }
    let mut v2 = Values::new();
    v2.set(Key::pose(0, 0), Pose2::identity());
    v2.set(Key::pose(1, 0), Pose2::new(1e-12, 0.0, 0.3));
    for (kind, m) in [
        (
            "range_pose2",
            serde_json::json!({"keys": keys, "range": 1.0}),
        ),
        (
            "range_bearing_pose2",
            serde_json::json!({"keys": keys, "range": 1.0, "bearing": 0.2}),
        ),
        (
            "bearing_pose2",
            serde_json::json!({"keys": keys, "bearing": 0.2}),
        ),
    ] {
        let f = (factor_plugin(kind).unwrap().build)(&serde_json::json!({}), &m).unwrap();
        let (mut r, mut j) = (vec![0.0; f.dim()], vec![0.0; f.dim() * 6]);
        factor::linearize(f.as_ref(), &v2, &mut r, &mut j).unwrap();
        assert!(r.iter().chain(&j).all(|x| x.is_finite()), "{kind}");
    }
}

#[test]
fn association_weight_scales_the_cost_of_every_kind() {
    let mut rng = StdRng::seed_from_u64(3);
    for kind in ["direction_world", "between_pose3", "range_pose2"] {
        let p = factor_plugin(kind).unwrap();
        let s = (p.sample)(&mut rng);
        let with = |w: f64| {
            let mut m = s.measurement.clone();
            m["weight"] = w.into();
            p.build_default(&m)
        };
        let full = factor::error(with(1.0).unwrap().as_ref(), &s.values).unwrap();
        let quarter = factor::error(with(0.25).unwrap().as_ref(), &s.values).unwrap();
        assert!(
            (quarter - 0.25 * full).abs() < 1e-12 * full.max(1.0),
            "{kind}"
        );
        let e = with(1.5).unwrap_err().to_string();
        assert!(
            e.contains("measurement.weight") && e.contains("[0, 1]"),
            "{kind}: {e}"
        );
    }
}

/// A sampled measurement document as a reading: numbers, number lists and poses by field.
fn reading_fields(
    m: &serde_json::Map<String, serde_json::Value>,
) -> Vec<(&'static str, Measured<'static>)> {
    m.iter()
        .filter(|(k, _)| !["key", "keys", "noise", "weight"].contains(&k.as_str()))
        .map(|(k, v)| {
            let name: &'static str = Box::leak(k.clone().into_boxed_str());
            let x = if let Some(x) = v.as_f64() {
                Measured::Scalar(x)
            } else if let Ok(p) = serde_json::from_value::<Pose2>(v.clone()) {
                Measured::Pose2(p)
            } else if let Ok(p) = serde_json::from_value::<Pose3>(v.clone()) {
                Measured::Pose3(p)
            } else {
                let xs: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
                Measured::Vector(Box::leak(xs.into_boxed_slice()))
            };
            (name, x)
        })
        .collect()
}

#[test]
fn a_configured_builder_makes_the_factor_the_document_makes() {
    let mut rng = StdRng::seed_from_u64(11);
    let mut built = 0;
    // `linearized_prior`'s measurement (a blanket of keys and a dense system) is no reading.
    for p in shipped()
        .into_iter()
        .filter(|p| p.name != "linearized_prior")
    {
        let config = (p.default_config)();
        let builder = (p.configure)(&config).unwrap();
        assert_eq!(builder.kind(), p.name);
        for _ in 0..8 {
            let s = (p.sample)(&mut rng);
            let m = s.measurement.as_object().unwrap();
            let keys: Vec<Key> = match (m.get("key"), m.get("keys")) {
                (Some(k), _) => vec![serde_json::from_value(k.clone()).unwrap()],
                (_, Some(ks)) => serde_json::from_value(ks.clone()).unwrap(),
                _ => panic!("{}: sample without keys", p.name),
            };
            let fields = reading_fields(m);
            let r = Reading {
                keys: &keys,
                fields: &fields,
                noise: None,
                weight: 0.5,
            };
            let a = builder.build(&r).unwrap();
            let mut doc = s.measurement.clone();
            doc["weight"] = 0.5.into();
            let b = (p.build)(&config, &doc).unwrap();
            assert_eq!(
                serde_json::to_value(a.as_ref()).unwrap(),
                serde_json::to_value(b.as_ref()).unwrap(),
                "{}",
                p.name
            );
            built += 1;
        }
    }
    assert!(built >= 8 * 15, "{built}");
}

#[test]
fn a_bad_reading_names_the_field() {
    let b = fg_core::registry::configure_factor("range_pose2", &serde_json::json!({})).unwrap();
    let keys = [Key::pose(0, 0), Key::pose(1, 0)];
    let build = |keys: &[Key], fields: &[(&'static str, Measured<'_>)]| {
        let r = Reading {
            keys,
            fields,
            noise: None,
            weight: 1.0,
        };
        b.build(&r).unwrap_err().to_string()
    };
    let e = build(&keys, &[("range", Measured::Vector(&[1.0]))]);
    assert!(e.starts_with("measurement.range:"), "{e}");
    let e = build(
        &keys,
        &[
            ("range", Measured::Scalar(1.0)),
            ("bearing", Measured::Scalar(0.0)),
        ],
    );
    assert!(e.starts_with("measurement.bearing: unknown field"), "{e}");
    let e = build(&keys[..1], &[("range", Measured::Scalar(1.0))]);
    assert!(
        e.contains("measurement.keys") && e.contains("1 keys"),
        "{e}"
    );
    let e = build(&keys, &[("range", Measured::Scalar(f64::NAN))]);
    assert!(e.contains("measurement.range"), "{e}");
    let e = build(&keys, &[]);
    assert!(e.contains("range"), "{e}");
    // A list longer than its field is an error, as in JSON, not cut short.
    let d = fg_core::registry::configure_factor("direction_world", &serde_json::json!({})).unwrap();
    let r = Reading {
        keys: &keys,
        fields: &[("z", Measured::Vector(&[1.0, 0.0, 0.0, 0.0]))],
        noise: None,
        weight: 1.0,
    };
    let e = d.build(&r).unwrap_err().to_string();
    assert!(e.starts_with("measurement.z:"), "{e}");
    let r = Reading {
        fields: &[("z", Measured::Vector(&[1.0, 0.0, f64::INFINITY]))],
        ..r
    };
    let e = d.build(&r).unwrap_err().to_string();
    assert!(
        e.starts_with("measurement.z:") && e.contains("non-finite"),
        "{e}"
    );
    let e = fg_core::registry::configure_factor("range_pose2", &serde_json::json!({"noise": 3}))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("config.noise"), "{e}");
}

//! Across crates: every registered factor kind (the framework's and the example plugin's) is
//! swept by the Jacobian check, and `fgrcl plugins` lists them all.

use fg_core::jacobian_check::{check_plugin_case, CheckOptions};
use fg_core::registry::{check_unique, factor_plugin, factor_plugins, FactorPlugin};
use fg_core::strategies;
use proptest::prelude::*;

/// The start-up check the binaries run: every declared kind registered, none twice.
fn link() {
    fg_core::registry::check_linked(&[&fg_factors::PLUGINS, &plugin_compass::PLUGINS]).unwrap();
}

#[test]
fn a_declared_kind_that_is_not_registered_fails_the_start_up_check() {
    static GHOST: fg_core::registry::PluginCrate = fg_core::registry::PluginCrate {
        name: "ghost-plugins",
        factors: &["ghost_pose3"],
        variables: &[],
    };
    let e = fg_core::registry::check_linked(&[&fg_factors::PLUGINS, &GHOST]).unwrap_err();
    assert!(
        e.to_string().contains("ghost-plugins") && e.to_string().contains("ghost_pose3"),
        "{e}"
    );
}

#[test]
fn third_party_plugin_is_registered_next_to_the_shipped_kinds() {
    link();
    assert!(factor_plugin("compass_pose3").is_ok());
    assert!(factor_plugin("height_pose3").is_ok());
    assert!(factor_plugin("between_pose3_autodiff").is_ok());
    for k in fg_factors::SHIPPED_KINDS {
        assert!(factor_plugin(k).is_ok(), "{k} missing");
    }
    check_unique::<FactorPlugin>().unwrap();
    assert_eq!(
        factor_plugins().len(),
        fg_factors::SHIPPED_KINDS.len() + plugin_compass::PLUGINS.factors.len()
    );
    let listing = fgrcl_app::commands::plugins::listing();
    let variables = listing["variables"].as_array().unwrap();
    assert_eq!(variables.len(), 1, "{variables:?}");
    assert_eq!(variables[0]["name"], "range_bias");
    assert_eq!(variables[0]["dim"], 1);
    assert_eq!(variables[0]["fields"][0]["name"], "b");
}

#[test]
fn a_declared_variable_type_that_is_not_registered_fails_the_start_up_check() {
    static GHOST: fg_core::registry::PluginCrate = fg_core::registry::PluginCrate {
        name: "ghost-variables",
        factors: &[],
        variables: &["clock_offset"],
    };
    let e = fg_core::registry::check_linked(&[&GHOST])
        .unwrap_err()
        .to_string();
    assert!(e.contains("variable `clock_offset`"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Whatever is registered, including plugins added later, is checked here.
    #[test]
    fn registry_sweep(seed in strategies::seed()) {
        link();
        for p in factor_plugins() {
            let rep = check_plugin_case(p, seed, &CheckOptions::default()).unwrap();
            prop_assert!(rep.passed(), "{} seed {seed}:\n{rep}", p.name);
        }
    }
}

#[test]
fn plugins_listing_has_the_documented_shape() {
    link();
    let l = fgrcl_app::commands::plugins::listing();
    let factors = l["factors"].as_array().unwrap();
    let names: Vec<&str> = factors
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"compass_pose3"));
    for k in fg_factors::SHIPPED_KINDS {
        assert!(names.contains(k), "{k}");
    }
    for f in factors {
        assert!(!f["description"].as_str().unwrap().is_empty());
        assert!(f["default_config"].is_object());
        assert!(
            f["config_fields"].is_array()
                && f["measurement_fields"]
                    .as_array()
                    .is_some_and(|a| !a.is_empty())
        );
    }
    assert!(l["associators"].is_array() && l["solvers"].is_array());
}

#[test]
fn every_registered_kind_round_trips_through_json_in_a_graph() {
    use rand::SeedableRng;
    link();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for p in factor_plugins() {
        let s = (p.sample)(&mut rng);
        let mut g = fg_core::FactorGraph::new();
        g.add(p.build_default(&s.measurement).unwrap()).unwrap();
        let json = g.to_json(&s.values).unwrap();
        let (g2, v2) = fg_core::FactorGraph::from_json(&json).unwrap();
        assert_eq!(
            g2.error(&v2).unwrap().to_bits(),
            g.error(&s.values).unwrap().to_bits(),
            "{}",
            p.name
        );
    }
}

/// `doc` (a documented default) describes `actual`: numbers to the documented digits (1e-3
/// relative), everything else equal; an object documents some of its fields.
fn describes(doc: &serde_json::Value, actual: &serde_json::Value) -> bool {
    use serde_json::Value as J;
    match (doc, actual) {
        (J::Number(a), J::Number(b)) => {
            let (a, b) = (
                a.as_f64().unwrap_or(f64::NAN),
                b.as_f64().unwrap_or(f64::NAN),
            );
            (a - b).abs() <= 1e-3 * a.abs().max(b.abs()).max(1e-12)
        }
        (J::Array(a), J::Array(b)) => {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| describes(x, y))
        }
        (J::Object(a), J::Object(b)) => a
            .iter()
            .all(|(k, v)| b.get(k).is_some_and(|w| describes(v, w))),
        (a, b) => a == b,
    }
}

#[test]
fn every_documented_default_is_the_actual_default() {
    link();
    fg_solvers::link();
    fg_assoc::link();
    let listing = fgrcl_app::commands::plugins::listing();
    let mut checked = 0;
    let mut wrong = Vec::new();
    for (category, entries) in listing.as_object().unwrap() {
        if category == "variables" {
            continue; // stored fields, no configuration
        }
        for e in entries.as_array().unwrap() {
            let name = e["name"].as_str().unwrap();
            for f in e["config_fields"].as_array().unwrap() {
                let field = f["name"].as_str().unwrap();
                let text = f["default"].as_str().unwrap();
                if text == "required" {
                    continue;
                }
                let Ok(doc) = serde_json::from_str::<serde_json::Value>(text) else {
                    wrong.push(format!(
                        "{category} {name}.{field}: default `{text}` is not JSON"
                    ));
                    continue;
                };
                let actual = &e["default_config"][field];
                checked += 1;
                if !describes(&doc, actual) {
                    wrong.push(format!(
                        "{category} {name}.{field}: documented {doc}, actual {actual}"
                    ));
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(checked > 30, "{checked} defaults checked");
}

#[test]
fn declared_capabilities_name_registered_kinds_and_agree_across_states() {
    link();
    let mut lifted = 0;
    for p in factor_plugins() {
        let c = p.capabilities;
        if let Some(k3) = c.pose3_counterpart {
            let q = factor_plugin(k3).unwrap_or_else(|e| panic!("{}: {e}", p.name));
            assert_eq!(q.capabilities.pose3_counterpart, None, "{k3} is itself 3-D");
            assert_eq!(
                (
                    q.capabilities.world_frame_bearing,
                    q.capabilities.takes_range
                ),
                (c.world_frame_bearing, c.takes_range),
                "{} and its counterpart {k3} read the measurement alike",
                p.name
            );
            lifted += 1;
        }
    }
    assert!(lifted >= 6, "{lifted} planar kinds with a 3-D counterpart");
    let caps = |k: &str| factor_plugin(k).unwrap().capabilities;
    assert!(
        caps("bearing_world_pose2").world_frame_bearing
            && !caps("bearing_pose2").world_frame_bearing
    );
    assert!(caps("range_bearing_pose2").takes_range && caps("between_pose2_scaled").scale_key);
    assert!(!caps("between_pose2").scale_key && !caps("range_pose2").takes_range);
}

#[test]
fn the_readme_plugin_section_is_the_example_crate_verbatim() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme.find("## Writing a factor plugin").unwrap();
    let section = &readme[start..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |i| i + 3)];
    let src = root.join("examples/plugin-compass/src");
    let crate_text: String = ["lib.rs", "main.rs", "height.rs", "compass.rs"]
        .iter()
        .map(|f| std::fs::read_to_string(src.join(f)).unwrap())
        .collect();
    let blocks: Vec<&str> = section
        .split("```rust\n")
        .skip(1)
        .map(|b| &b[..b.find("```").unwrap()])
        .collect();
    assert!(blocks.len() >= 3, "{} rust blocks", blocks.len());
    for b in blocks {
        assert!(
            crate_text.contains(b),
            "README block not in the example crate:\n{b}"
        );
    }
}

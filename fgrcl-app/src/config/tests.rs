use super::*;

#[test]
fn default_toml_is_the_default() {
    fg_factors::link();
    fg_solvers::link();
    fg_assoc::link();
    let c = Config::load(None, &[]).unwrap();
    assert_eq!(c, Config::default());
    // Every field of the default is written out in the documented file.
    let round: toml::Table = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    let documented: toml::Table = toml::from_str(DEFAULT_TOML).unwrap();
    fn keys(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let p = format!("{prefix}{k}");
            if let toml::Value::Table(s) = v {
                keys(s, &format!("{p}."), out);
            }
            out.push(p);
        }
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    keys(&round, "", &mut a);
    keys(&documented, "", &mut b);
    a.sort();
    b.sort();
    assert_eq!(a, b);
}

#[test]
fn set_overrides_and_errors_name_the_path() {
    let c = Config::load(None, &["association.method=gnn".into()]).unwrap();
    assert_eq!(c.association.method, "gnn");
    let c = Config::load(None, &["back_end.window=4".into()]).unwrap();
    assert_eq!(c.back_end.window, 4);
    for (set, want) in [
        ("association.p_d=1.5", "association.p_d"),
        ("association.pd=0.5", "association"),
        (
            "front_end.landmark_gate=0.0",
            "front_end.landmark_gate: must be in (0, 1]",
        ),
        ("back_end.window=0", "back_end.window"),
        (
            "association.clutter_tracks.merge_gate=1.0",
            "association.clutter_tracks.merge_gate: must be in (0, 1)",
        ),
        (
            "association.clutter_tracks.confirm_hits=0",
            "association.clutter_tracks.confirm_hits",
        ),
        ("back_end.window=\"ten\"", "back_end.window"),
        ("association.method=magic", "association.method"),
        ("back_end.solver=magic", "back_end.solver"),
        ("back_end.smoother=\"fast\"", "back_end.smoother"),
        (
            "back_end.incremental.relinearize_skip=0",
            "back_end.incremental",
        ),
        ("front_end.uwb.kind=nope", "front_end.uwb.kind"),
        (
            "front_end.uwb.config.noise={type=\"diagonal\", sigmas=[-1.0]}",
            "front_end.uwb.config.noise",
        ),
        (
            "source.simulation.uwb_sigma=-1",
            "source.simulation.uwb_sigma",
        ),
        // A source section keeps non-finite numbers for its own check to name.
        (
            "source.simulation.speed=nan",
            "source.simulation.speed: must be finite",
        ),
        ("source.kind=3", "source"),
        (
            "communication.loss_probability=1",
            "communication.loss_probability",
        ),
    ] {
        let e = Config::load(None, &[set.into()]).unwrap_err();
        assert!(e.to_string().starts_with(want), "{set}: {e}");
    }
    let e = Config::load(
        None,
        &[
            "back_end.smoother=\"incremental\"".into(),
            "back_end.marginalize=false".into(),
        ],
    )
    .unwrap_err();
    assert!(e.to_string().starts_with("back_end.marginalize"), "{e}");
    let e = Config::load(None, &["association.method=magic".into()]).unwrap_err();
    assert!(e.to_string().contains("jpda"), "known names listed: {e}");
    let e = Config::load(None, &["source.kind=nowhere".into()]).unwrap_err();
    assert!(
        e.to_string().contains("mrclam, simulation"),
        "known sources listed: {e}"
    );
}

//! Pose-graph files: layouts, initialisation, errors with file:line, and write/read round trips.

use fg_core::{Key, Pose2, Pose3, Value};
use fg_factors::io::{
    read_pose_graph_str, write_g2o, write_pose_graph, Format, ReadOptions, Toro3Info,
};

fn read(text: &str) -> Result<fg_factors::io::PoseGraph, String> {
    read_pose_graph_str(text, "test.g2o", &ReadOptions::default()).map_err(|e| e.to_string())
}

/// The message reading `text` fails with.
fn read_err(text: &str) -> String {
    read(text).err().unwrap()
}

#[test]
fn malformed_lines_give_file_line_and_token() {
    // (text, the line its message starts with, what the message says)
    for (text, line, says) in [
        (
            "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1.0 zero 0 1 0 0 1 0 1\n",
            2,
            "`zero`",
        ),
        ("VERTEX_SE2 0 0 0\n", 1, "expects 4 fields, found 3"),
        (
            "\n\nVERTEX_XY 3 1 2\n",
            3,
            "unsupported line type `VERTEX_XY`",
        ),
        (
            "EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n",
            1,
            "not positive definite",
        ),
        ("VERTEX_SE2 x 0 0 0\n", 1, "expected a vertex id, found `x`"),
        (
            "VERTEX_SE2 0 0 0 nan\n",
            1,
            "expected a finite number, found `nan`",
        ),
        (
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n",
            2,
            "defined twice",
        ),
    ] {
        let e = read_err(text);
        assert!(
            e.starts_with(&format!("test.g2o:{line}:")) && e.contains(says),
            "{e}"
        );
    }
}

#[test]
fn toro_and_g2o_layouts_of_edge2() {
    // TORO order I11 I12 I22 I33 I13 I23 = diag(1, 2, 3) ...
    let a = read("EDGE2 0 1 1 0 0 1 0 2 3 0 0\n").unwrap();
    // ... and the g2o order I11 I12 I13 I22 I23 I33 = diag(1, 2, 3).
    let b = read("EDGE2 0 1 1 0 0 1 0 0 2 0 3\n").unwrap();
    assert_eq!(
        (a.summary.edge2_toro_layout, b.summary.edge2_g2o_layout),
        (1, 1)
    );
    for pg in [a, b] {
        let (_, f) = pg.graph.iter().next().unwrap();
        let info = f.noise().information_matrix();
        for (i, want) in [1.0, 2.0, 3.0].iter().enumerate() {
            assert!((info[(i, i)] - want).abs() < 1e-12, "{info}");
        }
    }
}

#[test]
fn missing_vertices_are_composed_along_a_spanning_tree() {
    let pg = read(
        "VERTEX_SE2 0 1 2 0.5\nEDGE_SE2 0 1 1 0 0.1 1 0 0 1 0 1\nEDGE_SE2 2 1 1 0 0 1 0 0 1 0 1\n",
    )
    .unwrap();
    let x0 = Pose2::new(1.0, 2.0, 0.5);
    let x1 = x0.compose(&Pose2::new(1.0, 0.0, 0.1));
    let x2 = x1.compose(&Pose2::new(1.0, 0.0, 0.0).inverse());
    let get = |k| {
        pg.values
            .get::<Pose2>(Key::plain(k).unwrap())
            .copied()
            .unwrap()
    };
    assert!(get(1).local(&x1).norm() < 1e-12 && get(2).local(&x2).norm() < 1e-12);
    assert_eq!(pg.summary.initialized_from_edges, 2);
    // Counted and said, with the first line naming such a pose.
    let note = pg.summary.notes.join("\n");
    assert!(
        note.contains("warning: 2 poses have no vertex line") && note.contains("line 2"),
        "{note}"
    );
    assert!(pg.graph.error(&pg.values).unwrap() < 1e-20);
}

#[test]
fn information_is_reordered_to_rotation_first() {
    // g2o info diag (tx ty tz rx ry rz) = (1, 2, 3, 4, 5, 6).
    let mut line = String::from("EDGE_SE3:QUAT 0 1 0 0 0 0 0 0 1");
    let diag = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    for (i, d) in diag.iter().enumerate() {
        for j in i..6 {
            line.push_str(&format!(" {}", if i == j { *d } else { 0.0 }));
        }
    }
    let pg = read(&format!("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n{line}\n")).unwrap();
    let (_, f) = pg.graph.iter().next().unwrap();
    let info = f.noise().information_matrix();
    let close = |m: &nalgebra::DMatrix<f64>, want: &[f64]| {
        want.iter()
            .enumerate()
            .all(|(i, w)| (m[(i, i)] - w).abs() < 1e-12)
    };
    assert!(close(&info, &[4.0, 5.0, 6.0, 1.0, 2.0, 3.0]), "{info}");
    // EDGE3 in TORO's order (x y z roll pitch yaw) and in GTSAM's (rotation first).
    let mut e3 = String::from("EDGE3 0 1 1 0 0 0 0 0.3");
    for (i, d) in diag.iter().enumerate() {
        for j in i..6 {
            e3.push_str(&format!(" {}", if i == j { *d } else { 0.0 }));
        }
    }
    for (layout, want) in [
        (Toro3Info::Pose, vec![4.0, 5.0, 6.0, 1.0, 2.0, 3.0]),
        (Toro3Info::Gtsam, diag.to_vec()),
    ] {
        let pg = read_pose_graph_str(
            &e3,
            "t",
            &ReadOptions {
                toro3_info: layout,
                ..Default::default()
            },
        )
        .unwrap();
        let (_, f) = pg.graph.iter().next().unwrap();
        let info = f.noise().information_matrix();
        assert!(close(&info, &want), "{info}");
        let p: &Pose3 = pg.values.get(Key::plain(1).unwrap()).unwrap();
        assert!((p.rot.yaw() - 0.3).abs() < 1e-12);
    }
}

#[test]
fn write_then_read_keeps_the_cost() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/pose3example_prior.g2o"
    ))
    .unwrap();
    let mut text = text;
    text.push_str("EDGE_RANGE 0 3 2.5 0.1\n");
    let pg = read(&text).unwrap();
    let dir = std::env::temp_dir().join(format!("fg-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out.g2o");
    write_g2o(&out, &pg.graph, &pg.values).unwrap();
    let back = fg_factors::io::read_pose_graph(&out, &ReadOptions::default()).unwrap();
    let (a, b) = (
        pg.graph.error(&pg.values).unwrap(),
        back.graph.error(&back.values).unwrap(),
    );
    assert!((a - b).abs() <= 1e-12 * a, "{a} vs {b}");
    assert_eq!(back.summary.ranges, 1);
    assert_eq!(back.summary.priors, 1);
    assert!(matches!(
        back.values.value(Key::plain(0).unwrap()).unwrap(),
        Value::Pose3(_)
    ));
}

#[test]
fn toro_write_then_read_keeps_the_cost_and_the_poses() {
    let dir = std::env::temp_dir().join(format!("fg-io-toro-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // 3-D: the g2o fixture with a range; a dense information makes the layout matter.
    let mut text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/pose3example_prior.g2o"
    ))
    .unwrap();
    text.push_str("EDGE_RANGE 0 3 2.5 0.1\n");
    // 2-D: an edge whose information has every off-diagonal entry.
    let two = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1.1 0.2 0.3\nEDGE_SE2 0 1 1 0.1 0.25 50 3 2 40 1 30\nPRIOR_SE2 0 0 0 0 100 0 0 100 0 100\n";
    for (name, input) in [("3d", text.as_str()), ("2d", two)] {
        let pg = read(input).unwrap();
        for info in [Toro3Info::Pose, Toro3Info::Gtsam] {
            let out = dir.join(format!("{name}.toro"));
            write_pose_graph(&out, &pg.graph, &pg.values, Format::Toro(info)).unwrap();
            let written = std::fs::read_to_string(&out).unwrap();
            assert!(
                written.contains("VERTEX2 ") || written.contains("VERTEX3 "),
                "{written}"
            );
            let opts = ReadOptions {
                toro3_info: info,
                ..ReadOptions::default()
            };
            let back = fg_factors::io::read_pose_graph(&out, &opts).unwrap();
            let (a, b) = (
                pg.graph.error(&pg.values).unwrap(),
                back.graph.error(&back.values).unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * a.max(1e-12),
                "{name} {info:?}: {a} vs {b}"
            );
            assert_eq!(back.summary.between, pg.summary.between);
            assert_eq!(back.summary.edge2_g2o_layout, 0);
            for (k, v) in pg.values.iter() {
                let d = v.local(back.values.value(k).unwrap()).unwrap();
                assert!(d.amax() < 1e-12, "{name} {k}: {d}");
            }
        }
    }
}

#[test]
fn a_prior_before_its_vertex_and_a_prior_alone_both_work() {
    let pg = read("PRIOR_SE2 0 1 2 0.5 100 0 0 100 0 100\nVERTEX_SE2 0 1 2 0.4\nPRIOR_SE2 7 0 0 0 1 0 0 1 0 1\n").unwrap();
    assert_eq!(
        pg.values
            .get::<Pose2>(Key::plain(0).unwrap())
            .unwrap()
            .theta,
        0.4
    );
    assert_eq!(pg.summary.initialized_from_priors, 1);
    assert!(pg.values.contains(Key::plain(7).unwrap()));
}

#[test]
fn self_loops_name_their_line_and_a_byte_order_mark_is_skipped() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 1 1 1 0 0 1 0 0 1 0 1\n");
    assert!(
        e.starts_with("test.g2o:3:") && e.contains("joins vertex 1 to itself"),
        "{e}"
    );
    let e = read_err("EDGE_RANGE 4 4 1.0 0.1\n");
    assert!(e.starts_with("test.g2o:1:"), "{e}");
    let pg = read("\u{feff}VERTEX_SE2 0 0 0 0\n").unwrap();
    assert_eq!(pg.summary.vertices, 1);
}

#[test]
fn long_bad_values_are_cut_in_messages() {
    let long = "9".repeat(3000) + "x";
    let e = read_err(&format!("VERTEX_SE2 {long} 0 0 0\n"));
    assert!(e.contains("(3001 characters)") && e.len() < 200, "{e}");
    let e = read_err(&format!("{long}\n"));
    assert!(e.contains("(3001 characters)") && e.len() < 200, "{e}");
}

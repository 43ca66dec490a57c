//! The fuzz targets: each takes bytes, must never panic, and says whether the input was
//! accepted or refused with an error. Accepted inputs go on through the next stage (a short
//! solve of a read pose graph, the association of a read scan, the recording of read MRCLAM
//! files), so what a parser lets through is exercised too.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fg_assoc::{build_associator, Scan};
use fg_core::FactorGraph;
use fg_factors::io::{read_pose_graph_str, ReadOptions, Toro3Info};
use fgrcl_app::config::{Config, ConfigError, DEFAULT_TOML};
use fgrcl_app::scenario::mrclam::{recording_of, MrclamConfig, MrclamData};
use serde_json::json;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Accepted,
    Rejected,
}

pub struct Target {
    pub name: &'static str,
    pub about: &'static str,
    /// The corpus the mutations start from.
    pub seeds: fn() -> Vec<Vec<u8>>,
    pub run: fn(&[u8]) -> Outcome,
}

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "g2o",
        about: "g2o/TORO pose graphs (read, then two LM iterations)",
        seeds: g2o_seeds,
        run: g2o,
    },
    Target {
        name: "graph",
        about: "serialized graphs (fg-graph JSON, then the cost)",
        seeds: graph_seeds,
        run: graph,
    },
    Target {
        name: "scan",
        about: "association scans (then JPDA, GNN, PDA, none)",
        seeds: scan_seeds,
        run: scan,
    },
    Target {
        name: "config",
        about: "configuration TOML (read and validated)",
        seeds: config_seeds,
        run: config,
    },
    Target {
        name: "set",
        about: "--set overrides on the default configuration, one per line",
        seeds: set_seeds,
        run: set,
    },
    Target {
        name: "mrclam",
        about: "MRCLAM files (one replaced, then the recording)",
        seeds: mrclam_seeds,
        run: mrclam,
    },
    Target {
        name: "message",
        about: "team messages (postcard or JSON, decoded and validated, then re-encoded)",
        seeds: crate::message::seeds,
        run: crate::message::run,
    },
    Target {
        name: "sensors",
        about: "live sensor messages (postcard or JSON, on each stream, then re-encoded)",
        seeds: crate::message::sensors::seeds,
        run: crate::message::sensors::run,
    },
];

fn corpus(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("corpus")
        .join(name)
}

/// The files of a corpus folder, sorted by name.
fn files(name: &str) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(corpus(name))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            Some((
                e.file_name().into_string().ok()?,
                std::fs::read(e.path()).ok()?,
            ))
        })
        .collect();
    out.sort();
    out
}

fn contents(name: &str) -> Vec<Vec<u8>> {
    files(name).into_iter().map(|(_, b)| b).collect()
}

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn outcome<T, E>(r: Result<T, E>) -> Outcome {
    match r {
        Ok(_) => Outcome::Accepted,
        Err(_) => Outcome::Rejected,
    }
}

fn g2o_seeds() -> Vec<Vec<u8>> {
    contents("g2o")
}

fn g2o(b: &[u8]) -> Outcome {
    let options = ReadOptions {
        toro3_info: match b.len() % 2 {
            0 => Toro3Info::Pose,
            _ => Toro3Info::Gtsam,
        },
        ..ReadOptions::default()
    };
    let Ok(mut pg) = read_pose_graph_str(&text(b), "fuzz.g2o", &options) else {
        return Outcome::Rejected;
    };
    let _ = pg.graph.error(&pg.values);
    if pg.values.len() <= 200 {
        fg_solvers::link();
        if let Ok(mut s) =
            fg_solvers::build_solver("levenberg-marquardt", &json!({"max_iterations": 2}))
        {
            let _ = s.optimize(&pg.graph, &mut pg.values);
        }
    }
    Outcome::Accepted
}

fn graph_seeds() -> Vec<Vec<u8>> {
    g2o_seeds()
        .iter()
        .filter_map(|b| read_pose_graph_str(&text(b), "seed", &ReadOptions::default()).ok())
        .filter_map(|pg| pg.graph.to_json(&pg.values).ok())
        .map(String::into_bytes)
        .collect()
}

fn graph(b: &[u8]) -> Outcome {
    fg_factors::link();
    match FactorGraph::from_json(&text(b)) {
        Ok((g, v)) => {
            let _ = g.error(&v);
            Outcome::Accepted
        }
        Err(_) => Outcome::Rejected,
    }
}

fn scan_seeds() -> Vec<Vec<u8>> {
    contents("scan")
}

fn scan(b: &[u8]) -> Outcome {
    let Ok(v) = fg_core::text::parse_json(&text(b)) else {
        return Outcome::Rejected;
    };
    let scans = match v {
        serde_json::Value::Array(a) => a,
        v => vec![v],
    };
    let mut all = Outcome::Accepted;
    for v in &scans {
        let Ok(s) = Scan::from_json(v) else {
            all = Outcome::Rejected;
            continue;
        };
        for method in ["jpda", "gnn", "pda", "none"] {
            if let Ok(a) = build_associator(method, &json!({})) {
                let _ = a.associate(&s);
            }
        }
    }
    all
}

fn config_seeds() -> Vec<Vec<u8>> {
    let mut s = contents("config");
    s.push(DEFAULT_TOML.as_bytes().to_vec());
    s
}

fn config(b: &[u8]) -> Outcome {
    outcome(Config::from_toml("fuzz.toml", &text(b), &[]))
}

fn set_seeds() -> Vec<Vec<u8>> {
    contents("set")
}

fn set(b: &[u8]) -> Outcome {
    let sets: Vec<String> = text(b).lines().map(str::to_string).collect();
    outcome(Config::from_toml("<default>", DEFAULT_TOML, &sets))
}

/// The MRCLAM corpus: robots 1 and 2 over a few seconds.
fn mrclam_files() -> Vec<(String, Vec<u8>)> {
    files("mrclam")
}

/// A seed is the index of the file it replaces, then that file's text.
fn mrclam_seeds() -> Vec<Vec<u8>> {
    mrclam_files()
        .into_iter()
        .enumerate()
        .map(|(i, (_, b))| [vec![i as u8], b].concat())
        .collect()
}

fn mrclam(b: &[u8]) -> Outcome {
    let files = mrclam_files();
    let Some((&first, rest)) = b.split_first() else {
        return Outcome::Rejected;
    };
    let mut texts: BTreeMap<PathBuf, String> = files
        .iter()
        .map(|(n, b)| (PathBuf::from(n), text(b).into_owned()))
        .collect();
    let replaced = &files[first as usize % files.len()].0;
    texts.insert(PathBuf::from(replaced), text(rest).into_owned());
    let c = MrclamConfig {
        path: PathBuf::new(),
        robots: vec![1, 2],
        ..MrclamConfig::default()
    };
    let load = |f: &Path| {
        texts.get(f).cloned().ok_or_else(|| ConfigError::Io {
            file: f.display().to_string(),
            message: "no such file".into(),
        })
    };
    let Ok(data) = MrclamData::read_with(Path::new(""), &c.robots, load) else {
        return Outcome::Rejected;
    };
    outcome(recording_of(&c, &data))
}

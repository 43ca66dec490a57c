//! `fgrcl assoc --input FILE.json [--method jpda|gnn|pda|none|oracle]`: associates one scan
//! (an object) or several (an array) and prints, per scan, the `method`, the `targets` (their
//! `id`s, or their index where the input gives none), `beta` (one row per detection, one
//! number per target in that order; `[]` without detections), `beta0` (per target: the
//! probability that no detection is its) and, for GNN, `assignment` (per target the detection
//! index or null) and `cost`. The output is an array when the input is. Bad input names the
//! field and the scan's index, with exit code 2.

use std::path::PathBuf;
use std::process::ExitCode;

use fg_assoc::{build_associator, Scan};
use serde_json::{json, Value};

use crate::EXIT_BAD_INPUT;

#[derive(clap::Args, Debug)]
pub struct AssocArgs {
    /// A scan (a JSON object) or an array of scans: `{"d": 1, "targets": [{"id": 2, "zhat":
    /// [0.1], "S": [[0.01]]}], "detections": [[0.12], [0.5]], "p_d": 0.9, "p_g": 0.99,
    /// "clutter_density": 0.05}`, optionally `"gate"` (χ² on the squared Mahalanobis
    /// distance, else from `p_g`), `"space"` (`euclidean`, `bearing`, `direction`,
    /// `range_bearing`) and `"truth"` (per detection the true target `id` or null; `oracle`
    /// needs it).
    #[arg(long)]
    pub input: PathBuf,
    /// A registered associator (`fgrcl plugins`).
    #[arg(long, default_value = "jpda")]
    pub method: String,
    /// Method settings as JSON.
    #[arg(long, default_value = "{}")]
    pub settings: String,
}

pub fn run(a: &AssocArgs) -> ExitCode {
    let bad = |m: String| {
        eprintln!("error: {m}");
        ExitCode::from(EXIT_BAD_INPUT)
    };
    let settings: Value = match fg_core::text::parse_json(&a.settings) {
        Ok(v) => v,
        Err(e) => return bad(format!("--settings: {e}")),
    };
    let method = match build_associator(&a.method, &settings) {
        Ok(m) => m,
        Err(e) => return bad(format!("--method {}: {e}", a.method)),
    };
    let text = match std::fs::read_to_string(&a.input) {
        Ok(t) => t,
        Err(e) => return bad(format!("{}: {e}", a.input.display())),
    };
    let input: Value = match fg_core::text::parse_json(&text) {
        Ok(v) => v,
        Err(e) => {
            return bad(format!(
                "{}:{}:{}: not JSON: {e}",
                a.input.display(),
                e.line(),
                e.column()
            ))
        }
    };
    let (scans, is_array) = match input {
        Value::Array(v) => (v, true),
        v @ Value::Object(_) => (vec![v], false),
        _ => {
            return bad(format!(
                "{}: expected a scan object or an array of them",
                a.input.display()
            ))
        }
    };
    let mut out = Vec::with_capacity(scans.len());
    for (i, v) in scans.iter().enumerate() {
        let where_ = format!("{} scan {i}", a.input.display());
        let scan = match Scan::from_json(v) {
            Ok(s) => s,
            Err(e) => return bad(format!("{where_}: {e}")),
        };
        let r = match method.associate(&scan) {
            Ok(r) => r,
            Err(e) => return bad(format!("{where_}: {e}")),
        };
        let targets: Vec<Value> = scan
            .targets
            .iter()
            .enumerate()
            .map(|(j, t)| t.id.clone().unwrap_or_else(|| json!(j)))
            .collect();
        let mut o =
            json!({ "method": a.method, "targets": targets, "beta": r.beta, "beta0": r.beta0 });
        if let Some(asg) = &r.assignment {
            o["assignment"] = json!(asg);
            o["cost"] = json!(r.cost);
        }
        if let Some(m) = r.covered_mass {
            o["covered_mass"] = json!(m);
        }
        out.push(o);
    }
    let printed = if is_array {
        Value::Array(out)
    } else {
        out.into_iter().next().unwrap_or(Value::Null)
    };
    println!(
        "{}",
        serde_json::to_string_pretty(&printed).unwrap_or_default()
    );
    ExitCode::SUCCESS
}

//! `fgrcl plugins [--json]`.

use std::process::ExitCode;

use fg_core::manifold::VariablePlugin;
use fg_core::registry::{factor_plugins, Plugin};
use serde_json::{json, Value};

/// One registry entry as JSON: name, description, default configuration, documented fields.
fn entry<P: Plugin>(p: &P) -> Value {
    json!({
        "name": p.name(),
        "description": p.description(),
        "default_config": p.default_config(),
        "config_fields": p.config_fields(),
    })
}

/// The registry listing as JSON.
pub fn listing() -> Value {
    let factors: Vec<Value> = factor_plugins()
        .iter()
        .map(|p| {
            let mut e = entry(*p);
            e["measurement_fields"] = json!((p.measurement_fields)());
            e["capabilities"] = json!(p.capabilities);
            e
        })
        .collect();
    let solvers: Vec<Value> = fg_solvers::solver_plugins()
        .into_iter()
        .map(entry)
        .collect();
    let associators: Vec<Value> = fg_assoc::associator_plugins()
        .into_iter()
        .map(entry)
        .collect();
    let constraints: Vec<Value> = fg_solvers::constraint_plugins()
        .into_iter()
        .map(entry)
        .collect();
    let sources: Vec<Value> = crate::scenario::source_plugins()
        .into_iter()
        .map(entry)
        .collect();
    let variables: Vec<Value> = fg_core::registry::plugins::<VariablePlugin>()
        .into_iter()
        .map(|p| json!({ "name": p.name, "description": p.description, "dim": p.dim, "fields": (p.fields)() }))
        .collect();
    json!({ "factors": factors, "variables": variables, "associators": associators, "solvers": solvers, "constraints": constraints, "sources": sources })
}

pub fn run(as_json: bool) -> ExitCode {
    let l = listing();
    if as_json {
        println!("{}", serde_json::to_string_pretty(&l).unwrap_or_default());
        return ExitCode::SUCCESS;
    }
    for (section, title) in [
        ("factors", "Factors"),
        ("variables", "Variable types from plugins"),
        ("associators", "Associators"),
        ("solvers", "Solvers"),
        ("constraints", "Constraints (for the constrained solver)"),
        ("sources", "Sources"),
    ] {
        let items = l[section].as_array().cloned().unwrap_or_default();
        println!("{title} ({}):", items.len());
        for p in items {
            println!(
                "  {:<26} {}",
                p["name"].as_str().unwrap_or(""),
                p["description"].as_str().unwrap_or("")
            );
        }
    }
    ExitCode::SUCCESS
}

//! The app's modules in layers: errors and counts at the bottom, then the sources (which
//! register their config sections), the configuration, the estimator. A lower layer that
//! imports a higher one (the configuration reading a source's settings type, a source
//! reading the configuration) is the import circle this test keeps out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Each top-level module of `src` and the top-level modules its files name as `crate::…`.
fn module_imports() -> BTreeMap<String, BTreeSet<String>> {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| module_of(f.strip_prefix(&src).unwrap()))
        .collect();
    let mut graph = BTreeMap::<String, BTreeSet<String>>::new();
    for f in &files {
        let from = module_of(f.strip_prefix(&src).unwrap());
        let text = std::fs::read_to_string(f).unwrap();
        let entry = graph.entry(from.clone()).or_default();
        for name in crate_paths(&text) {
            if name != from && modules.contains(&name) {
                entry.insert(name);
            }
        }
    }
    graph
}

fn module_of(rel: &Path) -> String {
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// The first segment after every `crate::` outside comments and macros' `$crate::`, with
/// `crate::{a, b::c}` naming `a` and `b`.
fn crate_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let before = &rest[..i];
            rest = &rest[i + "crate::".len()..];
            if before.ends_with('$') || before.ends_with(|c: char| c.is_alphanumeric()) {
                continue;
            }
            let ident = |s: &str| {
                s.trim_start()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect::<String>()
            };
            match rest.strip_prefix('{') {
                Some(group) => {
                    let group = group.split('}').next().unwrap_or("");
                    out.extend(group.split(',').map(ident));
                }
                None => out.push(ident(rest)),
            }
        }
    }
    out
}

#[test]
fn the_crate_paths_of_a_line_are_read() {
    let text = "use crate::config::{field, Config};\nuse crate::{counts::Counts, error};\n\
                $crate::scenario::x // crate::team\nsupercrate::pipeline";
    assert_eq!(crate_paths(text), ["config", "counts", "error"]);
}

#[test]
fn lower_layers_do_not_import_higher_ones() {
    let graph = module_imports();
    let layers: [(&str, &[&str]); 4] = [
        ("error", &[]),
        ("counts", &[]),
        ("scenario", &["error", "counts"]),
        ("config", &["error", "counts", "scenario"]),
    ];
    for (module, allowed) in layers {
        let imports = graph.get(module).cloned().unwrap_or_default();
        let extra: Vec<&String> = imports
            .iter()
            .filter(|m| !allowed.contains(&m.as_str()))
            .collect();
        assert!(
            extra.is_empty(),
            "{module} imports {extra:?}, above its layer"
        );
    }
    // The estimator reads the configuration and the sources' recordings; neither reads it.
    let estimator = &graph["estimator"];
    assert!(estimator.contains("config") && estimator.contains("scenario"));
}

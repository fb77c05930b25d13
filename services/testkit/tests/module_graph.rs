//! No crate of the workspace has a circle among its top-level modules
//! (issue 32): a module that needs another's item, which needs the first's,
//! is two modules that are one, or a shared item in the wrong place.
//!
//! Read as text: every `crate::NAME` in a module's files (any depth below
//! it) is an edge to the top-level module NAME; `lib.rs`/`main.rs` (the
//! root, which declares them all), comments and tests inside a module are
//! left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The workspace's crates: every folder with a Cargo.toml and a src/.
fn crates(root: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    for dir in ["services", "launch", "."] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.join("Cargo.toml").exists() && p.join("src").is_dir() && !p.ends_with("target") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The text of every .rs file below `dir`, without `#[cfg(test)] mod tests { … }` (the rest of a file after it).
fn sources(dir: &Path, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            let text = std::fs::read_to_string(&p).unwrap();
            out.push(text.split("#[cfg(test)]").next().unwrap_or_default().to_string());
        }
    }
}

/// The top-level modules a text names as `crate::NAME` in its code (not
/// its comments: a doc link is no dependency).
fn uses(text: &str) -> BTreeSet<String> {
    let code: String = text.lines().map(|l| l.split("//").next().unwrap_or_default()).collect::<Vec<_>>().join("\n");
    let text = code.as_str();
    let mut found = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        let before = text[..i].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `nm_crate::`
        }
        let name: String = text[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if !name.is_empty() {
            found.insert(name);
        }
    }
    found
}

/// A crate's graph: top-level module → the top-level modules it uses.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut g = BTreeMap::new();
    for e in std::fs::read_dir(src).unwrap().flatten() {
        let p = e.path();
        let name = p.file_stem().unwrap().to_string_lossy().to_string();
        if name == "lib" || name == "main" || (p.is_file() && p.extension().is_none_or(|x| x != "rs")) {
            continue;
        }
        let mut texts = vec![];
        if p.is_dir() {
            sources(&p, &mut texts);
        } else {
            let text = std::fs::read_to_string(&p).unwrap();
            texts.push(text.split("#[cfg(test)]").next().unwrap_or_default().to_string());
        }
        let entry: &mut BTreeSet<String> = g.entry(name.clone()).or_default();
        for t in &texts {
            entry.extend(uses(t));
        }
        entry.remove(&name);
    }
    let modules: BTreeSet<String> = g.keys().cloned().collect();
    for deps in g.values_mut() {
        deps.retain(|d| modules.contains(d));
    }
    g
}

/// A circle in `g`, if any, as the modules along it.
fn circle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut c = path[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for d in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(d, g, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys().find_map(|n| visit(n, g, &mut vec![], &mut done))
}

#[test]
fn no_crate_has_a_circle_among_its_modules() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let crates = crates(&root);
    assert!(crates.len() >= 15, "found only {} crates under {}", crates.len(), root.display());
    let circles: Vec<String> = crates
        .iter()
        .filter_map(|c| {
            let name = c.file_name().unwrap().to_string_lossy().to_string();
            circle(&graph(&c.join("src"))).map(|m| format!("{name}: {}", m.join(" -> ")))
        })
        .collect();
    assert!(circles.is_empty(), "modules that use each other in a circle:\n{}", circles.join("\n"));
}

#[test]
fn the_check_sees_a_circle_when_there_is_one() {
    let g: BTreeMap<String, BTreeSet<String>> = [("a", vec!["b"]), ("b", vec!["c"]), ("c", vec!["a"]), ("d", vec![])]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
        .collect();
    assert_eq!(circle(&g), Some(vec!["a".into(), "b".into(), "c".into(), "a".into()]));
    assert_eq!(
        uses("use crate::dnbc::EkfSettings; nm_crate::x; crate::tune::Gain"),
        ["dnbc", "tune"].map(String::from).into()
    );
}

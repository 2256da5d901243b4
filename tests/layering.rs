//! The layering `docs/architecture.md` states, checked against the code:
//! each top-level module uses only the modules its row names (data flows
//! forward), and no folder has an import circle among its files. Test
//! modules and comments are left out: a unit test may borrow a fixture
//! from elsewhere, a doc link is not a dependency.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// Every `.rs` file under `dir`.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if dir.is_file() {
        return vec![dir.to_path_buf()];
    }
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A file's code: without its `#[cfg(test)] mod tests` and comment lines.
fn code(path: &Path) -> String {
    let s = std::fs::read_to_string(path).unwrap();
    let s = s
        .split("#[cfg(test)]\n#[allow(clippy::unwrap_used)]\nmod tests")
        .next()
        .unwrap();
    let s = s.split("#[cfg(test)]\nmod tests").next().unwrap();
    s.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Names `word` is followed by `::` with, in `text` (`crate::NAME`, `super::NAME`).
fn paths_after(text: &str, word: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let pat = format!("{word}::");
    let mut rest = text;
    while let Some(i) = rest.find(&pat) {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + pat.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            // `use super::{a, b::c}`: each first segment.
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            for item in inner.split(',') {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.insert(name);
                }
            }
            continue;
        }
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

/// What `dir/mod.rs` re-exports from its files: item name → file stem.
fn reexports(dir: &Path, siblings: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let Ok(text) = std::fs::read_to_string(dir.join("mod.rs")) else {
        return out;
    };
    let text: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join(" ");
    for stmt in text.split(';') {
        let stmt = stmt.trim();
        let Some(at) = stmt.find("use ") else {
            continue;
        };
        let head = stmt[..at].trim();
        if !(head.is_empty() || head.starts_with("pub")) {
            continue;
        }
        let path = stmt[at + 4..].trim();
        let Some((file, rest)) = path.split_once("::") else {
            continue;
        };
        if !siblings.contains(file) {
            continue;
        }
        let rest = rest.trim();
        let items: Vec<&str> = match rest.strip_prefix('{') {
            Some(group) => group.trim_end_matches('}').split(',').collect(),
            None => vec![rest],
        };
        for item in items {
            let item = item.trim();
            let name = match item.split_once(" as ") {
                Some((_, alias)) => alias.trim(),
                None => item.rsplit("::").next().unwrap_or(item),
            };
            if !name.is_empty() && name != "self" && name != "*" {
                out.insert(name.to_string(), file.to_string());
            }
        }
    }
    out
}

/// The table of `docs/architecture.md`: module → the modules it may use
/// (`None`: any).
fn allowed() -> Vec<(String, Option<BTreeSet<String>>)> {
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let mut rows = Vec::new();
    let mut above: BTreeSet<String> = BTreeSet::new();
    for line in doc.lines().filter(|l| l.starts_with("| `src/")) {
        let cells: Vec<&str> = line.split(" | ").collect();
        let first = cells[0].trim_start_matches("| `src/");
        let name = first.split(['/', '.', '`']).next().unwrap().to_string();
        let uses = cells.last().unwrap().trim_end_matches(" |");
        if name == "bin" {
            continue;
        }
        let names: BTreeSet<String> = uses
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect();
        let mut set = names;
        if uses.contains("and below") {
            set.extend(above.iter().cloned());
        }
        above.insert(name.clone());
        rows.push((
            name,
            if uses.trim() == "any" {
                None
            } else {
                Some(set)
            },
        ));
    }
    rows
}

#[test]
fn each_module_uses_only_what_the_architecture_table_allows() {
    let rows = allowed();
    assert!(
        rows.len() >= 12,
        "{} rows in docs/architecture.md",
        rows.len()
    );
    let top: BTreeSet<String> = rows.iter().map(|(n, _)| n.clone()).collect();
    let mut bad = Vec::new();
    for (name, allow) in &rows {
        let Some(allow) = allow else { continue };
        let dir = root().join("src").join(name);
        let path = if dir.is_dir() {
            dir
        } else {
            root().join("src").join(format!("{name}.rs"))
        };
        assert!(
            path.exists(),
            "docs/architecture.md names src/{name}, which is not there"
        );
        for f in files(&path) {
            for used in paths_after(&code(&f), "crate") {
                if used != *name && top.contains(&used) && !allow.contains(&used) {
                    bad.push(format!(
                        "{} uses crate::{used}",
                        f.strip_prefix(root()).unwrap().display()
                    ));
                }
            }
        }
    }
    // Every module of lib.rs has a row.
    let lib = std::fs::read_to_string(root().join("src/lib.rs")).unwrap();
    for line in lib.lines().filter_map(|l| l.strip_prefix("pub mod ")) {
        let m = line.trim_end_matches(';');
        assert!(
            top.contains(m),
            "docs/architecture.md has no row for src/{m}"
        );
    }
    assert!(
        bad.is_empty(),
        "uses the table does not allow:\n{}",
        bad.join("\n")
    );
}

#[test]
fn no_folder_has_an_import_circle_among_its_files() {
    // Module path (folder, file stem) → the siblings it names through `super::`.
    let src = root().join("src");
    let mut graph: BTreeMap<(PathBuf, String), BTreeSet<String>> = BTreeMap::new();
    for f in files(&src) {
        let dir = f.parent().unwrap().to_path_buf();
        let stem = f.file_stem().unwrap().to_string_lossy().to_string();
        if stem == "mod" || stem == "lib" || stem == "main" {
            continue;
        }
        let siblings: BTreeSet<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| {
                let p = e.unwrap().path();
                let s = p.file_stem()?.to_string_lossy().to_string();
                (s != stem
                    && s != "mod"
                    && (p.is_dir() || p.extension().is_some_and(|x| x == "rs")))
                .then_some(s)
            })
            .collect();
        // A name the folder's mod.rs re-exports stands for the file it comes from.
        let exports = reexports(&dir, &siblings);
        let used: BTreeSet<String> = paths_after(&code(&f), "super")
            .into_iter()
            .filter_map(|n| {
                if siblings.contains(&n) {
                    Some(n)
                } else {
                    exports.get(&n).cloned()
                }
            })
            .filter(|n| *n != stem)
            .collect();
        graph.insert((dir, stem), used);
    }
    // Depth-first search for a path back to the start.
    let mut circles = Vec::new();
    for (dir, start) in graph.keys() {
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        while let Some((at, path)) = stack.pop() {
            for next in graph.get(&(dir.clone(), at.clone())).into_iter().flatten() {
                if next == start {
                    circles.push(format!(
                        "{}: {} -> {start}",
                        dir.strip_prefix(&src).unwrap().display(),
                        path.join(" -> ")
                    ));
                } else if !path.contains(next) {
                    let mut p = path.clone();
                    p.push(next.clone());
                    stack.push((next.clone(), p));
                }
            }
        }
    }
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

/// The public modules, from `src/lib.rs` down its `pub mod` declarations.
fn public_modules(file: &Path, prefix: &str, out: &mut Vec<String>) {
    let text = std::fs::read_to_string(file).unwrap();
    let dir = if file.ends_with("lib.rs") || file.ends_with("mod.rs") {
        file.parent().unwrap().to_path_buf()
    } else {
        file.with_extension("")
    };
    for line in text.lines() {
        let Some(rest) = line.strip_prefix("pub mod ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let path = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}::{name}")
        };
        out.push(path.clone());
        for child in [
            dir.join(format!("{name}.rs")),
            dir.join(&name).join("mod.rs"),
        ] {
            if child.is_file() {
                public_modules(&child, &path, out);
            }
        }
    }
}

/// The API `src/lib.rs` describes is the API there is: every public module
/// is named (as `` `path` ``) in its crate documentation, so a module made
/// public in passing shows up here.
#[test]
fn every_public_module_is_named_in_the_crate_docs() {
    let lib = root().join("src/lib.rs");
    let mut modules = Vec::new();
    public_modules(&lib, "", &mut modules);
    assert!(modules.len() > 10, "found only {modules:?}");
    let docs: String = std::fs::read_to_string(&lib)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .collect::<Vec<_>>()
        .join(" ");
    let named: BTreeSet<&str> = docs.split('`').skip(1).step_by(2).collect();
    let missing: Vec<&String> = modules
        .iter()
        .filter(|m| !named.contains(m.as_str()) && !named.contains(format!("mod@{m}").as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "public modules src/lib.rs does not name: {missing:?}"
    );
}

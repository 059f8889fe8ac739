//! The shape of the code, checked (as rust-analyzer's xtask tidy test does):
//! `cargo xtask` stays a thin CLI over the library crates, every library
//! crate opens with its documentation, the training and agent crates keep
//! small files, and no crate's modules import each other in a circle
//! (forefly-train's `data/` and `fit/` never name `run/`).

use std::collections::{BTreeMap, BTreeSet};

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace root")
        .to_path_buf()
}

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("readable folder").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The lines before `#[cfg(test)]`: the code a command runs.
fn code(text: &str) -> &str {
    text.find("#[cfg(test)]").map_or(text, |i| &text[..i])
}

#[test]
fn xtask_files_stay_small_and_train_rs_stays_a_thin_cli() {
    let src = root().join("xtask/src");
    for f in rust_files(&src) {
        let lines = std::fs::read_to_string(&f).expect("utf-8").lines().count();
        let limit = if f.ends_with("train.rs") { 250 } else { 400 };
        assert!(
            lines <= limit,
            "{} has {lines} lines (limit {limit}): move logic into a library crate",
            f.display()
        );
    }
}

#[test]
fn command_modules_use_only_cli_chart_and_the_libraries() {
    let src = root().join("xtask/src");
    let shared = ["main.rs", "cli.rs", "chart.rs"];
    for f in rust_files(&src) {
        let rel = f.strip_prefix(&src).expect("under src");
        let name = rel.to_string_lossy().replace('\\', "/");
        if shared.contains(&name.as_str()) || name.starts_with("cli/") {
            continue;
        }
        let text = std::fs::read_to_string(&f).expect("utf-8");
        for (i, line) in code(&text).lines().enumerate() {
            let mut rest = line;
            while let Some(at) = rest.find("crate::") {
                let after = &rest[at + "crate::".len()..];
                let module: String = after
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                assert!(
                    module == "cli" || module == "chart",
                    "{name}:{}: uses crate::{module}; a command may use only cli, chart and library crates",
                    i + 1
                );
                rest = after;
            }
            assert!(
                !line.trim_start().starts_with("use super::") && !line.contains("super::super"),
                "{name}:{}: reaches into another module",
                i + 1
            );
        }
    }
}

#[test]
fn every_library_crate_opens_with_crate_docs() {
    let crates = root().join("crates");
    let mut seen = 0;
    for e in std::fs::read_dir(&crates).expect("crates/").flatten() {
        let lib = e.path().join("src/lib.rs");
        if !lib.is_file() {
            continue;
        }
        seen += 1;
        let text = std::fs::read_to_string(&lib).expect("utf-8");
        assert!(
            text.trim_start().starts_with("//!") || text.trim_start().starts_with("#![doc"),
            "{} does not open with crate docs (//!)",
            lib.display()
        );
    }
    assert!(seen >= 9, "found {seen} library crates");
}

/// The module path of `rel` (a file under a crate's `src/`): `a/b.rs` and
/// `a/b/mod.rs` are `[a, b]`; `lib.rs` and `main.rs` the root `[]`.
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The code lines of `text` (before `#[cfg(test)]`, comments left out).
fn code_lines(text: &str) -> Vec<&str> {
    code(text)
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect()
}

/// Every path `crate::a::b::C` / `super::x` / `use crate::{a::x, b}` that
/// `lines` name, as segments from the crate root.
fn named_paths(lines: &[&str], here: &[String]) -> Vec<Vec<String>> {
    let text = lines.join("\n");
    let ident = |s: &str| -> Vec<String> {
        let mut out = Vec::new();
        let mut rest = s;
        loop {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if name.is_empty() {
                break;
            }
            rest = &rest[name.len()..];
            out.push(name);
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        out
    };
    let mut out = Vec::new();
    for (prefix, base) in [
        ("crate::", Vec::new()),
        ("super::", here[..here.len().saturating_sub(1)].to_vec()),
    ] {
        let mut rest = text.as_str();
        while let Some(at) = rest.find(prefix) {
            let before = rest[..at].chars().last();
            rest = &rest[at + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            if let Some(group) = rest.strip_prefix('{') {
                // `use crate::{a::x, b::{y, z}}`: the first segment of each item.
                let mut depth = 0usize;
                let mut item_start = true;
                for (i, c) in group.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => item_start = true,
                        c if item_start && depth == 0 && !c.is_whitespace() => {
                            let mut p = base.clone();
                            p.extend(ident(&group[i..]));
                            out.push(p);
                            item_start = false;
                        }
                        _ => {}
                    }
                }
            } else {
                let mut p = base.clone();
                p.extend(ident(rest));
                out.push(p);
            }
        }
    }
    out
}

/// `pub use a::b::{X, Y};` lines of a root or folder module: name -> path.
fn reexports(lines: &[&str], here: &[String]) -> BTreeMap<String, Vec<String>> {
    let text = lines.join(" ");
    let mut out = BTreeMap::new();
    for stmt in text.split(';') {
        let Some(at) = stmt.find("pub use ") else {
            continue;
        };
        let path = stmt[at + "pub use ".len()..].trim();
        let (stem, names) = match path.split_once("::{") {
            Some((stem, names)) => (stem, names.trim_end_matches('}').to_owned()),
            None => match path.rsplit_once("::") {
                Some((stem, name)) => (stem, name.to_owned()),
                None => continue,
            },
        };
        let mut base: Vec<String> = here.to_vec();
        for seg in stem.split("::") {
            match seg.trim() {
                "crate" => base.clear(),
                "self" => {}
                "super" => {
                    base.pop();
                }
                s => base.push(s.to_owned()),
            }
        }
        for name in names.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            let mut p = base.clone();
            p.push(name.to_owned());
            out.insert(name.to_owned(), p);
        }
    }
    out
}

/// Each module of the crate at `src` and the modules its code names
/// (re-exports through a root or folder module followed to their file).
fn module_graph(src: &Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let files: Vec<(Vec<String>, String)> = rust_files(src)
        .into_iter()
        .map(|f| {
            let rel = f.strip_prefix(src).expect("under src").to_path_buf();
            (module_of(&rel), std::fs::read_to_string(&f).expect("utf-8"))
        })
        .collect();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|(m, _)| m.clone()).collect();
    let mut exports: BTreeMap<Vec<String>, BTreeMap<String, Vec<String>>> = BTreeMap::new();
    for (m, text) in &files {
        exports.insert(m.clone(), reexports(&code_lines(text), m));
    }
    // The file a path lands in: its longest module prefix, through re-exports.
    let resolve = |path: &[String]| -> Option<Vec<String>> {
        let mut path = path.to_vec();
        for _ in 0..8 {
            let k = (0..=path.len())
                .rev()
                .find(|&k| modules.contains(&path[..k]))?;
            let module = path[..k].to_vec();
            match path.get(k).and_then(|n| exports.get(&module)?.get(n)) {
                Some(target) if k < path.len() => {
                    let mut next = target.clone();
                    next.extend(path[k + 1..].iter().cloned());
                    if next == path {
                        return Some(module);
                    }
                    path = next;
                }
                _ => return Some(module),
            }
        }
        None
    };
    let mut graph = BTreeMap::new();
    for (m, text) in &files {
        let lines = code_lines(text);
        let mut edges = BTreeSet::new();
        for p in named_paths(&lines, m) {
            if let Some(target) = resolve(&p) {
                // A module's own children (its `mod` tree) are not imports.
                if target != *m && !target.starts_with(m) {
                    edges.insert(target);
                }
            }
        }
        graph.insert(m.clone(), edges);
    }
    graph
}

/// A circle in `graph`, if there is one.
fn circle(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Option<Vec<Vec<String>>> {
    fn visit(
        node: &Vec<String>,
        graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<Vec<String>>> {
        state.insert(node.clone(), 1);
        stack.push(node.clone());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next) {
                Some(1) => {
                    let at = stack.iter().position(|n| n == next).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(next.clone());
                    return Some(c);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        state.insert(node.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if !state.contains_key(node)
            && let Some(c) = visit(node, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

fn every_crate_src() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(root().join("crates"))
        .expect("crates/")
        .flatten()
        .map(|e| e.path().join("src"))
        .filter(|p| p.is_dir())
        .collect();
    out.push(root().join("xtask/src"));
    out.push(root().join("benches/src"));
    out.retain(|p| p.is_dir());
    out.sort();
    out
}

#[test]
fn no_crate_has_an_import_circle() {
    let srcs = every_crate_src();
    assert!(srcs.len() >= 11, "found {} crates", srcs.len());
    let mut found = Vec::new();
    for src in srcs {
        if let Some(c) = circle(&module_graph(&src)) {
            let names: Vec<String> = c
                .iter()
                .map(|m| format!("crate::{}", m.join("::")))
                .collect();
            found.push(format!("{}: {}", src.display(), names.join(" -> ")));
        }
    }
    assert!(
        found.is_empty(),
        "modules that import each other in a circle:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_import_graph_sees_circles_and_re_exports() {
    // The checker itself, on a made-up crate: `a` names `b` through the
    // root's re-export, `b` names `a` directly.
    let dir = tempfile::tempdir().expect("scratch");
    let src = dir.path();
    std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\npub use b::B;\n").expect("write");
    std::fs::write(src.join("a.rs"), "use crate::B;\npub struct A;\n").expect("write");
    std::fs::write(src.join("b.rs"), "pub struct B(crate::a::A);\n").expect("write");
    let graph = module_graph(src);
    assert_eq!(
        graph[&vec!["a".to_owned()]],
        BTreeSet::from([vec!["b".to_owned()]])
    );
    assert!(circle(&graph).is_some());
    std::fs::write(
        src.join("b.rs"),
        "// crate::a::A in a comment\npub struct B;\n",
    )
    .expect("write");
    assert_eq!(circle(&module_graph(src)), None);
}

#[test]
fn train_and_agent_files_stay_under_450_lines() {
    for krate in ["crates/forefly-train/src", "crates/forefly-agent/src"] {
        for f in rust_files(&root().join(krate)) {
            let lines = std::fs::read_to_string(&f).expect("utf-8").lines().count();
            assert!(
                lines <= 450,
                "{} has {lines} lines (limit 450): split it",
                f.display()
            );
        }
    }
}

#[test]
fn train_data_and_fit_never_name_run() {
    let src = root().join("crates/forefly-train/src");
    let graph = module_graph(&src);
    let lib = std::fs::read_to_string(src.join("lib.rs")).expect("lib.rs");
    let reexported = reexports(&code_lines(&lib), &[]);
    for (module, edges) in &graph {
        let Some(folder) = module.first().filter(|f| *f == "data" || *f == "fit") else {
            continue;
        };
        for e in edges {
            assert!(
                e.first().is_none_or(|f| f != "run"),
                "crate::{} imports crate::{}: {folder}/ may not name run/",
                module.join("::"),
                e.join("::")
            );
            if folder == "data" {
                assert!(
                    e.first().is_none_or(|f| f != "fit"),
                    "crate::{} imports crate::{}: data/ may not name fit/",
                    module.join("::"),
                    e.join("::")
                );
            }
        }
    }
    // Sanity: the graph saw the folders and their re-exports.
    assert!(graph.contains_key(&vec!["run".to_owned(), "base".to_owned()]));
    assert_eq!(reexported["Run"], vec!["run", "base", "Run"]);
}

#[test]
fn the_agent_crate_does_not_depend_on_training() {
    // A user flying a checkpoint builds no optimizer, run folder or DAgger.
    let manifest = std::fs::read_to_string(root().join("crates/forefly-agent/Cargo.toml"))
        .expect("forefly-agent's Cargo.toml");
    assert!(
        !manifest.contains("forefly-train"),
        "crates/forefly-agent/Cargo.toml names forefly-train"
    );
    assert!(manifest.contains("forefly-model.workspace = true"));
}

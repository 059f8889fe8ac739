//! The shape of the code, checked (as rust-analyzer's xtask tidy test does):
//! `cargo xtask` stays a thin CLI over the library crates, and every library
//! crate opens with its documentation.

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

//! Criterion benchmarks across the forefly-rs crates; see `benches/` and
//! `docs/perf.md`. Run with `cargo bench -p forefly-benches`.

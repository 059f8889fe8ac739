//! `cargo xtask <command>`: the commands forefly-rs users run.
//!
//! A thin CLI over the library crates: one module per command, using only
//! `cli` (what commands share) and `chart` (pictures) besides the libraries,
//! never another command's module. Results go to stdout (JSON or a Markdown
//! table) and nothing else does; logs and errors go to stderr.

// The doc comments of the argument structs are the commands' `--help` text
// (clap), where `<preset>` is a placeholder, not an HTML tag.
#![allow(rustdoc::invalid_html_tags)]

mod ablate;
mod anchors;
mod bench_metrics;
mod bench_model;
mod bench_step;
mod chart;
mod cli;
mod eval;
mod gen_data;
mod llm_logits;
mod memory_trace;
mod plot;
mod render;
mod report;
mod serve;
mod signals;
mod train;
mod train_tokenizer;
mod validate;

use clap::{Parser, Subcommand};

/// mimalloc instead of glibc's malloc: a training step allocates and frees
/// megabyte buffers op after op, and glibc hands them back to the kernel, so
/// every next op faults its pages in again (docs/perf.md). Not in the unit
/// tests, which count their allocations with the allocator below.
#[cfg(not(test))]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// The unit tests fuzz the trajectory parser with the allocation bound checked.
#[cfg(test)]
#[global_allocator]
static ALLOC: forefly_testkit::fuzz::PeakAlloc = forefly_testkit::fuzz::PeakAlloc;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "forefly-rs commands", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Route-critical anchors and next-anchor targets of one trajectory.
    Anchors(anchors::Args),
    /// Recent and route memory indices after every step (Algorithm 1).
    MemoryTrace(memory_trace::Args),
    /// NE/SR/OSR/SPL table of evaluated episodes (JSONL).
    BenchMetrics(bench_metrics::Args),
    /// Forward and train-step throughput of the model presets vs PyTorch CPU.
    BenchModel(bench_model::Args),
    /// Wall time of one closed-loop step (world, five views, ψ, model) of one episode.
    BenchStep(bench_step::Args),
    /// Closed-loop evaluation of a trained ForeFly checkpoint, or of a
    /// baseline policy, in the built-in world.
    Eval(eval::Args),
    /// Rewrites the generated tables of docs/ from the reference runs in docs/runs/.
    Report(report::Args),
    /// Five views of one step as PNG and a bird's-eye map with the route's anchors.
    Render(render::Args),
    /// Expert demonstrations with rendered views, as a dataset folder.
    GenData(gen_data::Args),
    /// Logits of a Hugging Face Llama checkpoint for a token sequence (JSON).
    LlmLogits(llm_logits::Args),
    /// Trains and evaluates the ablation variants of Tables 3 and 5 on the same data and seed.
    Ablate(ablate::Args),
    /// Bird's-eye PNGs of executed vs ground-truth trajectories.
    Plot(plot::Args),
    /// Serves this machine's device to trainers elsewhere (`train --devices ws://HOST:PORT`; feature `remote`).
    Serve(serve::Args),
    /// Trains ForeFly on the built-in world (both stages, DAgger) and evaluates it closed loop.
    Train(train::Args),
    /// Trains the built-in instruction tokenizer (byte-level BPE) on the world's instructions.
    TrainTokenizer(train_tokenizer::Args),
    /// Checks a dataset folder (gen-data or TravelUAV) as the loaders read it: every problem with file, field and index.
    Validate(validate::Args),
}

/// Keeps the memory mimalloc has taken from the kernel instead of purging
/// unused pages after a second: a closed-loop step allocates and frees the
/// same ~80 MB of tensors (the detector's pixel rows) every ~100 ms, and each
/// purge made the next steps fault those pages in again and the kernel zero
/// them (an evaluation flight of 32 episodes: 114,958 page faults, 750 with
/// this, 3-6 % less CPU time; its peak resident memory 384 -> 438 MB, the
/// pages being kept until exit; docs/history/36). Not in the unit tests,
/// whose allocator is not mimalloc.
#[cfg(not(test))]
fn keep_allocator_pages() {
    /// mimalloc's `mi_option_purge_delay` (its `mi_option_e`, the same index
    /// in mimalloc 2 and 3; libmimalloc-sys does not export it).
    const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;
    #[allow(unsafe_code)]
    // SAFETY: `mi_option_set` takes an option index and a value, both plain
    // integers; it is not thread safe, and this runs first in `main`,
    // before any thread is started.
    unsafe {
        libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1);
    }
}

fn main() -> std::process::ExitCode {
    #[cfg(not(test))]
    keep_allocator_pages();
    let cli = Cli::parse();
    if let Err(e) = signals::install() {
        eprintln!("warning: SIGINT / SIGTERM will end the process at once: {e}");
    }
    let result = match cli.command {
        Command::Anchors(a) => anchors::run(&a),
        Command::MemoryTrace(a) => memory_trace::run(&a),
        Command::BenchMetrics(a) => bench_metrics::run(&a),
        Command::BenchModel(a) => bench_model::run(&a),
        Command::BenchStep(a) => bench_step::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Report(a) => report::run(&a),
        Command::GenData(a) => gen_data::run(&a),
        Command::LlmLogits(a) => llm_logits::run(&a),
        Command::TrainTokenizer(a) => train_tokenizer::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Serve(a) => serve::run(&a),
        Command::Ablate(a) => ablate::run(&a),
        Command::Validate(a) => validate::run(&a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            match signals::received() {
                Some(sig) => std::process::ExitCode::from(signals::exit_code(sig)),
                None => std::process::ExitCode::FAILURE,
            }
        }
    }
}

/// The error and its causes joined by `: `, leaving out a cause whose text
/// the message already holds (the library errors print their I/O cause in
/// their own message and also return it as their `source`).
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

//! `cargo xtask memory-trace --input F`: the recent and route memory indices
//! after every step of Algorithm 1, with the frame index itself as payload.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Result;
use forefly_memory::{DualMemory, FrameTokens, MemoryConfig};
use serde_json::json;

use crate::cli::{AnchorArgs, read_positions};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// JSON file `{"positions": [[x, y, z], ...]}`, metres.
    #[arg(long)]
    input: PathBuf,
    /// Recent window R, frames.
    #[arg(long, default_value_t = 5)]
    recent: usize,
    #[command(flatten)]
    anchor: AnchorArgs,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let positions = read_positions(&args.input)?;
    let mut mem = DualMemory::new(MemoryConfig {
        recent_frames: args.recent,
        local_tokens: 0,
        anchors: args.anchor.config()?,
    })?;
    // Written as it goes: the route memory of a long trajectory makes the
    // output quadratic in its length, far larger than anything held here.
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    out.write_all(b"{\"steps\":[")?;
    let mut max_retained = 0;
    for (t, p) in positions.iter().enumerate() {
        mem.push(*p, FrameTokens::new(t, Vec::new()))?;
        max_retained = max_retained.max(mem.retained_frames());
        let recent: Vec<usize> = mem.recent().map(|(_, f)| f.global).collect();
        let route: Vec<usize> = mem.route().map(|(_, g)| *g).collect();
        if t > 0 {
            out.write_all(b",")?;
        }
        serde_json::to_writer(&mut out, &json!({"t": t, "recent": recent, "route": route}))?;
    }
    out.write_all(b"]}\n")?;
    out.flush()?;
    eprintln!(
        "{} steps; at most {max_retained} frames retained",
        positions.len()
    );
    Ok(())
}

//! `cargo xtask anchors --input F`: the offline anchors of one trajectory as
//! JSON, `null` in `next_anchor`/`kappa` for the last state.

use std::path::PathBuf;

use anyhow::Result;
use forefly_anchors::route_anchors;
use serde_json::json;

use crate::cli::{AnchorArgs, read_positions};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// JSON file `{"positions": [[x, y, z], ...]}`, metres.
    #[arg(long)]
    input: PathBuf,
    #[command(flatten)]
    anchor: AnchorArgs,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let positions = read_positions(&args.input)?;
    let r = route_anchors(&positions, &args.anchor.config()?)?;
    eprintln!(
        "{} states: {} turns, {} coverage anchors, {} anchors",
        r.len(),
        r.turns().len(),
        r.coverage().len(),
        r.anchors().len()
    );
    let out = json!({
        "turns": r.turns(),
        "events": r.events(),
        "coverage": r.coverage(),
        "anchors": r.anchors(),
        "next_anchor": r.next_anchors(),
        "kappa": r.kappas(),
    });
    println!("{out}");
    Ok(())
}

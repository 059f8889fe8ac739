//! `cargo xtask plot --episodes F.jsonl --out DIR`: a bird's-eye PNG per
//! episode (the paper's qualitative figure): the ground-truth route, the
//! executed trajectory (blue when the episode succeeded, red otherwise), the
//! 20 m success ring and the start, over the built-in city the episode id
//! names (`<split>-<map seed>-<index>`); episodes of other worlds are drawn on
//! a blank square around their paths.

use std::path::PathBuf;

use anyhow::{Context, Result};
use forefly_metrics::{Episode, Protocol, read_episodes};
use forefly_sim::{PlannerConfig, World, parse_episode_id, write_rgb_png};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::chart::draw_city;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Episodes (JSONL, bench-metrics format).
    #[arg(long)]
    episodes: PathBuf,
    /// Output folder (one `<id>.png` per episode).
    #[arg(long)]
    out: PathBuf,
    /// Plot at most this many episodes (in file order).
    #[arg(long, default_value_t = 50)]
    limit: usize,
    /// Image side, pixels.
    #[arg(long, default_value_t = 640)]
    size: u32,
}

/// The built-in world an episode id names, if it names one.
fn world_of(e: &Episode) -> Option<World> {
    let (split, seed, _) = parse_episode_id(&e.id)?;
    World::for_split(split, seed, &PlannerConfig::default()).ok()
}

fn draw(
    e: &Episode,
    success: bool,
    size: u32,
    buf: &mut [u8],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, (size, size)).into_drawing_area();
    root.fill(&WHITE)?;
    let (area, lo, hi) = match world_of(e) {
        Some(w) => draw_city(&root, &w.city, size)?,
        None => {
            let pts = e.gt_path.iter().chain(&e.path);
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for p in pts {
                lo = lo.min(p.x.min(p.y));
                hi = hi.max(p.x.max(p.y));
            }
            let (lo, hi) = (lo - 30.0, hi + 30.0);
            let area = root.apply_coord_spec(Cartesian2d::<RangedCoordf64, RangedCoordf64>::new(
                lo..hi,
                lo..hi,
                (0..size as i32, size as i32..0),
            ));
            (area, lo, hi)
        }
    };
    let ring = (Protocol::default().success_radius_m / (hi - lo) * f64::from(size)) as i32;
    area.draw(&Circle::new(
        (e.target.x, e.target.y),
        ring,
        ShapeStyle::from(&MAGENTA).stroke_width(2),
    ))?;
    let line =
        |path: &[forefly_metrics::Point3<f64>]| path.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>();
    area.draw(&PathElement::new(line(&e.gt_path), GREEN.stroke_width(3)))?;
    let executed = if success { BLUE } else { RED };
    area.draw(&PathElement::new(line(&e.path), executed.stroke_width(3)))?;
    if let Some(s) = e.path.first() {
        area.draw(&Circle::new((s.x, s.y), 6, BLACK.filled()))?;
    }
    if let Some(f) = e.path.last() {
        area.draw(&Cross::new((f.x, f.y), 6, executed.stroke_width(3)))?;
    }
    root.present()?;
    Ok(())
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let file = std::fs::File::open(&args.episodes)
        .with_context(|| format!("opening {}", args.episodes.display()))?;
    let episodes = read_episodes(std::io::BufReader::new(file))
        .with_context(|| format!("reading {}", args.episodes.display()))?;
    std::fs::create_dir_all(&args.out)?;
    let protocol = Protocol::default();
    let mut written = 0;
    for (_, e) in episodes.iter().take(args.limit) {
        let success = protocol.evaluate(e)?.success;
        let mut buf = vec![255u8; (3 * args.size * args.size) as usize];
        draw(e, success, args.size, &mut buf)
            .map_err(|err| anyhow::anyhow!("drawing episode {}: {err}", e.id))?;
        let name: String =
            e.id.chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
        write_rgb_png(
            &args.out.join(format!("{name}.png")),
            args.size as usize,
            args.size as usize,
            &buf,
        )?;
        written += 1;
    }
    eprintln!("{written} plots in {}", args.out.display());
    println!(
        "{}",
        serde_json::json!({"plots": written, "out": args.out.display().to_string()})
    );
    Ok(())
}

//! `cargo xtask plot --episodes F.jsonl --out DIR`: a bird's-eye PNG per
//! episode (the paper's qualitative figure): the ground-truth route, the
//! executed trajectory (blue when the episode succeeded, red otherwise), the
//! 20 m success ring and the start, over the built-in city the episode id
//! names (`<split>-<map seed>-<index>`); episodes of other worlds are drawn on
//! a blank square around their paths.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forefly_metrics::{Episode, Protocol, read_episodes};
use forefly_sim::{PlannerConfig, World, parse_episode_id, write_rgb_png};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::chart::draw_city;
use crate::cli::check_picture_side;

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

/// The file name (without `.png`) of an episode id: the id itself where it
/// is made of ASCII letters, digits, `-` and `_`; otherwise those kept, the
/// others replaced by `_`, and the id's FNV-1a hash appended, so that ids
/// which differ only in the replaced characters (`a/b`, `a?b`, `a_b`) get
/// different files.
fn file_name(id: &str) -> String {
    let keep = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
    if !id.is_empty() && id.chars().all(keep) {
        return id.to_string();
    }
    let safe: String = id.chars().map(|c| if keep(c) { c } else { '_' }).collect();
    let hash = id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{safe}-{hash:016x}")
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
    let (file, _) = forefly_metrics::open_regular(&args.episodes)
        .with_context(|| format!("opening {}", args.episodes.display()))?;
    let episodes = read_episodes(std::io::BufReader::new(file))
        .with_context(|| format!("reading {}", args.episodes.display()))?;
    check_picture_side("--size", args.size)?;
    if args.out.exists() && !args.out.is_dir() {
        bail!(
            "--out {} is a file: plot writes one PNG per episode into a folder",
            args.out.display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let protocol = Protocol::default();
    let mut written = 0;
    let mut names: HashMap<String, (usize, &str)> = HashMap::new();
    for (line, e) in episodes.iter().take(args.limit) {
        let name = file_name(&e.id);
        if let Some((first, id)) = names.insert(name.clone(), (*line, &e.id)) {
            bail!(
                "{}: episodes on lines {first} and {line} (ids {id:?} and {:?}) would both be plotted to {name}.png: ids must be unique",
                args.episodes.display(),
                e.id
            );
        }
        let success = protocol.evaluate(e)?.success;
        let mut buf = vec![255u8; (3 * args.size * args.size) as usize];
        draw(e, success, args.size, &mut buf)
            .map_err(|err| anyhow::anyhow!("drawing episode {}: {err}", e.id))?;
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

#[cfg(test)]
mod tests {
    use super::file_name;

    #[test]
    fn ids_that_differ_get_different_files() {
        assert_eq!(file_name("seen-0003-1000002"), "seen-0003-1000002");
        assert_eq!(file_name("a_b"), "a_b");
        let (slash, query) = (file_name("a/b"), file_name("a?b"));
        assert!(
            slash.starts_with("a_b-") && query.starts_with("a_b-"),
            "{slash} {query}"
        );
        assert_ne!(slash, query);
        assert_ne!(slash, "a_b");
        assert!(file_name("").starts_with('-'));
        assert!(file_name("../x").starts_with("___x-"));
    }
}

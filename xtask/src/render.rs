//! `cargo xtask render`: the five views of one step as PNG (RGB and depth),
//! and a bird's-eye map of the world with the expert route and its anchors
//! as in the paper's anchor figure: start green, end black, turning anchors
//! red stars, coverage anchors yellow diamonds, the route coloured by
//! distance from the start (blue near, red far).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use forefly_anchors::{AnchorConfig, route_anchors};
use forefly_sim::{
    CameraConfig, City, EpisodeSpec, Pose, Purpose, Renderer, View, WorldCache, write_rgb_png,
};
use nalgebra::Point3;
use plotters::prelude::*;
use serde_json::json;

use crate::chart::{Area, draw_city};
use crate::cli::{check_picture_side, parse_splits};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Split of the episode.
    #[arg(long, default_value = "seen")]
    split: String,
    /// Index of the evaluation episode within the split.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Step of the expert route to render the views at.
    #[arg(long, default_value_t = 0)]
    step: usize,
    /// View resolution, pixels (the agent's and gen-data's is 48).
    #[arg(long, default_value_t = 48)]
    size: usize,
    /// Map resolution, pixels.
    #[arg(long, default_value_t = 800)]
    map_size: u32,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    check_picture_side("--map-size", args.map_size)?;
    let split = *parse_splits(&args.split)?.first().context("one split")?;
    let (world, spec) = WorldCache::default().episode(split, Purpose::Eval, args.episode)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;

    let pose = pose_at(&spec, args.step);
    let renderer = Renderer::new(CameraConfig {
        width: args.size,
        height: args.size,
        ..CameraConfig::default()
    })?;
    let mut files = Vec::new();
    for view in View::ALL {
        let img = renderer.render(&world.city, &world.scene, &pose, view);
        let rgb = args.out.join(format!("{}.png", view.as_str()));
        let depth = args.out.join(format!("{}_depth.png", view.as_str()));
        img.write_png(&rgb)?;
        img.write_depth_png(&depth, renderer.config().max_depth_m as f32)?;
        files.push(rgb);
        files.push(depth);
    }
    let map_png = args.out.join("map.png");
    draw_map(&world.city, &spec, &pose, args.map_size, &map_png)?;
    files.push(map_png);
    eprintln!("{}: {}", spec.id, spec.instruction);
    let out = json!({
        "id": spec.id,
        "instruction": spec.instruction,
        "target": spec.target.description,
        "step": args.step.min(spec.gt_path.len() - 1),
        "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
    });
    println!("{out}");
    Ok(())
}

/// The pose at `step` of the ground-truth route, yaw along the motion.
fn pose_at(spec: &EpisodeSpec, step: usize) -> Pose {
    let poses = spec.route_poses();
    poses[step.min(poses.len() - 1)]
}

fn star(x: f64, y: f64, r: f64) -> Vec<(f64, f64)> {
    (0..10)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 5.0;
            let rr = if k % 2 == 0 { r } else { r * 0.45 };
            (x + rr * a.cos(), y + rr * a.sin())
        })
        .collect()
}

fn draw_map(city: &City, spec: &EpisodeSpec, pose: &Pose, size: u32, path: &Path) -> Result<()> {
    let mut buf = vec![255u8; 3 * (size * size) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (size, size)).into_drawing_area();
        draw(&root, city, spec, pose, size).map_err(|e| anyhow::anyhow!("drawing the map: {e}"))?;
        root.present()
            .map_err(|e| anyhow::anyhow!("drawing the map: {e}"))?;
    }
    write_rgb_png(path, size as usize, size as usize, &buf)?;
    Ok(())
}

fn draw(
    root: &Area<'_>,
    city: &City,
    spec: &EpisodeSpec,
    pose: &Pose,
    size: u32,
) -> Result<(), Box<dyn std::error::Error>> {
    let (area, lo, hi) = draw_city(root, city, size)?;
    // Target ring.
    let t = spec.target.position;
    let ring = (20.0 / (hi - lo) * f64::from(size)) as i32;
    area.draw(&Circle::new(
        (t.x, t.y),
        ring,
        ShapeStyle::from(&MAGENTA).stroke_width(2),
    ))?;
    // Route coloured by distance from the start.
    let route: &[Point3<f64>] = &spec.gt_path;
    let far = route
        .iter()
        .map(|p| (p - route[0]).norm())
        .fold(1e-9, f64::max);
    for w in route.windows(2) {
        let k = (w[0] - route[0]).norm() / far;
        let c = RGBColor((255.0 * k) as u8, 60, (255.0 * (1.0 - k)) as u8);
        area.draw(&PathElement::new(
            vec![(w[0].x, w[0].y), (w[1].x, w[1].y)],
            c.stroke_width(3),
        ))?;
    }
    // Anchors of the ground-truth route (appendix A.1).
    let anchors = route_anchors(route, &AnchorConfig::default())?;
    let m = (hi - lo) / f64::from(size);
    for &j in anchors.coverage() {
        let (x, y) = (route[j].x, route[j].y);
        let r = 6.0 * m;
        area.draw(&Polygon::new(
            vec![(x, y + r), (x + r, y), (x, y - r), (x - r, y)],
            RGBColor(245, 210, 20).filled(),
        ))?;
    }
    for &j in anchors.turns() {
        area.draw(&Polygon::new(
            star(route[j].x, route[j].y, 9.0 * m),
            RED.filled(),
        ))?;
    }
    let (s, e) = (route[0], route[route.len() - 1]);
    area.draw(&Circle::new((s.x, s.y), 7, GREEN.filled()))?;
    area.draw(&Circle::new((e.x, e.y), 7, BLACK.filled()))?;
    // The rendered pose and its heading.
    let p = pose.position;
    let h = (
        p.x + 15.0 * pose.yaw_rad.cos(),
        p.y + 15.0 * pose.yaw_rad.sin(),
    );
    area.draw(&PathElement::new(
        vec![(p.x, p.y), h],
        WHITE.stroke_width(3),
    ))?;
    area.draw(&Circle::new((p.x, p.y), 5, WHITE.filled()))?;
    Ok(())
}

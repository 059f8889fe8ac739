//! What the pictures share: the bundled font, the loss curves of a run and
//! the city drawn from above.

use std::path::Path;

use anyhow::Result;
use forefly_sim::{City, SemanticClass, Solid};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use serde_json::Value;

/// DejaVu Sans (its licence is in `xtask/assets/DejaVuSans-LICENSE`), the
/// font of the plots' text: plotters' bitmap backend draws no text without one.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers [`FONT`] as plotters' `sans-serif` (idempotent).
pub(crate) fn register_font() -> Result<()> {
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the bundled font does not load"))
}

/// A loss curve per phase, against the run's global step.
pub(crate) fn plot_losses(log: &Path, png: &Path) -> Result<()> {
    register_font()?;
    let text = std::fs::read_to_string(log)?;
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut x = 0.0;
    for v in text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
    {
        let (Some(phase), Some(loss)) = (v["phase"].as_str(), v["loss"].as_f64()) else {
            continue;
        };
        if series.last().is_none_or(|(p, _)| p != phase) {
            series.push((phase.to_string(), Vec::new()));
        }
        if let Some((_, pts)) = series.last_mut() {
            pts.push((x, loss));
        }
        x += 1.0;
    }
    let ymax = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold(1e-3, f64::max);
    let (w, h) = (900u32, 500u32);
    let mut buf = vec![255u8; (3 * w * h) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
            let mut chart = ChartBuilder::on(&root)
                .margin(20)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..x.max(1.0), 0.0..ymax * 1.05)?;
            chart
                .configure_mesh()
                .x_desc("step (all phases)")
                .y_desc("L = L_W + L_A")
                .draw()?;
            let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
            for (k, (name, pts)) in series.iter().enumerate() {
                let c = colours[k % colours.len()];
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c))?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
    }
    forefly_sim::write_rgb_png(png, w as usize, h as usize, &buf)?;
    Ok(())
}

/// A plotters colour of an RGB triple.
pub(crate) fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// The city seen from above, north up: ground classes on a 4 m raster and
/// every object (darker when taller); returns the metric area and its bounds.
pub(crate) fn draw_city<'a>(
    root: &Area<'a>,
    city: &City,
    size: u32,
) -> Result<(MapArea<'a>, f64, f64), Box<dyn std::error::Error>> {
    let pad = city.config.street_m;
    let lo = -pad;
    let hi = city.config.size_m + pad;
    // North (+y) up: the pixel range of y runs bottom to top.
    let area = root.apply_coord_spec(Cartesian2d::<RangedCoordf64, RangedCoordf64>::new(
        lo..hi,
        lo..hi,
        (0..size as i32, size as i32..0),
    ));
    // Ground classes on a 4 m raster.
    let cell = 4.0;
    let n = ((hi - lo) / cell).ceil() as usize;
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (lo + i as f64 * cell, lo + j as f64 * cell);
            let c = city
                .ground_class(x + cell / 2.0, y + cell / 2.0)
                .base_colour();
            area.draw(&Rectangle::new(
                [(x, y), (x + cell, y + cell)],
                rgb(c).filled(),
            ))?;
        }
    }
    // Objects, darker when taller; landmarks in their own colour.
    for o in &city.objects {
        let (x, y) = (o.centre.x, o.centre.y);
        let colour = match o.class {
            SemanticClass::Building => {
                let k = 1.0 - (o.top_m() / 140.0).min(0.7);
                rgb(o.rgb.map(|c| (f64::from(c) * k) as u8))
            }
            _ => rgb(o.rgb),
        };
        match o.solid {
            Solid::Box { half } => area.draw(&Rectangle::new(
                [(x - half.x, y - half.y), (x + half.x, y + half.y)],
                colour.filled(),
            ))?,
            Solid::Cylinder { radius, .. } | Solid::Ball { radius } => {
                let px = (radius / (hi - lo) * f64::from(size)).max(1.0) as i32;
                area.draw(&Circle::new((x, y), px, colour.filled()))?
            }
        }
    }
    Ok((area, lo, hi))
}

/// A drawing area in metres.
pub(crate) type MapArea<'a> =
    DrawingArea<BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

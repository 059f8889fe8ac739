//! One rendered view: RGB, depth and per-pixel semantic class, with PNG
//! export so a person can look at what the agent sees.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::error::{Result, SimError};

/// A rendered view, row-major from the top-left pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `3 * width * height` bytes, RGB.
    pub rgb: Vec<u8>,
    /// Distance along each pixel's ray to the first hit, metres, clipped to the
    /// camera's maximum depth (the value for sky).
    pub depth_m: Vec<f32>,
    /// Semantic class id of each pixel ([`crate::SemanticClass`] as `u8`).
    pub semantic: Vec<u8>,
}

impl ViewImage {
    pub(crate) fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: vec![0; 3 * width * height],
            depth_m: vec![0.0; width * height],
            semantic: vec![0; width * height],
        }
    }

    /// Writes the RGB image as an 8-bit PNG.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_rgb_png(path, self.width, self.height, &self.rgb)
    }

    /// Writes depth as an 8-bit grey PNG, `255 * depth / max_depth_m`
    /// (TravelUAV's depth convention).
    pub fn write_depth_png(&self, path: &Path, max_depth_m: f32) -> Result<()> {
        let grey: Vec<u8> = self
            .depth_m
            .iter()
            .flat_map(|&d| {
                let v = (d.clamp(0.0, max_depth_m) / max_depth_m * 255.0).round() as u8;
                [v, v, v]
            })
            .collect();
        write_rgb_png(path, self.width, self.height, &grey)
    }
}

/// Writes `3 * width * height` RGB bytes as a PNG file.
pub fn write_rgb_png(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<()> {
    let err = |message: String| SimError::Image {
        path: path.to_path_buf(),
        message,
    };
    if rgb.len() != 3 * width * height {
        return Err(err(format!(
            "expected {} bytes for {width}x{height} RGB, got {}",
            3 * width * height,
            rgb.len()
        )));
    }
    let (w, h) = (
        u32::try_from(width).map_err(|e| err(e.to_string()))?,
        u32::try_from(height).map_err(|e| err(e.to_string()))?,
    );
    let file = File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(|e| err(e.to_string()))?;
    writer
        .write_image_data(rgb)
        .map_err(|e| err(e.to_string()))?;
    writer.finish().map_err(|e| err(e.to_string()))
}

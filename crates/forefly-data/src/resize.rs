//! Resampling an episode's views to another size: recorded data (TravelUAV's
//! 256x256 views, a gen-data folder rendered at 32x32) meets an encoder
//! built for one image size.

use image::imageops::{FilterType, resize};
use image::{ImageBuffer, Luma, Rgb};

use crate::frames::Frames;
use crate::frames::VIEWS;

impl Frames {
    /// Every view resampled to `size x size` pixels: RGB and depth with a
    /// triangle (bilinear, widened when shrinking) filter, semantic class ids
    /// with the nearest pixel (classes do not blend). A no-op copy when the
    /// views already have that size; `None` when `size` is 0 or a view
    /// cannot be laid out (sizes that overflow).
    pub fn resized(&self, size: usize) -> Option<Frames> {
        if (self.width, self.height) == (size, size) {
            return Some(self.clone());
        }
        let side = u32::try_from(size).ok().filter(|&s| s > 0)?;
        let (w, h) = (
            u32::try_from(self.width).ok()?,
            u32::try_from(self.height).ok()?,
        );
        let images = self.steps * VIEWS.len();
        let (src, dst) = (self.width * self.height, size * size);
        let mut rgb = Vec::with_capacity(3 * images * dst);
        for view in self.rgb.chunks_exact(3 * src).take(images) {
            let img: ImageBuffer<Rgb<u8>, &[u8]> = ImageBuffer::from_raw(w, h, view)?;
            rgb.extend_from_slice(resize(&img, side, side, FilterType::Triangle).as_raw());
        }
        let grey = |bytes: &[u8], filter: FilterType| -> Option<Vec<u8>> {
            let mut out = Vec::with_capacity(images * dst);
            for view in bytes.chunks_exact(src).take(images) {
                let img: ImageBuffer<Luma<u8>, &[u8]> = ImageBuffer::from_raw(w, h, view)?;
                out.extend_from_slice(resize(&img, side, side, filter).as_raw());
            }
            Some(out)
        };
        let depth = match &self.depth {
            Some(d) => Some(grey(d, FilterType::Triangle)?),
            None => None,
        };
        let semantic = match &self.semantic {
            Some(s) => Some(grey(s, FilterType::Nearest)?),
            None => None,
        };
        Some(Frames {
            steps: self.steps,
            height: size,
            width: size,
            rgb,
            depth,
            semantic,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(steps: usize, side: usize) -> Frames {
        let n = steps * VIEWS.len() * side * side;
        Frames {
            steps,
            height: side,
            width: side,
            rgb: (0..3 * n).map(|i| (i % 251) as u8).collect(),
            depth: Some(vec![200; n]),
            semantic: Some((0..n).map(|i| (i % 2) as u8 * 7).collect()),
        }
    }

    #[test]
    fn every_view_is_resampled_and_classes_stay_classes() {
        let f = frames(2, 8);
        let r = f.resized(4).expect("resize");
        assert_eq!((r.steps, r.width, r.height), (2, 4, 4));
        assert_eq!(r.rgb.len(), 2 * 5 * 16 * 3);
        // A constant image stays constant.
        assert_eq!(r.depth.as_deref(), Some(&[200u8; 2 * 5 * 16][..]));
        // Nearest keeps the labels that exist; nothing in between.
        let sem = r.semantic.expect("semantic");
        assert_eq!(sem.len(), 2 * 5 * 16);
        assert!(sem.iter().all(|&c| c == 0 || c == 7));
        // Up-sampling works too, and the same size is the identity.
        assert_eq!(f.resized(12).expect("up").rgb.len(), 2 * 5 * 144 * 3);
        assert_eq!(f.resized(8).as_ref(), Some(&f));
        assert!(f.resized(0).is_none());
    }

    #[test]
    fn a_uniform_colour_survives_shrinking() {
        let n = VIEWS.len() * 16 * 16;
        let f = Frames {
            steps: 1,
            height: 16,
            width: 16,
            rgb: [10u8, 120, 240].repeat(n),
            depth: None,
            semantic: None,
        };
        let r = f.resized(5).expect("resize");
        assert_eq!(r.rgb, [10u8, 120, 240].repeat(VIEWS.len() * 25));
        assert!(r.depth.is_none() && r.semantic.is_none());
    }
}

//! Training the down view's pixel detector ([`forefly_model::PixelDetector`])
//! on what the world labels for free: every pixel's semantic class (a
//! landmark class or "none") and, on landmark pixels, the palette colour it
//! was shaded from. It trains after `ψ` on the same training frames, alone
//! (the encoder's weights are untouched), and is frozen with it.

use burn::module::Module;
use burn::optim::{AdamWConfig, ModuleOptimizer};
use burn::tensor::Device;
use forefly_agent::image_pixels;
use forefly_data::{Frames, VIEWS};
use forefly_model::{DOWN_VIEW, PixelDetector, VisualEncoder};
use forefly_sim::{PALETTE, Rng, SemanticClass};

use crate::error::{Result, TrainError};
use crate::fit::detect_step::{Batch, part_grads};
use crate::fit::presence::{LANDMARK_FROM, palette_bin, presence_labels};
use crate::fit::schedule::Schedule;

/// The detector's training parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Optimizer steps.
    pub steps: usize,
    /// Down views per step.
    pub batch: usize,
    /// AdamW learning rate (the peak, at the first step).
    pub lr: f64,
    /// The rate at the last step as a fraction of [`DetectorConfig::lr`],
    /// reached by a cosine decay without warm-up ([`crate::Schedule`]);
    /// 1: a constant rate.
    pub final_lr_ratio: f64,
    /// Whether each drawn view is first turned by one of the square's eight
    /// symmetries (quarter turns and mirrors, drawn per view): a down view's
    /// rendering has them all (the camera looks straight down with a square
    /// field of view), so the detector sees each object in every
    /// orientation. `false`: the views as rendered.
    pub flips: bool,
    /// Weight of a landmark pixel's class term against any other pixel's
    /// (landmarks cover about 1 % of a down view).
    pub landmark_weight: f32,
    /// Seed of the view draws.
    pub seed: u64,
    /// Data-parallel parts of each step, each a thread with its own copy of
    /// the detector taking an equal share of the batch (their gradients
    /// summed: the same step up to float rounding). 1: the step in one
    /// piece.
    pub replicas: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            steps: 1200,
            batch: 16,
            lr: 3e-3,
            final_lr_ratio: 1.0,
            flips: false,
            landmark_weight: 4.0,
            seed: 0,
            replicas: 1,
        }
    }
}

impl DetectorConfig {
    /// The learning rate of step `step` (0-based): [`DetectorConfig::lr`]
    /// decayed by a cosine to `final_lr_ratio` of it at the last step; a
    /// ratio of 1 gives `lr` itself at every step, bit for bit.
    pub fn step_lr(&self, step: usize) -> f64 {
        if self.final_lr_ratio == 1.0 {
            return self.lr;
        }
        Schedule {
            peak: self.lr,
            warmup: 0,
            total: self.steps.saturating_sub(1),
            min_ratio: self.final_lr_ratio,
        }
        .lr(step)
    }
}

/// What one step reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorLog {
    /// Step index.
    pub step: usize,
    /// Weighted cross-entropy of the pixels' classes (nats).
    pub class: f64,
    /// Cross-entropy of the landmark pixels' colours (nats; 0 in a batch
    /// without one).
    pub colour: f64,
    /// Binary cross-entropy of the pooled pair scores against the cells'
    /// (class, colour) presence labels (present pairs weighted 16), summed
    /// over the pairs, mean over the 17 tokens (nats).
    pub cells: f64,
}

/// The detector's per-pixel labels of one down view: class (0: no
/// landmark, `1 + c`: landmark class `c`) and, for landmark pixels, the
/// palette colour.
pub(crate) fn pixel_labels(sem: &[u8], rgb: &[u8]) -> Vec<(usize, Option<usize>)> {
    sem.iter()
        .enumerate()
        .map(|(p, &s)| {
            let class = usize::from(s);
            if (LANDMARK_FROM..SemanticClass::COUNT).contains(&class) {
                let bin = palette_bin([rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]]);
                (1 + class - LANDMARK_FROM, Some(bin))
            } else {
                (0, None)
            }
        })
        .collect()
}

/// Trains `encoder`'s pixel detector (the autodiff `device`) on random down
/// views of `frames`, which must carry semantics and depth; returns the
/// encoder unchanged without a detector. `log` is called after every step
/// (an error it returns ends the training with that error).
pub fn pretrain_detector(
    encoder: VisualEncoder,
    frames: &[&Frames],
    cfg: &DetectorConfig,
    device: &Device,
    log: impl FnMut(&DetectorLog) -> Result<()>,
) -> Result<VisualEncoder> {
    let (encoder, detector) = encoder.take_detector();
    let Some(det) = detector else {
        return Ok(encoder);
    };
    let size = encoder.image_size();
    Ok(encoder.with_detector(train_detector(det, size, frames, cfg, device, log)?))
}

/// The pixel a `size`-square view turned by symmetry `t` (0..8: bit 2 a
/// transpose, bit 0 a mirror in `x`, bit 1 in `y`; 0 the identity) shows at
/// `(y, x)`, as an index into the view as rendered.
fn symmetric_source(size: usize, t: usize, y: usize, x: usize) -> usize {
    let m = size - 1;
    let (mut yy, mut xx) = if t & 4 != 0 { (x, y) } else { (y, x) };
    if t & 1 != 0 {
        xx = m - xx;
    }
    if t & 2 != 0 {
        yy = m - yy;
    }
    yy * size + xx
}

/// One down view's RGB (3 bytes a pixel), semantic and depth bytes turned
/// by symmetry `t` ([`symmetric_source`]).
fn symmetric_view(
    size: usize,
    t: usize,
    rgb: &[u8],
    sem: &[u8],
    dep: &[u8],
) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let n = size * size;
    let (mut r, mut s, mut d) = (
        Vec::with_capacity(3 * n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for y in 0..size {
        for x in 0..size {
            let q = symmetric_source(size, t, y, x);
            r.extend_from_slice(&rgb[3 * q..3 * q + 3]);
            s.push(sem[q]);
            d.push(dep[q]);
        }
    }
    (r, s, d)
}

/// [`pretrain_detector`]'s training of `det` alone (views of `size` pixels
/// a side), returned frozen: what a run trains side by side with `ψ`'s
/// pretraining, which never touches it.
pub(crate) fn train_detector(
    mut det: PixelDetector,
    size: usize,
    frames: &[&Frames],
    cfg: &DetectorConfig,
    device: &Device,
    mut log: impl FnMut(&DetectorLog) -> Result<()>,
) -> Result<PixelDetector> {
    let (classes, colours) = (det.classes(), det.colours());
    if classes != SemanticClass::COUNT - LANDMARK_FROM || colours != PALETTE.len() {
        return Err(TrainError::Mismatch {
            episode: "pixel detector".into(),
            what: "landmark classes and colours",
            expected: (SemanticClass::COUNT - LANDMARK_FROM) * PALETTE.len(),
            got: classes * colours,
        });
    }
    let channels = det.channels();
    let n = size * size;
    // Down views with a landmark pixel, and the others: half of every batch
    // comes from each (where both exist), so the rare landmarks are seen.
    let (mut with, mut pool) = (Vec::new(), Vec::new());
    for (i, f) in frames.iter().enumerate() {
        if f.semantic.is_none() || f.depth.is_none() || f.width != size || f.height != size {
            return Err(TrainError::Mismatch {
                episode: format!("#{i}"),
                what: "semantic and depth channels at the encoder's size",
                expected: size,
                got: f.width,
            });
        }
        let sem = f.semantic.as_deref().unwrap_or_default();
        for t in 0..f.steps {
            let k = t * VIEWS.len() + DOWN_VIEW;
            let has = sem[k * n..(k + 1) * n]
                .iter()
                .any(|&s| usize::from(s) >= LANDMARK_FROM);
            if has { &mut with } else { &mut pool }.push((i, k));
        }
    }
    if pool.is_empty() && with.is_empty() {
        return Err(TrainError::EmptyTrainSet);
    }
    let mut optim: ModuleOptimizer = AdamWConfig::new().with_weight_decay(0.0).init();
    let b = cfg.batch.max(1);
    // The batch's views in `replicas` contiguous parts.
    let per = b.div_ceil(cfg.replicas.clamp(1, b));
    let parts: Vec<std::ops::Range<usize>> =
        (0..b).step_by(per).map(|j| j..(j + per).min(b)).collect();
    for step in 0..cfg.steps {
        let mut rng = Rng::derive(cfg.seed, 0x00de_7ec7 ^ step as u64);
        let mut pixels = Vec::with_capacity(b * channels * n);
        let mut class_t = vec![0f32; b * n * (1 + classes)];
        let mut colour_t = vec![0f32; b * n * colours];
        let (mut class_w, mut colour_w) = (0f32, 0f32);
        let mut present = Vec::with_capacity(b * 17 * classes * colours);
        for j in 0..b {
            let from = if (j % 2 == 0 && !with.is_empty()) || pool.is_empty() {
                &with
            } else {
                &pool
            };
            let (i, k) = from[rng.below(from.len())];
            let f = frames[i];
            let rgb = &f.rgb[k * 3 * n..(k + 1) * 3 * n];
            let sem = &f.semantic.as_deref().unwrap_or_default()[k * n..(k + 1) * n];
            let dep = &f.depth.as_deref().unwrap_or_default()[k * n..(k + 1) * n];
            let turned;
            let (rgb, sem, dep) = if cfg.flips {
                turned = symmetric_view(size, rng.below(8), rgb, sem, dep);
                (&turned.0[..], &turned.1[..], &turned.2[..])
            } else {
                (rgb, sem, dep)
            };
            pixels.extend(image_pixels(channels, rgb, Some(dep), 1, n)?);
            present.extend(
                presence_labels(sem, rgb, size, classes * colours)
                    .into_iter()
                    .map(|on| if on { 1.0f32 } else { 0.0 }),
            );
            for (p, (class, colour)) in pixel_labels(sem, rgb).into_iter().enumerate() {
                let w = if class > 0 { cfg.landmark_weight } else { 1.0 };
                class_t[(j * n + p) * (1 + classes) + class] = w;
                class_w += w;
                if let Some(k) = colour {
                    colour_t[(j * n + p) * colours + k] = 1.0;
                    colour_w += 1.0;
                }
            }
        }
        let batch = Batch {
            pixels: &pixels,
            class_t: &class_t,
            colour_t: &colour_t,
            present: &present,
            norm: [
                f64::from(class_w),
                f64::from(colour_w.max(1.0)),
                (b * 17) as f64,
            ],
        };
        let shape = [b, channels, size, classes, colours];
        let done = if parts.len() == 1 {
            vec![part_grads(&det, &batch, 0..b, shape, device)]
        } else {
            // Each part on its own thread with its own copy of the detector
            // (the same parameter ids, a graph of its own).
            forefly_agent::scoped_parts(parts.iter().cloned(), "a pixel detector replica", |r| {
                Ok::<_, TrainError>(part_grads(&det.valid().train(), &batch, r, shape, device))
            })?
        };
        // Summed in part order, whichever thread finished first.
        let mut grads = burn::optim::GradientsAccumulator::<PixelDetector>::new();
        let mut values = (0.0, 0.0, 0.0);
        for (v, g) in done {
            values = (values.0 + v.0, values.1 + v.1, values.2 + v.2);
            grads.accumulate(&det, g);
        }
        if !(values.0.is_finite() && values.1.is_finite() && values.2.is_finite()) {
            return Err(TrainError::NonFiniteLoss {
                step,
                terms: vec![
                    ("class".into(), values.0),
                    ("colour".into(), values.1),
                    ("cells".into(), values.2),
                ],
            });
        }
        det = optim.step(cfg.step_lr(step), det, grads.grads());
        log(&DetectorLog {
            step,
            class: values.0,
            colour: values.1,
            cells: values.2,
        })?;
    }
    Ok(det.no_grad())
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Tensor, TensorData};
    use forefly_model::{PixelDetectorConfig, VisualEncoderConfig};

    #[test]
    fn labels_name_landmark_pixels_and_their_colours() {
        let sem = [
            SemanticClass::Street as u8,
            SemanticClass::Car as u8,
            SemanticClass::Kiosk as u8,
        ];
        let mut rgb = vec![90u8; 9];
        rgb[3..6].copy_from_slice(&PALETTE[2].rgb);
        rgb[6..9].copy_from_slice(&PALETTE[5].rgb);
        assert_eq!(
            pixel_labels(&sem, &rgb),
            vec![(0, None), (1, Some(2)), (6, Some(5))]
        );
    }

    /// Two steps of down views of street with one 2x3 red car at rows 5-6,
    /// columns 9-11 (cell row 1, column 2), views of `size` pixels, and an
    /// encoder with a detector (autodiff flex).
    fn red_car(size: usize) -> (Frames, VisualEncoder) {
        let mut enc_cfg = VisualEncoderConfig::new(size, 4, 8, 1, 2, 8);
        enc_cfg.channels = 4;
        enc_cfg.detector = Some(PixelDetectorConfig::new(
            4,
            SemanticClass::COUNT - LANDMARK_FROM,
            PALETTE.len(),
        ));
        let train = Device::flex().autodiff();
        let encoder = enc_cfg.init(&train).expect("valid");
        let n = size * size;
        let steps = 2;
        let mut rgb = vec![0u8; steps * VIEWS.len() * n * 3];
        let mut sem = vec![SemanticClass::Street as u8; steps * VIEWS.len() * n];
        let mut depth = vec![80u8; steps * VIEWS.len() * n];
        for p in &mut rgb.chunks_exact_mut(3) {
            p.copy_from_slice(&[100, 100, 100]);
        }
        for t in 0..steps {
            let k = t * VIEWS.len() + DOWN_VIEW;
            for y in 5..7 {
                for x in 9..12 {
                    let p = k * n + y * size + x;
                    sem[p] = SemanticClass::Car as u8;
                    depth[p] = 75;
                    rgb[3 * p..3 * p + 3].copy_from_slice(&PALETTE[0].rgb);
                }
            }
        }
        let frames = Frames {
            steps,
            height: size,
            width: size,
            rgb,
            depth: Some(depth),
            semantic: Some(sem),
        };
        (frames, encoder)
    }

    #[test]
    fn the_eight_symmetries_are_distinct_turns_of_the_square() {
        let size = 3;
        let views: Vec<Vec<usize>> = (0..8)
            .map(|t| {
                (0..size * size)
                    .map(|p| symmetric_source(size, t, p / size, p % size))
                    .collect()
            })
            .collect();
        assert_eq!(views[0], (0..9).collect::<Vec<_>>());
        // A mirror in x, a transpose.
        assert_eq!(views[1], vec![2, 1, 0, 5, 4, 3, 8, 7, 6]);
        assert_eq!(views[4], vec![0, 3, 6, 1, 4, 7, 2, 5, 8]);
        for (t, v) in views.iter().enumerate() {
            let mut sorted = v.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                (0..9).collect::<Vec<_>>(),
                "symmetry {t} is a permutation"
            );
            assert!(views[..t].iter().all(|u| u != v), "symmetry {t} is new");
        }
        // The view's bytes move together: pixel 2's RGB, class and depth.
        let rgb: Vec<u8> = (0..27).collect();
        let sem: Vec<u8> = (0..9).collect();
        let (r, s, d) = symmetric_view(size, 1, &rgb, &sem, &sem);
        assert_eq!((&r[..3], s[0], d[0]), (&[6u8, 7, 8][..], 2, 2));
    }

    #[test]
    fn the_rate_decays_by_a_cosine_from_the_peak_to_its_last_step_or_stays() {
        let cfg = DetectorConfig {
            steps: 5,
            lr: 2e-3,
            final_lr_ratio: 0.1,
            ..DetectorConfig::default()
        };
        assert_eq!(cfg.step_lr(0), 2e-3);
        // Half way (step 2 of 0..=4): the mean of the peak and the floor.
        assert!((cfg.step_lr(2) - 1.1e-3).abs() < 1e-15);
        assert!((cfg.step_lr(4) - 2e-4).abs() < 1e-15);
        let constant = DetectorConfig {
            final_lr_ratio: 1.0,
            ..cfg
        };
        assert!((0..5).all(|k| constant.step_lr(k) == 2e-3));
    }

    /// Two replicas taking half the batch each give the one-piece step's
    /// losses and, through the trained weights, its pair scores on a probe,
    /// up to float rounding.
    #[test]
    fn a_step_in_two_parts_is_the_step_in_one() {
        let train = Device::flex().autodiff();
        let (frames, encoder) = red_car(16);
        let trained: Vec<(Vec<DetectorLog>, Vec<f32>)> = [1, 2]
            .into_iter()
            .map(|replicas| {
                // A clone draws the parameters once: both start the same.
                let encoder = encoder.clone();
                let cfg = DetectorConfig {
                    steps: 4,
                    batch: 4,
                    replicas,
                    ..DetectorConfig::default()
                };
                let mut logs = Vec::new();
                let e = pretrain_detector(encoder, &[&frames], &cfg, &train, |l| {
                    logs.push(*l);
                    Ok(())
                })
                .expect("trains");
                let probe = Tensor::<4>::ones([1, 4, 16, 16], &Device::flex()) * 0.5;
                let z = e.valid().detector_pairs(probe).expect("a detector");
                (
                    logs,
                    z.into_data().convert::<f32>().try_to_vec().expect("f32"),
                )
            })
            .collect();
        let [(one, w1), (two, w2)] = &trained[..] else {
            unreachable!("two runs")
        };
        assert_eq!(one.len(), 4);
        for (a, b) in one.iter().zip(two) {
            for (x, y) in [(a.class, b.class), (a.colour, b.colour), (a.cells, b.cells)] {
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{a:?} {b:?}");
            }
        }
        assert_eq!(w1.len(), w2.len());
        let diff = w1
            .iter()
            .zip(w2)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(diff < 1e-4, "largest pair score difference {diff}");
    }

    /// A down view of street with one red car: a few steps bring the car's
    /// (class, colour) pair score in its cell above every other cell's.
    #[test]
    fn a_trained_detector_finds_the_car_in_its_cell() {
        let device = Device::flex();
        device.seed(5);
        let size = 16;
        let train = Device::flex().autodiff();
        let (frames, encoder) = red_car(size);
        let n = size * size;
        let cfg = DetectorConfig {
            steps: 60,
            batch: 2,
            ..DetectorConfig::default()
        };
        let mut last = None;
        let trained = pretrain_detector(encoder, &[&frames], &cfg, &train, |l| {
            last = Some(*l);
            Ok(())
        })
        .expect("trains");
        let last = last.expect("logged");
        assert!(last.class < 0.2 && last.colour < 0.2, "{last:?}");
        let k = DOWN_VIEW;
        let pixels = image_pixels(
            4,
            &frames.rgb[k * 3 * n..(k + 1) * 3 * n],
            frames.depth.as_deref().map(|d| &d[k * n..(k + 1) * n]),
            1,
            n,
        )
        .expect("pixels");
        let z = trained
            .valid()
            .detector_pairs(Tensor::<4>::from_data(
                TensorData::new(pixels, [1, 4, size, size]),
                &device,
            ))
            .expect("a detector");
        let z: Vec<f32> = z.into_data().convert::<f32>().try_to_vec().expect("f32");
        let pairs = (SemanticClass::COUNT - LANDMARK_FROM) * PALETTE.len();
        // Pair (car, red) = 0; cell 1 * 4 + 2 = 6 is token 7.
        let best = (1..17)
            .max_by(|a, b| z[a * pairs].total_cmp(&z[b * pairs]))
            .expect("cells");
        assert_eq!(best, 7);
        assert!(z[7 * pairs] > 0.5f32.ln(), "{}", z[7 * pairs]);
    }
}

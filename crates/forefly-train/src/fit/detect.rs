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
use crate::fit::detect_config::{DetectorConfig, DetectorLog};
use crate::fit::detect_step::{Batch, part_grads};
use crate::fit::presence::{LANDMARK_FROM, palette_bin, presence_labels};
use crate::fit::symmetry::symmetric_view;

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

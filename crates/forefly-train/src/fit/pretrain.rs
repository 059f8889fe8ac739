//! Pretraining `ψ` on what the built-in world labels for free, so that the
//! latent targets of `L_W` mean something: every local token (a cell of the
//! 4x4 grid, appendix A.2) predicts the class histogram and the mean depth
//! of its cell, the global token the histogram of the whole view; with
//! [`PretrainConfig::colour_weight`] above 0 each token also predicts the
//! histogram of the landmark colours it covers (the palette's named colours
//! and "no landmark"), so that the colours an instruction names ("the red
//! car") are in the features it is grounded in (issue 17), and which
//! landmark (class, colour) pairs it holds at all (two pixels or
//! more pixels, one binary label per pair): a car 4 pixels long in a
//! 144-pixel cell weighs little in a histogram but is as present as a bus,
//! and "red car" is then one entry, not a class and a colour that a
//! detector must put together. The encoder is then frozen for ForeFly
//! training, as EVA-ViT-G is in the paper.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, softplus};
use burn::tensor::{Device, Tensor, TensorData};
use forefly_agent::image_pixels;
use forefly_data::{Frames, VIEWS};
use forefly_model::VisualEncoder;
use forefly_sim::{PALETTE, Rng};

use crate::error::{Result, TrainError};
use crate::fit::presence::{LANDMARK_FROM, PRESENT_WEIGHT, palette_bin, presence_labels};

/// The encoder and the probes the pretraining loss reads.
#[derive(Module, Debug)]
struct Pretrainer {
    encoder: VisualEncoder,
    semantic: Linear,
    depth: Linear,
    colour: Linear,
    /// Per-pixel class and colour probes on the stem's output (only with a
    /// stem, drawn after the others so that a run without one draws as
    /// before).
    pixel_class: Option<Linear>,
    pixel_colour: Option<Linear>,
}

/// Weight of a landmark pixel's term in the per-pixel probes against any
/// other pixel's: landmarks cover about 1 % of a view.
const LANDMARK_PIXEL_WEIGHT: f32 = 8.0;

/// Colour bins of the colour labels: the palette's named colours, then
/// "no landmark".
pub(crate) const COLOUR_BINS: usize = PALETTE.len() + 1;

/// Pretraining parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PretrainConfig {
    /// Optimizer steps.
    pub steps: usize,
    /// Images per step.
    pub batch: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// Semantic classes (labels are `0..classes`).
    pub classes: usize,
    /// Weight of the depth term.
    pub depth_weight: f64,
    /// Weight of the landmark-colour histograms (0: classes and depth
    /// alone, as before issue 17). The (class, colour) presence labels are
    /// trained, at weight 1, whenever the encoder has a presence head
    /// ([`forefly_model::VisualEncoderConfig::pair_labels`]).
    pub colour_weight: f64,
    /// Weight of the per-pixel class and colour cross-entropies on the
    /// stem's output (landmark pixels weighted 8), used when the encoder
    /// has a stem ([`forefly_model::VisualEncoderConfig::stem_channels`]).
    pub pixel_weight: f64,
    /// Seed of the image draws.
    pub seed: u64,
}

/// What one pretraining step reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PretrainLog {
    /// Step index.
    pub step: usize,
    /// Soft cross-entropy of the class histograms (nats).
    pub semantic: f64,
    /// Mean squared error of the cell depths (depth / max depth).
    pub depth: f64,
    /// Soft cross-entropy of the landmark-colour histograms (nats).
    pub colour: f64,
    /// Binary cross-entropy of the (class, colour) presence labels, summed
    /// over the pairs, mean over tokens (nats; 0 without a presence head).
    pub pairs: f64,
    /// The per-pixel probes' weighted cross-entropy, class plus colour
    /// (nats; 0 without a stem).
    pub pixels: f64,
}

const GRID: usize = 4;

/// The (class, colour) pairs of the presence labels: every landmark class
/// of `classes` times the palette's named colours (label
/// `(class − Car) * 8 + colour`).
pub(crate) fn landmark_pairs(classes: usize) -> usize {
    classes.saturating_sub(LANDMARK_FROM).max(1) * PALETTE.len()
}

/// Trains `encoder` (trainable, on the autodiff `device`) on random views of `frames`,
/// which must carry semantics and depth; calls `log` after every step (an
/// error it returns, a log that cannot be written or a stop request, ends
/// the pretraining with that error) and returns the trained encoder.
pub fn pretrain_encoder(
    encoder: VisualEncoder,
    frames: &[&Frames],
    cfg: &PretrainConfig,
    device: &Device,
    log: impl FnMut(&PretrainLog) -> Result<()>,
) -> Result<VisualEncoder> {
    pretrain_encoder_then(encoder, frames, cfg, device, log, |e| e)
}

/// [`pretrain_encoder`], `after_first` applied to the encoder once the first
/// step is taken (burn has then drawn every parameter's initial values, the
/// encoder's and its pixel detector's, which no step uses: a run takes the
/// detector out there to train it beside `ψ`).
pub(crate) fn pretrain_encoder_then(
    encoder: VisualEncoder,
    frames: &[&Frames],
    cfg: &PretrainConfig,
    device: &Device,
    mut log: impl FnMut(&PretrainLog) -> Result<()>,
    after_first: impl FnOnce(VisualEncoder) -> VisualEncoder,
) -> Result<VisualEncoder> {
    let mut after_first = Some(after_first);
    let size = encoder.image_size();
    let mut pool = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if f.semantic.is_none() || f.depth.is_none() {
            return Err(TrainError::Mismatch {
                episode: format!("#{i}"),
                what: "semantic and depth channels",
                expected: 2,
                got: usize::from(f.semantic.is_some()) + usize::from(f.depth.is_some()),
            });
        }
        if f.height != size || f.width != size {
            return Err(TrainError::Mismatch {
                episode: format!("#{i}"),
                what: "pixels per side",
                expected: size,
                got: f.width,
            });
        }
        pool.extend((0..f.steps * VIEWS.len()).map(|k| (i, k)));
    }
    if pool.is_empty() {
        return Err(TrainError::EmptyTrainSet);
    }
    let width = encoder.d_model();
    let mut net = Pretrainer {
        encoder,
        semantic: LinearConfig::new(width, cfg.classes).init(device),
        depth: LinearConfig::new(width, 1).init(device),
        colour: LinearConfig::new(width, COLOUR_BINS).init(device),
        pixel_class: None,
        pixel_colour: None,
    };
    if let Some(s) = net.encoder.stem_width() {
        net.pixel_class = Some(LinearConfig::new(s, cfg.classes).init(device));
        net.pixel_colour = Some(LinearConfig::new(s, COLOUR_BINS).init(device));
    }
    // The encoder's own presence head, when it has one (frozen with it).
    let n_pairs = net.encoder.pair_labels();
    if n_pairs > 0 && n_pairs != landmark_pairs(cfg.classes) {
        return Err(TrainError::Mismatch {
            episode: "pretraining".into(),
            what: "presence labels of the encoder",
            expected: landmark_pairs(cfg.classes),
            got: n_pairs,
        });
    }
    let mut optim: ModuleOptimizer = AdamWConfig::new().with_weight_decay(0.0).init();
    let b = cfg.batch.max(1);
    let cell = size / GRID;
    for step in 0..cfg.steps {
        let mut rng = Rng::derive(cfg.seed, 0x00e7_c0de ^ step as u64);
        let channels = net.encoder.channels();
        let mut pixels = Vec::with_capacity(b * channels * size * size);
        let mut hist = vec![0f32; b * (1 + GRID * GRID) * cfg.classes];
        let mut depth = vec![0f32; b * GRID * GRID];
        let mut colours = vec![0f32; b * (1 + GRID * GRID) * COLOUR_BINS];
        let mut present = Vec::with_capacity(b * (1 + GRID * GRID) * n_pairs);
        let n = size * size;
        let with_pixels = net.pixel_class.is_some();
        let pixel_len = if with_pixels { b * n } else { 0 };
        let (mut px_class, mut px_colour) = (
            vec![0f32; pixel_len * cfg.classes],
            vec![0f32; pixel_len * COLOUR_BINS],
        );
        let mut px_total = 0f32;
        for j in 0..b {
            let (i, k) = pool[rng.below(pool.len())];
            let f = frames[i];
            let rgb = &f.rgb[k * 3 * n..(k + 1) * 3 * n];
            let sem = &f.semantic.as_deref().unwrap_or_default()[k * n..(k + 1) * n];
            let dep = &f.depth.as_deref().unwrap_or_default()[k * n..(k + 1) * n];
            pixels.extend(image_pixels(channels, rgb, Some(dep), 1, n)?);
            let norm = 1.0 / (cell * cell) as f32;
            for p in 0..n {
                let (y, x) = (p / size, p % size);
                let c = (y / cell) * GRID + x / cell;
                let class = usize::from(sem[p]).min(cfg.classes - 1);
                hist[(j * (1 + GRID * GRID)) * cfg.classes + class] += 1.0 / n as f32;
                hist[(j * (1 + GRID * GRID) + 1 + c) * cfg.classes + class] += norm;
                depth[j * GRID * GRID + c] += f32::from(dep[p]) / 255.0 * norm;
                let bin = if class >= LANDMARK_FROM {
                    palette_bin([rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]])
                } else {
                    PALETTE.len()
                };
                colours[(j * (1 + GRID * GRID)) * COLOUR_BINS + bin] += 1.0 / n as f32;
                colours[(j * (1 + GRID * GRID) + 1 + c) * COLOUR_BINS + bin] += norm;
                if with_pixels {
                    let w = if class >= LANDMARK_FROM {
                        LANDMARK_PIXEL_WEIGHT
                    } else {
                        1.0
                    };
                    px_class[(j * n + p) * cfg.classes + class] = w;
                    px_colour[(j * n + p) * COLOUR_BINS + bin] = w;
                    px_total += w;
                }
            }
            present.extend(
                presence_labels(sem, rgb, size, n_pairs)
                    .into_iter()
                    .map(|on| if on { 1.0f32 } else { 0.0 }),
            );
        }
        let images =
            Tensor::<4>::from_data(TensorData::new(pixels, [b, channels, size, size]), device);
        let stem = with_pixels
            .then(|| net.encoder.stem_features(images.clone()))
            .flatten();
        let (tokens, pixel_loss) = match (&net.pixel_class, &net.pixel_colour, stem) {
            (Some(cls), Some(col), Some(x)) => {
                let s = x.dims()[1];
                let flat = x.clone().reshape([b, s, n]).swap_dims(1, 2);
                let target = |v: Vec<f32>, k: usize| {
                    Tensor::<3>::from_data(TensorData::new(v, [b, n, k]), device)
                };
                let ce = (log_softmax(cls.forward(flat.clone()), 2)
                    * target(px_class, cfg.classes))
                .sum()
                    + (log_softmax(col.forward(flat), 2) * target(px_colour, COLOUR_BINS)).sum();
                (
                    net.encoder.encode_stemmed(x),
                    ce.neg() / f64::from(px_total.max(1.0)),
                )
            }
            _ => (net.encoder.encode(images), Tensor::zeros([1], device)),
        };
        let logits = net.semantic.forward(tokens.clone());
        let colour_target = Tensor::<3>::from_data(
            TensorData::new(colours, [b, 1 + GRID * GRID, COLOUR_BINS]),
            device,
        );
        let colour = (log_softmax(net.colour.forward(tokens.clone()), 2) * colour_target)
            .sum_dim(2)
            .mean()
            .neg();
        let pairs = match net.encoder.pair_logits(tokens.clone(), None) {
            Some(z) => {
                let present = Tensor::<3>::from_data(
                    TensorData::new(present, [b, 1 + GRID * GRID, n_pairs]),
                    device,
                );
                // softplus(z) (1 − y) + W softplus(−z) y: present pairs are
                // rare (a few per view of 48), so unweighted the head learns
                // to call none.
                let absent = present.clone().neg().add_scalar(1.0);
                (softplus(z.clone(), 1.0) * absent
                    + softplus(z.neg(), 1.0) * present * PRESENT_WEIGHT)
                    .sum_dim(2)
                    .mean()
            }
            None => Tensor::zeros([1], device),
        };
        let target = Tensor::<3>::from_data(
            TensorData::new(hist, [b, 1 + GRID * GRID, cfg.classes]),
            device,
        );
        let semantic = (log_softmax(logits, 2) * target).sum_dim(2).mean().neg();
        let pred_depth = net
            .depth
            .forward(tokens.narrow(1, 1, GRID * GRID))
            .reshape([b, GRID * GRID]);
        let target_depth = Tensor::<2>::from_data(TensorData::new(depth, [b, GRID * GRID]), device);
        let depth_loss = (pred_depth - target_depth).square().mean();
        let loss = semantic.clone()
            + depth_loss.clone() * cfg.depth_weight
            + colour.clone() * cfg.colour_weight
            + pairs.clone();
        let loss = if with_pixels {
            loss + pixel_loss.clone() * cfg.pixel_weight
        } else {
            loss
        };
        let values = (
            f64::from(semantic.into_scalar::<f32>()),
            f64::from(depth_loss.into_scalar::<f32>()),
            f64::from(colour.into_scalar::<f32>()),
            f64::from(pairs.into_scalar::<f32>()),
            f64::from(pixel_loss.into_scalar::<f32>()),
        );
        if ![values.0, values.1, values.2, values.3, values.4]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(TrainError::NonFiniteLoss {
                step,
                terms: vec![
                    ("semantic".into(), values.0),
                    ("depth".into(), values.1),
                    ("colour".into(), values.2),
                    ("pairs".into(), values.3),
                    ("pixels".into(), values.4),
                ],
            });
        }
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(cfg.lr, net, grads);
        if let Some(f) = after_first.take() {
            net.encoder = f(net.encoder);
        }
        log(&PretrainLog {
            step,
            semantic: values.0,
            depth: values.1,
            colour: values.2,
            pairs: values.3,
            pixels: values.4,
        })?;
    }
    Ok(match after_first {
        Some(f) => f(net.encoder),
        None => net.encoder,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nine_colour_bins() {
        assert_eq!(COLOUR_BINS, 9);
    }

    /// Views of grass (semantic 0 in a made-up 4-class world) with a red
    /// 4x2 "car" (class 3) somewhere in each, one step of 5 views.
    fn toy_frames(seed: u64) -> Frames {
        let (size, views) = (48, VIEWS.len());
        let n = size * size;
        let mut rng = Rng::derive(seed, 1);
        let mut rgb = vec![0u8; views * n * 3];
        let mut sem = vec![0u8; views * n];
        for v in 0..views {
            let (y0, x0) = (rng.below(size - 2), rng.below(size - 4));
            for p in 0..n {
                let car = (y0..y0 + 2).contains(&(p / size)) && (x0..x0 + 4).contains(&(p % size));
                let px = if car { PALETTE[0].rgb } else { [60, 140, 60] };
                rgb[3 * (v * n + p)..3 * (v * n + p) + 3].copy_from_slice(&px);
                sem[v * n + p] = if car { LANDMARK_FROM as u8 } else { 0 };
            }
        }
        Frames {
            steps: 1,
            height: size,
            width: size,
            rgb,
            depth: Some(vec![76; views * n]),
            semantic: Some(sem),
        }
    }

    /// With a stem the per-pixel probes train (their loss falls); without
    /// one the pretraining reports no pixel term and draws as before.
    #[test]
    fn a_stem_trains_its_pixel_probes() {
        let device = Device::flex().autodiff();
        let frames = [toy_frames(1), toy_frames(2)];
        let refs: Vec<&Frames> = frames.iter().collect();
        let cfg = PretrainConfig {
            steps: 60,
            batch: 4,
            lr: 2e-2,
            classes: LANDMARK_FROM + 1,
            depth_weight: 1.0,
            colour_weight: 1.0,
            pixel_weight: 1.0,
            seed: 0,
        };
        for stem in [0, 4] {
            device.seed(7);
            let encoder = forefly_model::VisualEncoderConfig::new(48, 12, 16, 1, 2, 16)
                .with_channels(4)
                .with_stem_channels(stem)
                .init(&device)
                .expect("encoder");
            let mut pixels = Vec::new();
            pretrain_encoder(encoder, &refs, &cfg, &device, |l| {
                pixels.push(l.pixels);
                Ok(())
            })
            .expect("pretraining");
            assert_eq!(pixels.len(), cfg.steps);
            if stem == 0 {
                assert!(pixels.iter().all(|p| *p == 0.0), "{pixels:?}");
            } else {
                let (first, last) = (pixels[0], pixels[cfg.steps - 1]);
                assert!(first.is_finite() && first > 0.0, "{pixels:?}");
                assert!(last < 0.5 * first, "pixel loss {first} -> {last}");
            }
        }
    }
}

//! The encoder's presence labels (which landmark (class, colour) pairs each
//! token's cell holds) and how well a pretrained presence head reads them
//! on frames it did not train on.

use burn::tensor::{Device, Tensor, TensorData};
use forefly_agent::image_pixels;
use forefly_data::{Frames, VIEWS};
use forefly_model::{DOWN_VIEW, TOKENS_PER_VIEW, VisualEncoder};
use forefly_sim::{PALETTE, SemanticClass};
use serde::Serialize;

use crate::error::{Result, TrainError};

/// Pixels of one landmark (class, colour) pair that make it present in a
/// cell (a single pixel can be a shading artefact at an edge).
pub(crate) const PAIR_MIN_PIXELS: u32 = 2;

/// Weight of a present pair's term in the pretraining's presence loss
/// against an absent one's (on held-out down views, weight 1 called no
/// pair at all).
pub(crate) const PRESENT_WEIGHT: f32 = 16.0;

/// Semantic ids from here on are landmarks ([`SemanticClass::Car`] and
/// after, in [`SemanticClass::LANDMARKS`] order), whose surfaces carry a
/// palette colour.
pub(crate) const LANDMARK_FROM: usize = SemanticClass::Car as usize;

/// The presence labels of one `size x size` view (`sem` its semantic ids,
/// `rgb` its pixels): `[17, pairs]` row-major, the global token (the whole
/// view) first, then the 4x4 cells; pair `(c, k)` is label `c * 8 + k`.
pub(crate) fn presence_labels(sem: &[u8], rgb: &[u8], size: usize, pairs: usize) -> Vec<bool> {
    let grid = 4;
    let cell = (size / grid).max(1);
    let mut counts = vec![0u32; TOKENS_PER_VIEW * pairs];
    for (p, &s) in sem.iter().enumerate().take(size * size) {
        let class = usize::from(s);
        if !(LANDMARK_FROM..SemanticClass::COUNT).contains(&class) {
            continue;
        }
        let pair = (class - LANDMARK_FROM) * PALETTE.len()
            + palette_bin([rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]]);
        if pair >= pairs {
            continue;
        }
        let (y, x) = (p / size, p % size);
        let c = ((y / cell).min(grid - 1)) * grid + (x / cell).min(grid - 1);
        counts[pair] += 1;
        counts[(1 + c) * pairs + pair] += 1;
    }
    counts.into_iter().map(|k| k >= PAIR_MIN_PIXELS).collect()
}

/// The palette colour a landmark pixel of `rgb` was shaded from: the named
/// colour `c` nearest to `rgb` once scaled by the brightness in the
/// renderer's shading range (0.55 to 1 of it, its Lambert factors) that fits
/// `rgb` best.
pub(crate) fn palette_bin(rgb: [u8; 3]) -> usize {
    let p = rgb.map(f32::from);
    let mut best = (f32::INFINITY, 0);
    for (k, named) in PALETTE.iter().enumerate() {
        let c = named.rgb.map(f32::from);
        let cc: f32 = c.iter().map(|v| v * v).sum();
        let pc: f32 = p.iter().zip(&c).map(|(a, b)| a * b).sum();
        let l = (pc / cc.max(1.0)).clamp(0.55, 1.0);
        let err: f32 = p.iter().zip(&c).map(|(a, b)| (a - l * b).powi(2)).sum();
        if err < best.0 {
            best = (err, k);
        }
    }
    best.1
}

/// How a presence head reads the pairs of held-out down views.
///
/// The head is trained with present pairs weighted `W` (16), so its logit
/// is the calibrated log-odds plus `ln W`: `logit > 0` calls a pair
/// present from a probability of `1 / (1 + W)`, `logit > ln W` from one
/// half. Both are reported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct PresenceScores {
    /// Down views scored.
    pub views: usize,
    /// Of the (token, pair) entries called present (logit > 0), the share
    /// that are.
    pub precision: f64,
    /// Of the present entries, the share called (logit > 0).
    pub recall: f64,
    /// Precision at the calibrated one half (logit > ln W).
    pub precision_half: f64,
    /// Recall at the calibrated one half.
    pub recall_half: f64,
    /// The false calls at one half by what the cell does hold: the pair's
    /// class in another colour, its colour in another class, another
    /// landmark, no landmark (of two pixels or more).
    pub false_half: [usize; 4],
    /// Of the false calls of a class where the cell holds the pair's colour
    /// in another class, how many per (called class, held class), landmark
    /// classes in [`SemanticClass::LANDMARKS`] order, row-major.
    pub class_confusion: Vec<usize>,
}

impl PresenceScores {
    /// The `top` most frequent (called, held) class confusions, as
    /// "called for held: count".
    pub(crate) fn top_confusions(&self, top: usize) -> String {
        let l = SemanticClass::LANDMARKS.len();
        let mut v: Vec<(usize, usize)> = self
            .class_confusion
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, n)| *n > 0)
            .collect();
        v.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
        v.iter()
            .take(top)
            .map(|&(i, n)| {
                format!(
                    "{} for {}: {n}",
                    SemanticClass::LANDMARKS[i / l].noun(),
                    SemanticClass::LANDMARKS[i % l].noun()
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Which pair scores of the down view [`presence_scores`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PairSource {
    /// The encoder's presence head on its tokens: logits, thresholds 0 and
    /// `ln W` (the calibrated one half).
    Tokens,
    /// The pixel detector's best pixel per cell: log-probabilities,
    /// thresholds `ln 0.1` and `ln 0.5`.
    Detector,
}

/// Scores `encoder`'s presence head (or its pixel detector) on the down
/// view of every frame of `frames` (which carry semantics; plain
/// `device`). `None` without one.
pub(crate) fn presence_scores(
    encoder: &VisualEncoder,
    frames: &[&Frames],
    device: &Device,
    source: PairSource,
) -> Result<Option<PresenceScores>> {
    let (pairs, low, half) = match source {
        PairSource::Tokens => (encoder.pair_labels(), 0.0, PRESENT_WEIGHT.ln()),
        PairSource::Detector => (encoder.detector_pair_count(), 0.1f32.ln(), 0.5f32.ln()),
    };
    if pairs == 0 {
        return Ok(None);
    }
    let size = encoder.image_size();
    let n = size * size;
    let (mut called, mut present, mut hits, mut views) = (0usize, 0usize, 0usize, 0usize);
    let (mut called_half, mut hits_half) = (0usize, 0usize);
    let mut false_half = [0usize; 4];
    let classes = SemanticClass::LANDMARKS.len();
    let mut class_confusion = vec![0usize; classes * classes];
    let colours = PALETTE.len();
    for f in frames {
        let (Some(sem), Some(dep)) = (f.semantic.as_deref(), f.depth.as_deref()) else {
            continue;
        };
        if f.width != size || f.height != size {
            continue;
        }
        for t in 0..f.steps {
            let k = t * VIEWS.len() + DOWN_VIEW;
            let rgb = &f.rgb[3 * k * n..3 * (k + 1) * n];
            let labels = presence_labels(&sem[k * n..(k + 1) * n], rgb, size, pairs);
            let pixels = image_pixels(
                encoder.channels(),
                rgb,
                Some(&dep[k * n..(k + 1) * n]),
                1,
                n,
            )?;
            let c = encoder.channels();
            let images =
                Tensor::<4>::from_data(TensorData::new(pixels, [1, c, size, size]), device);
            let z = match source {
                PairSource::Tokens => encoder.pair_logits(encoder.encode(images), None),
                PairSource::Detector => encoder.detector_pairs(images),
            };
            let Some(z) = z else {
                return Ok(None);
            };
            let z: Vec<f32> =
                z.into_data()
                    .convert::<f32>()
                    .try_to_vec()
                    .map_err(|e| TrainError::Readback {
                        what: "presence logits",
                        reason: format!("{e:?}"),
                    })?;
            for (e, (logit, truth)) in z.iter().zip(&labels).enumerate() {
                let call = *logit > low;
                called += usize::from(call);
                present += usize::from(*truth);
                hits += usize::from(call && *truth);
                let call = *logit > half;
                called_half += usize::from(call);
                hits_half += usize::from(call && *truth);
                if call && !*truth {
                    let (row, q) = (&labels[e - e % pairs..][..pairs], e % pairs);
                    let (c, k) = (q / colours, q % colours);
                    let on = |f: &dyn Fn(usize) -> bool| (0..pairs).any(|r| row[r] && f(r));
                    let kind = if on(&|r| r / colours == c) {
                        0
                    } else if on(&|r| r % colours == k) {
                        for r in (0..pairs).filter(|&r| row[r] && r % colours == k) {
                            let held = r / colours;
                            if c < classes && held < classes {
                                class_confusion[c * classes + held] += 1;
                            }
                        }
                        1
                    } else if on(&|_| true) {
                        2
                    } else {
                        3
                    };
                    false_half[kind] += 1;
                }
            }
            views += 1;
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    Ok(Some(PresenceScores {
        views,
        precision: ratio(hits, called),
        recall: ratio(hits, present),
        precision_half: ratio(hits_half, called_half),
        recall_half: ratio(hits_half, present),
        false_half,
        class_confusion,
    }))
}

/// What a run notes and logs of `encoder`'s presence head and pixel
/// detector (where it has them) on held-out `frames`: `(note, log line)`.
pub(crate) fn held_out_scores(
    encoder: &VisualEncoder,
    frames: &[&Frames],
    device: &Device,
) -> Result<Vec<(String, serde_json::Value)>> {
    let mut out = Vec::new();
    if let Some(p) = presence_scores(encoder, frames, device, PairSource::Tokens)? {
        out.push((
            format!(
                "ψ's presence head on {} held-out down views: precision {:.2} recall {:.2} \
                 (at the calibrated one half: {:.2} / {:.2})",
                p.views, p.precision, p.recall, p.precision_half, p.recall_half
            ),
            serde_json::json!({"phase": "pretrain", "held_out_presence": p}),
        ));
    }
    if let Some(p) = presence_scores(encoder, frames, device, PairSource::Detector)? {
        out.push((
            format!(
                "the pixel detector on {} held-out down views: (class, colour) pairs per cell at \
                 p > 0.1 precision {:.2} recall {:.2}, at p > 0.5 {:.2} / {:.2} (its false calls \
                 there: {} its class in another colour, {} its colour in another class, {} \
                 another landmark, {} no landmark; classes called for others most: {})",
                p.views,
                p.precision,
                p.recall,
                p.precision_half,
                p.recall_half,
                p.false_half[0],
                p.false_half[1],
                p.false_half[2],
                p.false_half[3],
                p.top_confusions(4)
            ),
            serde_json::json!({"phase": "pretrain", "held_out_detector": p}),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every named colour is read back from its pixels at the renderer's
    /// darkest and brightest shading (lambert 0.55 and 1), white and grey
    /// and black included, with a little haze.
    #[test]
    fn palette_colours_are_recovered_under_shading() {
        let sky = forefly_sim::SemanticClass::Sky.base_colour().map(f64::from);
        for (k, named) in PALETTE.iter().enumerate() {
            for lambert in [0.55, 0.7, 1.0] {
                for haze in [0.0, 0.03] {
                    let rgb = [0, 1, 2].map(|c| {
                        let lit = f64::from(named.rgb[c]) * lambert;
                        (lit * (1.0 - haze) + sky[c] * haze).clamp(0.0, 255.0) as u8
                    });
                    assert_eq!(
                        palette_bin(rgb),
                        k,
                        "{} at {lambert}, haze {haze}",
                        named.name
                    );
                }
            }
        }
    }

    #[test]
    fn a_two_pixel_red_car_is_present_in_its_cell_and_the_view() {
        let size = 8;
        let mut sem = vec![SemanticClass::Street as u8; size * size];
        let mut rgb = vec![128u8; 3 * size * size];
        // Two red car pixels in cell (row 1, column 3) of the 4x4 grid.
        for p in [2 * size + 6, 2 * size + 7] {
            sem[p] = SemanticClass::Car as u8;
            rgb[3 * p..3 * p + 3].copy_from_slice(&PALETTE[0].rgb);
        }
        // One blue bus pixel: below the threshold.
        sem[0] = SemanticClass::Bus as u8;
        rgb[..3].copy_from_slice(&PALETTE[1].rgb);
        let pairs = 48;
        let l = presence_labels(&sem, &rgb, size, pairs);
        let on: Vec<usize> = l
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(|(i, _)| i)
            .collect();
        // Global token, pair 0 (car, red); cell 1 * 4 + 3 = 7 (token 8), pair 0.
        assert_eq!(on, vec![0, 8 * pairs]);
    }
}

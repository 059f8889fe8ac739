//! One step of the pixel detector's training ([`crate::fit::detect`]) on a
//! part of its batch: the loss terms, normalised over the whole batch so
//! that the parts' terms and gradients sum to the batch's, and their
//! gradients.

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use forefly_model::PixelDetector;

use crate::fit::presence::PRESENT_WEIGHT;

/// One step's batch in host memory (views `j` of `[B, ...]` rows), and the
/// loss terms' normalisers over the whole batch: the class weights', the
/// colour pixels' (at least 1) and the cells' (`B · 17`).
pub(crate) struct Batch<'a> {
    pub(crate) pixels: &'a [f32],
    pub(crate) class_t: &'a [f32],
    pub(crate) colour_t: &'a [f32],
    pub(crate) present: &'a [f32],
    pub(crate) norm: [f64; 3],
}

/// The loss terms of views `range` of `batch` (each normalised over the
/// whole batch, so the parts' terms and gradients sum to the batch's) and
/// their gradients, for `det` (`shape`: batch, channels, side, classes,
/// colours).
pub(crate) fn part_grads(
    det: &PixelDetector,
    batch: &Batch<'_>,
    range: std::ops::Range<usize>,
    [b, channels, size, classes, colours]: [usize; 5],
    device: &Device,
) -> ((f64, f64, f64), GradientsParams) {
    debug_assert!(range.end <= b);
    let n = size * size;
    let m = range.len();
    let rows = |v: &[f32], per: usize| v[range.start * per..range.end * per].to_vec();
    let images = Tensor::<4>::from_data(
        TensorData::new(rows(batch.pixels, channels * n), [m, channels, size, size]),
        device,
    );
    let out = det.forward(images);
    // The pooled scores are what the grounding head reads: trained on the
    // cells' labels too, so a cell's best pixel is not a confident wrong
    // one. p = exp(z) (z is a log-probability).
    let pairs = classes * colours;
    let z = det.pool(out.clone(), [m, size, size]).clamp_max(-1e-4);
    let present = Tensor::<3>::from_data(
        TensorData::new(rows(batch.present, 17 * pairs), [m, 17, pairs]),
        device,
    );
    let absent = present.clone().neg().add_scalar(1.0);
    let [class_w, colour_w, cells_n] = batch.norm;
    let cells = (present * z.clone() * PRESENT_WEIGHT
        + absent * z.exp().neg().add_scalar(1.0).clamp_min(1e-6).log())
    .sum()
    .neg()
        / cells_n;
    let target = |v: &[f32], k: usize| {
        Tensor::<3>::from_data(TensorData::new(rows(v, n * k), [m, n, k]), device)
    };
    let class = (out.class * target(batch.class_t, 1 + classes)).sum().neg() / class_w;
    let colour = (out.colour * target(batch.colour_t, colours)).sum().neg() / colour_w;
    let loss = class.clone() + colour.clone() + cells.clone();
    let values = (
        f64::from(class.into_scalar::<f32>()),
        f64::from(colour.into_scalar::<f32>()),
        f64::from(cells.into_scalar::<f32>()),
    );
    (values, GradientsParams::from_grads(loss.backward(), det))
}

//! The visual encoder `ψ` (Sec. 3.3, appendix A.2): a ViT over one view
//! `[B, C, H, W]` giving one global token (the class token) and 16 local
//! tokens (a 4x4 average pooling of the patch grid), projected to the LLM
//! width. The five views share it and get a learned view embedding.
//!
//! ForeFly keeps `ψ` frozen (EVA-ViT-G in the paper), so its features are
//! fixed targets for `L_W` and cannot collapse: [`VisualEncoder::frozen`]
//! turns gradients off for every parameter.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::module::adaptive_avg_pool2d;
use burn::tensor::{Device, Tensor};

use crate::detector::{PixelDetector, PixelDetectorConfig};
use crate::stem::{ConvStem, ConvStemConfig};

/// Tokens per view: 1 global + 4 x 4 local.
pub const TOKENS_PER_VIEW: usize = 17;

/// Configuration of the ViT encoder.
#[derive(Config, Debug)]
pub struct VisualEncoderConfig {
    /// Input channels (3 for RGB).
    #[config(default = 3)]
    pub channels: usize,
    /// Image side, pixels.
    pub image_size: usize,
    /// Patch side, pixels (must divide `image_size`).
    pub patch_size: usize,
    /// ViT width.
    pub d_vit: usize,
    /// ViT layers.
    pub n_layers: usize,
    /// ViT heads.
    pub n_heads: usize,
    /// Output width (the LLM's `d`).
    pub d_model: usize,
    /// Number of views sharing the encoder.
    #[config(default = 5)]
    pub n_views: usize,
    /// Labels of a presence head on every token (0: none): which landmark
    /// (class, colour) pairs the token's cell holds, trained with the
    /// encoder on the world's free labels and frozen with it; the target
    /// grounding head ([`crate::TargetGrounding`]) reads it.
    #[config(default = 0)]
    pub pair_labels: usize,
    /// Channels of a convolutional stem at full resolution before the
    /// patch embedding ([`crate::ConvStem`]; 0: none, the patches read the
    /// pixels, as before issue 17).
    #[config(default = 0)]
    pub stem_channels: usize,
    /// A per-pixel landmark detector for the down view
    /// ([`crate::PixelDetector`]; `None`: none, as before issue 17's fourth
    /// pass), trained after the encoder on the world's per-pixel labels and
    /// frozen with it; its pair scores take the presence head's place in
    /// the grounding head.
    #[config(default = "None")]
    pub detector: Option<PixelDetectorConfig>,
}

impl VisualEncoderConfig {
    /// The (class, colour) pairs the grounding head reads: the detector's
    /// when there is one, else the presence head's (0: neither).
    pub fn grounding_pairs(&self) -> usize {
        match &self.detector {
            Some(d) => d.classes * d.colours,
            None => self.pair_labels,
        }
    }
}

/// The shared ViT, its projection, and the view embeddings.
#[derive(Module, Debug)]
pub struct VisualEncoder {
    /// The stem (`None` without [`VisualEncoderConfig::stem_channels`]).
    stem: Option<ConvStem>,
    patch: Conv2d,
    cls: Param<Tensor<2>>,
    pos: Param<Tensor<2>>,
    encoder: TransformerEncoder,
    norm: LayerNorm,
    proj: Linear,
    /// `[n_views, d_model]`.
    views: Param<Tensor<2>>,
    /// The presence head (`None` without [`VisualEncoderConfig::pair_labels`]).
    pairs: Option<Linear>,
    /// The down view's pixel detector (`None` without
    /// [`VisualEncoderConfig::detector`]).
    detector: Option<PixelDetector>,
}

impl VisualEncoderConfig {
    /// Builds the encoder; `patch_size` must divide `image_size` and the grid
    /// must be at least 4x4.
    pub fn init(&self, device: &Device) -> crate::Result<VisualEncoder> {
        let grid = self.image_size / self.patch_size.max(1);
        if self.patch_size == 0 || !self.image_size.is_multiple_of(self.patch_size) || grid < 4 {
            return Err(crate::ModelError::InvalidConfig {
                field: "patch_size".into(),
                reason: format!(
                    "{} must divide image_size {} into a grid of at least 4x4",
                    self.patch_size, self.image_size
                ),
            });
        }
        let init = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        };
        let stem = (self.stem_channels > 0)
            .then(|| ConvStemConfig::new(self.channels, self.stem_channels).init(device));
        let patch_in = stem.as_ref().map_or(self.channels, ConvStem::width);
        Ok(VisualEncoder {
            stem,
            patch: Conv2dConfig::new([patch_in, self.d_vit], [self.patch_size, self.patch_size])
                .with_stride([self.patch_size, self.patch_size])
                .init(device),
            cls: init.init([1, self.d_vit], device),
            pos: init.init([1 + grid * grid, self.d_vit], device),
            encoder: TransformerEncoderConfig::new(
                self.d_vit,
                4 * self.d_vit,
                self.n_heads,
                self.n_layers,
            )
            .with_dropout(0.0)
            .with_norm_first(true)
            .init(device),
            norm: LayerNormConfig::new(self.d_vit).init(device),
            proj: LinearConfig::new(self.d_vit, self.d_model).init(device),
            views: init.init([self.n_views, self.d_model], device),
            pairs: (self.pair_labels > 0)
                .then(|| LinearConfig::new(self.d_model, self.pair_labels).init(device)),
            // Drawn last, so an encoder without one draws as before.
            detector: self.detector.as_ref().map(|d| d.init(device)),
        })
    }
}

impl VisualEncoder {
    /// Image side the encoder reads, pixels (its patch side times the grid).
    pub fn image_size(&self) -> usize {
        let cells = self.pos.val().dims()[0].saturating_sub(1);
        let grid = (cells as f64).sqrt().round() as usize;
        grid * self.patch.kernel_size[0]
    }

    /// Input channels it reads (3: RGB; 4: RGB and depth).
    pub fn channels(&self) -> usize {
        match &self.stem {
            Some(stem) => stem.channels(),
            None => self.patch.weight.val().dims()[1],
        }
    }

    /// Output channels of the stem, `None` without one.
    pub fn stem_width(&self) -> Option<usize> {
        self.stem.as_ref().map(ConvStem::width)
    }

    /// The stem's output on `images`, `None` without a stem (the
    /// pretraining's per-pixel probes read it).
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]` -> `[B, stem_channels, H, W]`
    pub fn stem_features(&self, images: Tensor<4>) -> Option<Tensor<4>> {
        self.stem.as_ref().map(|s| s.forward(images))
    }

    /// Tokens of stem features ([`stem_features`](Self::stem_features)) or,
    /// without a stem, of images: [`encode`](Self::encode) after the stem.
    ///
    /// # Shapes
    /// - x: `[B, stem_channels or C, H, W]` -> `[B, 17, d_model]`
    pub fn encode_stemmed(&self, x: Tensor<4>) -> Tensor<3> {
        self.tokens(x)
    }

    /// Width of the tokens it outputs (`d_model`).
    pub fn d_model(&self) -> usize {
        self.proj.weight.val().dims()[1]
    }

    /// Labels of the presence head (0: none).
    pub fn pair_labels(&self) -> usize {
        self.pairs.as_ref().map_or(0, |p| p.weight.val().dims()[1])
    }

    /// The presence head's logits of `tokens`: of [`encode`](Self::encode)
    /// (`view` `None`), or of [`forward`](Self::forward)'s view `view`,
    /// whose view embedding is taken off first. `None` without the head.
    ///
    /// # Shapes
    /// - tokens: `[B, N, d_model]` -> `[B, N, pair_labels]`
    pub fn pair_logits(&self, tokens: Tensor<3>, view: Option<usize>) -> Option<Tensor<3>> {
        let head = self.pairs.as_ref()?;
        let tokens = match view {
            Some(v) => {
                let d = tokens.dims()[2];
                tokens - self.views.val().narrow(0, v, 1).reshape([1, 1, d])
            }
            None => tokens,
        };
        Some(head.forward(tokens))
    }

    /// The pair scores of the down view's pixel detector, `None` without one.
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]` -> `[B, 17, L * K]`
    pub fn detector_pairs(&self, images: Tensor<4>) -> Option<Tensor<3>> {
        self.detector.as_ref().map(|d| d.pair_scores(images))
    }

    /// Pairs of the pixel detector (0: none).
    pub fn detector_pair_count(&self) -> usize {
        self.detector
            .as_ref()
            .map_or(0, |d| d.classes() * d.colours())
    }

    /// The down view's field of view (degrees) its pixel detector was
    /// built for ([`PixelDetector::ray_fov_deg`]), `None` without one or
    /// for a planar depth.
    pub fn detector_ray_fov_deg(&self) -> Option<f64> {
        self.detector.as_ref().and_then(PixelDetector::ray_fov_deg)
    }

    /// The encoder without its pixel detector, and the detector (to train it
    /// alone; [`with_detector`](Self::with_detector) puts it back).
    pub fn take_detector(mut self) -> (Self, Option<PixelDetector>) {
        let d = self.detector.take();
        (self, d)
    }

    /// The encoder with `detector` as its pixel detector.
    pub fn with_detector(mut self, detector: PixelDetector) -> Self {
        self.detector = Some(detector);
        self
    }

    /// The same encoder with gradients off for every parameter.
    pub fn frozen(self) -> Self {
        self.no_grad()
    }

    /// Tokens of single images (no view embedding).
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]` (values in `[0, 1]`) -> `[B, 17, d_model]`
    pub fn encode(&self, images: Tensor<4>) -> Tensor<3> {
        match &self.stem {
            Some(stem) => self.tokens(stem.forward(images)),
            None => self.tokens(images),
        }
    }

    fn tokens(&self, x: Tensor<4>) -> Tensor<3> {
        let x = self.patch.forward(x);
        let [b, d, g, _] = x.dims();
        let patches = x.clone().reshape([b, d, g * g]).swap_dims(1, 2);
        let cls = self.cls.val().unsqueeze::<3>().repeat_dim(0, b);
        let tokens = Tensor::cat(vec![cls, patches], 1) + self.pos.val().unsqueeze::<3>();
        let h = self
            .norm
            .forward(self.encoder.forward(TransformerEncoderInput::new(tokens)));
        let global = h.clone().narrow(1, 0, 1);
        let grid = h.narrow(1, 1, g * g).swap_dims(1, 2).reshape([b, d, g, g]);
        let local = adaptive_avg_pool2d(grid, [4, 4])
            .reshape([b, d, 16])
            .swap_dims(1, 2);
        self.proj.forward(Tensor::cat(vec![global, local], 1))
    }

    /// Tokens of all views with their view embeddings, views in order.
    ///
    /// # Shapes
    /// - images: `[B, V, C, H, W]` -> `[B, V, 17, d_model]`
    pub fn forward(&self, images: Tensor<5>) -> Tensor<4> {
        let [b, v, c, h, w] = images.dims();
        let t = self.encode(images.reshape([b * v, c, h, w]));
        let d = t.dims()[2];
        let t = t.reshape([b, v, TOKENS_PER_VIEW, d]);
        let views = self.views.val().narrow(0, 0, v).reshape([1, v, 1, d]);
        t + views
    }
}

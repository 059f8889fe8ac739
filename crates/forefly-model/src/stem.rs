//! A convolutional stem before `ψ`'s patch embedding (issue 17): two 3x3
//! convolutions at full resolution, so that a landmark a few pixels wide
//! (a car is about 4 x 2 pixels of the 48-pixel down view at the 30 m
//! cruise) is told apart pixel by pixel before the 12-pixel patches sum a
//! cell up. ViTs with a convolutional stem see small things better (Xiao
//! et al. 2021, "Early convolutions help transformers see better"); the
//! pretraining fits a per-pixel class and colour probe on its output
//! ([`VisualEncoder::stem_features`](crate::VisualEncoder::stem_features)).

use burn::config::Config;
use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Configuration of [`ConvStem`].
#[derive(Config, Debug)]
pub struct ConvStemConfig {
    /// Input channels (3: RGB; 4: RGB and depth).
    pub channels: usize,
    /// Output channels of both convolutions.
    pub width: usize,
}

impl ConvStemConfig {
    /// Builds the stem on `device`.
    pub fn init(&self, device: &Device) -> ConvStem {
        let conv = |c_in, c_out| {
            Conv2dConfig::new([c_in, c_out], [3, 3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(device)
        };
        ConvStem {
            first: conv(self.channels, self.width),
            second: conv(self.width, self.width),
        }
    }
}

/// `relu(conv3x3(relu(conv3x3(x))))`, resolution kept.
#[derive(Module, Debug)]
pub struct ConvStem {
    first: Conv2d,
    second: Conv2d,
}

impl ConvStem {
    /// Input channels.
    pub fn channels(&self) -> usize {
        self.first.weight.val().dims()[1]
    }

    /// Output channels.
    pub fn width(&self) -> usize {
        self.second.weight.val().dims()[0]
    }

    /// # Shapes
    /// - images: `[B, C, H, W]` -> `[B, width, H, W]`
    pub fn forward(&self, images: Tensor<4>) -> Tensor<4> {
        relu(self.second.forward(relu(self.first.forward(images))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_resolution_and_sees_only_its_neighbours() {
        let device = Device::flex();
        device.seed(1);
        let stem = ConvStemConfig::new(4, 8).init(&device);
        assert_eq!(stem.width(), 8);
        let x = Tensor::<4>::zeros([2, 4, 12, 12], &device);
        let base = stem.forward(x.clone());
        assert_eq!(base.dims(), [2, 8, 12, 12]);
        // One lit pixel at (6, 6) changes the output within 2 pixels of it
        // (two 3x3 layers) and nowhere else.
        let mut v = vec![0f32; 2 * 4 * 144];
        v[6 * 12 + 6] = 1.0;
        let lit = stem.forward(Tensor::<4>::from_data(
            burn::tensor::TensorData::new(v, [2, 4, 12, 12]),
            &device,
        ));
        let diff: Vec<f32> = (lit - base)
            .abs()
            .sum_dim(1)
            .narrow(0, 0, 1)
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .expect("f32");
        for y in 0..12usize {
            for x in 0..12usize {
                let near = y.abs_diff(6) <= 2 && x.abs_diff(6) <= 2;
                if !near {
                    assert_eq!(diff[y * 12 + x], 0.0, "({y}, {x})");
                }
            }
        }
        assert!(
            diff.iter().any(|d| *d > 0.0),
            "the lit pixel reaches no output"
        );
    }
}

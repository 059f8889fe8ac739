//! Zero-initialised projections: the way a residual branch starts closed
//! (FGAR's foresight branches on the stage-1 decoder, the query priming at
//! stage 1's start), so a new branch changes nothing until it trains.

use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::Device;

/// A `d_in -> d_out` linear layer with weight and bias at zero, on `device`.
pub(crate) fn zero_linear(d_in: usize, d_out: usize, device: &Device) -> Linear {
    LinearConfig::new(d_in, d_out)
        .with_initializer(Initializer::Zeros)
        .init(device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Tensor, TensorData};

    #[test]
    fn maps_every_input_to_zero() {
        let device = Device::flex();
        let l = zero_linear(3, 5, &device);
        let x = Tensor::<2>::from_data(
            TensorData::new(vec![1.0f32, -2.0, 3.5, 0.25, 7.0, -1.0], [2, 3]),
            &device,
        );
        let y = l
            .forward(x)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 output");
        assert_eq!(y, vec![0.0; 10]);
    }
}

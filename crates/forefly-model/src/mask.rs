//! Boolean masks from host values on any backend. burn 0.22's wgpu backend
//! refuses `Bool` tensor data in the native `bool` layout (it panics in
//! `bool_from_data`), so masks are built as `0/1` integers and compared on
//! the device: the same code then runs on flex, ndarray and wgpu.

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

/// The mask `values` (row-major, `true` = padded) of shape `shape`.
pub fn mask<const D: usize>(
    values: &[bool],
    shape: [usize; D],
    device: &Device,
) -> Tensor<D, Bool> {
    let ints: Vec<i64> = values.iter().map(|&v| i64::from(v)).collect();
    Tensor::<D, Int>::from_data(TensorData::new(ints, shape), device).equal_elem(1)
}

/// `m` on `device`, through integers (see the module doc).
pub fn mask_to_device<const D: usize>(m: Tensor<D, Bool>, device: &Device) -> Tensor<D, Bool> {
    m.int().to_device(device).equal_elem(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DeviceChoice;

    #[test]
    fn masks_hold_the_host_values() {
        let device = DeviceChoice::Flex.device().expect("flex");
        let m = mask(&[true, false, false, true, true, false], [2, 3], &device);
        let back: Vec<bool> = m.into_data().convert::<bool>().try_to_vec().expect("bool");
        assert_eq!(back, vec![true, false, false, true, true, false]);
        let other = DeviceChoice::Ndarray.device().expect("ndarray");
        let m = mask_to_device(mask(&[false, true], [1, 2], &device), &other);
        let back: Vec<bool> = m.into_data().convert::<bool>().try_to_vec().expect("bool");
        assert_eq!(back, vec![false, true]);
    }
}

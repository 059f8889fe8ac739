//! The two devices a run works on.

use burn::tensor::Device;
use forefly_model::DeviceChoice;

use crate::error::Result;

/// A backend's plain device (encoding features, flying closed loop) and its
/// autodiff twin (training); the choice is made once, by the caller.
#[derive(Debug, Clone)]
pub struct Devices {
    /// The backend chosen.
    pub choice: DeviceChoice,
    /// Inference.
    pub plain: Device,
    /// Training (the plain device with autodiff).
    pub train: Device,
}

impl Devices {
    /// The devices of `choice` (an error when its backend is unavailable,
    /// e.g. wgpu without an adapter).
    pub fn new(choice: DeviceChoice) -> Result<Self> {
        let plain = choice.device()?;
        Ok(Self {
            choice,
            train: plain.clone().autodiff(),
            plain,
        })
    }
}

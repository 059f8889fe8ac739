//! The one place a backend is chosen: `--device flex|ndarray|wgpu`.
//!
//! burn 0.22 picks the backend at run time through `Device`. `flex` (pure
//! Rust) is the default: it ran a small transformer 1.7x faster than `ndarray`
//! on our 2-core machine. `Device::default()` is never used: with the `wgpu`
//! feature it would pick wgpu, which on a machine without a GPU falls back to a
//! slow software adapter or panics at the first operation when there is none.

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;

use crate::error::{ModelError, Result};

/// A CPU or GPU backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// burn-flex, pure Rust CPU (default).
    #[default]
    Flex,
    /// burn-ndarray CPU (deprecated in burn 0.22, still supported).
    Ndarray,
    /// burn-wgpu (needs the `wgpu` feature and an adapter).
    Wgpu,
}

impl FromStr for DeviceChoice {
    type Err = ModelError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "flex" => Ok(Self::Flex),
            "ndarray" => Ok(Self::Ndarray),
            "wgpu" => Ok(Self::Wgpu),
            other => Err(ModelError::Device {
                name: other.into(),
                reason: "expected flex, ndarray or wgpu".into(),
            }),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Flex => "flex",
            Self::Ndarray => "ndarray",
            Self::Wgpu => "wgpu",
        })
    }
}

impl DeviceChoice {
    /// The device, or an error when it cannot run here (wgpu without the
    /// feature or without an adapter).
    #[allow(deprecated)] // ndarray is deprecated in burn 0.22 but requested by users.
    pub fn device(self) -> Result<Device> {
        match self {
            Self::Flex => Ok(Device::flex()),
            Self::Ndarray => Ok(Device::ndarray()),
            Self::Wgpu => wgpu_device(),
        }
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    use burn::tensor::DeviceType;
    // Enumerate first: with no adapter the first tensor operation would panic.
    let found = std::panic::catch_unwind(|| Device::enumerate(DeviceType::Wgpu));
    match found {
        Ok(devices) => devices.first().cloned().ok_or_else(|| ModelError::Device {
            name: "wgpu".into(),
            reason: "no wgpu adapter found on this machine".into(),
        }),
        Err(_) => Err(ModelError::Device {
            name: "wgpu".into(),
            reason: "enumerating wgpu adapters failed".into(),
        }),
    }
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device> {
    Err(ModelError::Device {
        name: "wgpu".into(),
        reason: "this build has no wgpu backend (rebuild with --features forefly-model/wgpu)"
            .into(),
    })
}

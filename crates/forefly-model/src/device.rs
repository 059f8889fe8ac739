//! The one place a backend is chosen: `--device flex|ndarray|wgpu`, and
//! one device of it: `wgpu:1` ([`DeviceSpec`], for `--devices`).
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
    /// burn-ndarray CPU (deprecated in burn 0.22, still supported; needs
    /// the `ndarray` feature).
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
    /// The device, or an error when it cannot run here (ndarray or wgpu
    /// without its feature, wgpu without an adapter).
    pub fn device(self) -> Result<Device> {
        match self {
            Self::Flex => Ok(Device::flex()),
            Self::Ndarray => ndarray_device(),
            Self::Wgpu => wgpu_device(0),
        }
    }
}

/// One device of a backend: `flex`, `ndarray`, `wgpu` (the first adapter)
/// or `wgpu:N` (adapter `N` in [`Device::enumerate`]'s order), or a
/// worker's device on another machine, `ws://HOST:PORT` (served by `cargo
/// xtask serve`; needs the `remote` feature, [`crate::remote_device`]). A CPU
/// backend has one device, which runs on every core: several replicas on a
/// CPU name it several times (`flex,flex`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSpec {
    /// A device of this machine.
    Local {
        /// The backend.
        backend: DeviceChoice,
        /// Which of its devices (0 for a CPU backend).
        index: usize,
    },
    /// The device a worker serves at this WebSocket address.
    Remote {
        /// `ws://HOST:PORT`.
        url: String,
    },
}

impl Default for DeviceSpec {
    fn default() -> Self {
        DeviceChoice::default().into()
    }
}

impl FromStr for DeviceSpec {
    type Err = ModelError;

    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim();
        if s.starts_with("ws://") || s.starts_with("wss://") {
            let rest = s.split_once("://").map_or("", |(_, r)| r);
            if rest.is_empty() || !rest.contains(':') {
                return Err(ModelError::Device {
                    name: s.into(),
                    reason: "a remote device is ws://HOST:PORT".into(),
                });
            }
            return Ok(Self::Remote { url: s.into() });
        }
        let (name, index) = match s.split_once(':') {
            None => (s, 0),
            Some((name, index)) => {
                let index = index.parse().map_err(|_| ModelError::Device {
                    name: s.into(),
                    reason: format!("`{index}` is not a device index (expected e.g. wgpu:1)"),
                })?;
                (name, index)
            }
        };
        let backend: DeviceChoice = name.parse()?;
        if index > 0 && backend != DeviceChoice::Wgpu {
            return Err(ModelError::Device {
                name: s.into(),
                reason: format!(
                    "{backend} has one device, which uses every core; name it again for another replica (e.g. {backend},{backend})"
                ),
            });
        }
        Ok(Self::Local { backend, index })
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Local { backend, index: 0 } => write!(f, "{backend}"),
            Self::Local { backend, index } => write!(f, "{backend}:{index}"),
            Self::Remote { url } => f.write_str(url),
        }
    }
}

impl From<DeviceChoice> for DeviceSpec {
    fn from(backend: DeviceChoice) -> Self {
        Self::Local { backend, index: 0 }
    }
}

impl DeviceSpec {
    /// The device, or an error when it cannot run here (see
    /// [`DeviceChoice::device`]; `wgpu:N` also when there are `N` adapters
    /// or fewer; a remote one when its worker cannot be reached).
    pub fn device(&self) -> Result<Device> {
        match self {
            Self::Local {
                backend: DeviceChoice::Wgpu,
                index,
            } => wgpu_device(*index),
            Self::Local { backend, .. } => backend.device(),
            Self::Remote { url } => crate::remote::remote_device(url),
        }
    }

    /// The local backend, `None` for a remote device.
    pub fn backend(&self) -> Option<DeviceChoice> {
        match self {
            Self::Local { backend, .. } => Some(*backend),
            Self::Remote { .. } => None,
        }
    }

    /// Whether this is a worker's device on another machine.
    pub fn is_remote(&self) -> bool {
        matches!(self, Self::Remote { .. })
    }
}

/// burn-ndarray's device, when this build has it.
#[cfg(feature = "ndarray")]
#[allow(deprecated)] // ndarray is deprecated in burn 0.22 but requested by users.
fn ndarray_device() -> Result<Device> {
    Ok(Device::ndarray())
}

#[cfg(not(feature = "ndarray"))]
fn ndarray_device() -> Result<Device> {
    Err(ModelError::Device {
        name: "ndarray".into(),
        reason: "this build has no ndarray backend (rebuild with --features ndarray, e.g. \
                 `cargo run --release -p xtask --features ndarray -- ...`)"
            .into(),
    })
}

#[cfg(feature = "wgpu")]
fn wgpu_device(index: usize) -> Result<Device> {
    use burn::tensor::DeviceType;
    // Enumerate first: with no adapter the first tensor operation would panic.
    let found = std::panic::catch_unwind(|| Device::enumerate(DeviceType::Wgpu));
    match found {
        Ok(devices) => devices
            .get(index)
            .cloned()
            .ok_or_else(|| ModelError::Device {
                name: DeviceSpec::Local {
                    backend: DeviceChoice::Wgpu,
                    index,
                }
                .to_string(),
                reason: match devices.len() {
                    0 => "no wgpu adapter found on this machine".into(),
                    n => format!("this machine has {n} wgpu adapter(s), numbered from 0"),
                },
            }),
        Err(_) => Err(ModelError::Device {
            name: "wgpu".into(),
            reason: "enumerating wgpu adapters failed".into(),
        }),
    }
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device(_index: usize) -> Result<Device> {
    Err(ModelError::Device {
        name: "wgpu".into(),
        reason: "this build has no wgpu backend (rebuild with --features forefly-model/wgpu)"
            .into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_specs_parse_and_print_back() {
        for (text, backend, index) in [
            ("flex", DeviceChoice::Flex, 0),
            ("ndarray", DeviceChoice::Ndarray, 0),
            ("wgpu", DeviceChoice::Wgpu, 0),
            ("wgpu:3", DeviceChoice::Wgpu, 3),
        ] {
            let spec: DeviceSpec = text.parse().expect(text);
            assert_eq!(spec, DeviceSpec::Local { backend, index });
            assert_eq!(spec.to_string(), text);
        }
        assert_eq!(
            "wgpu:0".parse::<DeviceSpec>().expect("wgpu:0").to_string(),
            "wgpu"
        );
    }

    #[test]
    fn bad_device_specs_name_the_spec_and_the_reason() {
        for (text, reason) in [
            ("flex:1", "flex has one device"),
            ("wgpu:x", "`x` is not a device index"),
            ("wgpu:-1", "`-1` is not a device index"),
            ("cuda", "expected flex, ndarray or wgpu"),
            ("ws://", "ws://HOST:PORT"),
            ("ws://host", "ws://HOST:PORT"),
        ] {
            let err = text.parse::<DeviceSpec>().expect_err(text).to_string();
            assert!(
                err.contains(text.split(':').next().unwrap_or(text)),
                "{err}"
            );
            assert!(err.contains(reason), "{text}: {err}");
        }
    }

    #[test]
    fn a_remote_spec_keeps_its_address() {
        let spec: DeviceSpec = " ws://10.0.0.2:7070 ".parse().expect("ws");
        assert_eq!(
            spec,
            DeviceSpec::Remote {
                url: "ws://10.0.0.2:7070".into()
            }
        );
        assert_eq!(spec.to_string(), "ws://10.0.0.2:7070");
        assert!(spec.is_remote());
        assert_eq!(spec.backend(), None);
    }

    #[test]
    fn a_cpu_spec_is_its_backends_device() {
        let spec: DeviceSpec = "flex".parse().expect("flex");
        assert_eq!(
            spec.device().expect("flex"),
            DeviceChoice::Flex.device().expect("flex")
        );
    }
}

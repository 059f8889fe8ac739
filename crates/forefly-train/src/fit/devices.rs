//! The devices a run works on.

use burn::tensor::Device;
use forefly_model::{DeviceChoice, DeviceSpec};

use crate::error::{Result, TrainError};

/// A backend's plain device (encoding features, flying closed loop) and its
/// autodiff twin (training), and the autodiff devices the data-parallel
/// replicas of a training step run on; the choice is made once, by the caller.
#[derive(Debug, Clone)]
pub struct Devices {
    /// The backend of the main device.
    pub choice: DeviceChoice,
    /// Inference, on the main device.
    pub plain: Device,
    /// Training (the plain device with autodiff): the model and the
    /// optimizer live here.
    pub train: Device,
    /// Where the replicas of a training step run ([`crate::run_stage`]):
    /// replica `k` on `replica_devices[k % len]`, each an autodiff device;
    /// the first is [`Devices::train`] unless it is a worker's.
    pub replica_devices: Vec<Device>,
    /// What each of [`Devices::replica_devices`] was named (`flex`, `wgpu:1`,
    /// `ws://host:7070`).
    pub names: Vec<DeviceSpec>,
}

impl Devices {
    /// The devices of `choice`, every replica on its one device (an error
    /// when its backend is unavailable, e.g. wgpu without an adapter).
    pub fn new(choice: DeviceChoice) -> Result<Self> {
        Self::spread(&[choice.into()])
    }

    /// One replica per named device (`flex,flex`: two replicas sharing the
    /// CPU; `wgpu:0,wgpu:1`: one per GPU; `ws://a:7070,ws://b:7070`: one on
    /// each worker), the main device the first local one (the model, the
    /// optimizer and the checkpoints stay with it), flex when every named
    /// device is a worker's; the backends may differ (`flex,ndarray`). An
    /// error when the list is empty or a device is unavailable (a worker
    /// that cannot be reached: the error names its address).
    pub fn spread(specs: &[DeviceSpec]) -> Result<Self> {
        if specs.is_empty() {
            return Err(TrainError::InvalidRun {
                field: "devices",
                value: String::new(),
                reason: "at least one device",
            });
        }
        let choice = specs
            .iter()
            .find_map(DeviceSpec::backend)
            .unwrap_or_default();
        let main = specs
            .iter()
            .find(|s| !s.is_remote())
            .cloned()
            .unwrap_or_else(|| choice.into());
        let plain = main.device()?;
        let replica_devices = specs
            .iter()
            .map(|s| Ok(s.device()?.autodiff()))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            choice,
            train: plain.clone().autodiff(),
            plain,
            replica_devices,
            names: specs.to_vec(),
        })
    }

    /// The address of the worker serving replica device `index`
    /// (`ws://...`), `None` for a local one.
    pub fn worker(&self, index: usize) -> Option<&str> {
        match self.names.get(index)? {
            DeviceSpec::Remote { url } => Some(url),
            DeviceSpec::Local { .. } => None,
        }
    }

    /// The devices' names, comma-separated (`flex,ndarray`).
    pub fn describe(&self) -> String {
        let names: Vec<String> = self.names.iter().map(ToString::to_string).collect();
        names.join(",")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_devices_keep_their_order_and_the_first_is_main() {
        let specs: Vec<DeviceSpec> = ["ndarray", "flex"]
            .iter()
            .map(|s| s.parse().expect(s))
            .collect();
        let d = Devices::spread(&specs).expect("cpu devices");
        assert_eq!(d.choice, DeviceChoice::Ndarray);
        assert_eq!(d.replica_devices.len(), 2);
        assert_eq!(d.train, d.replica_devices[0]);
        assert_eq!(d.plain, d.train.clone().inner());
        assert_ne!(d.replica_devices[0], d.replica_devices[1]);
        assert!(d.replica_devices.iter().all(Device::is_autodiff));
        assert_eq!(d.describe(), "ndarray,flex");
    }

    #[test]
    fn no_device_is_an_invalid_run() {
        let err = Devices::spread(&[]).expect_err("empty");
        assert!(err.to_string().contains("devices"), "{err}");
    }
}

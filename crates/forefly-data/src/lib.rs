//! ForeFly's data layer: episodes on disk, the TravelUAV reader, a dataset
//! folder of either layout ([`Dataset`], read an episode at a time), and the
//! training-sample builder.
//!
//! An episode is a folder with `episode.json` (instruction, target, poses) and
//! `frames.safetensors` (every view of every step as `u8` tensors); a dataset
//! is a folder with `manifest.json` and `episodes/<id>/`. The design choice is
//! that every reader validates everything and fails with a typed error that
//! names the file, the field and the index: a missing image, a NaN pose, an
//! empty trajectory, an unknown split or a size mismatch never turns into a
//! silently shorter dataset.
//!
//! [`build_samples`] turns a demonstration into training samples exactly as
//! appendix A.1-A.3 describe, with the memories of `forefly-memory` and the
//! targets of `forefly-anchors`; it knows nothing of images or burn.

mod dataset;
mod episode;
mod error;
mod frames;
mod resize;
mod samples;
mod traveluav;

pub use dataset::{Dataset, DatasetEntry, DatasetLayout, TRAVELUAV_UNSEEN_MAPS};
pub use episode::{
    DATASET_FORMAT, EPISODE_FORMAT, EpisodeData, EpisodeMeta, Manifest, MapRecord, PoseRecord,
    TargetRecord, read_dataset, read_episode, read_manifest, write_episode, write_manifest,
};
pub use error::{DataError, Result};
pub use frames::{DEPTH_RANGE_M, Frames, MAX_IMAGE_SIDE, VIEWS, depth_byte};
pub use samples::{ActionLabel, Sample, SampleConfig, action_label, build_samples};
pub use traveluav::{
    CAMERA_FOLDERS, decode_png_rgb, ned_quaternion_yaw, ned_to_zup, read_traveluav,
};

//! Demonstrations shared by the training tests.

#![allow(dead_code, unreachable_pub)]

use std::path::Path;

use forefly_data::PoseRecord;
use forefly_data::{Sample, SampleConfig, build_samples};
use forefly_train::{BatchShape, EpisodeFeatures, EpisodeView};

/// Token width of the tests' features.
pub const D: usize = 4;

/// 40 m east in 3 m steps, then north: a turn, coverage anchors, a stop.
pub fn flight() -> Vec<PoseRecord> {
    let mut out = Vec::new();
    for k in 0..14 {
        out.push(PoseRecord {
            position: [3.0 * k as f64, 0.0, 30.0],
            yaw_rad: 0.0,
        });
    }
    for k in 1..12 {
        out.push(PoseRecord {
            position: [39.0, 3.0 * k as f64, 30.0],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        });
    }
    out
}

/// Smooth, unit-scale features of width `d` (frame `t` differs from `t+1`).
pub fn smooth_features(steps: usize, d: usize) -> EpisodeFeatures {
    let per = 5 * 17 * d;
    let values = (0..steps * per)
        .map(|i| {
            let (t, k) = ((i / per) as f32, (i % per) as f32);
            (0.37 * k + 0.21 * t).sin() + 0.3 * (0.11 * k * t.sqrt()).cos()
        })
        .collect();
    EpisodeFeatures::from_values(steps, d, values).expect("valid")
}

/// Every line of the log but its timing.
pub fn log(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("train.jsonl"))
        .expect("log")
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("json line");
            if let Some(o) = v.as_object_mut() {
                o.remove("steps_per_s");
            }
            v
        })
        .collect()
}

/// Every tensor of a safetensors file by name, as bytes (burn's metadata
/// map is written in no fixed order, so the files themselves may differ).
pub fn tensors(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("weights");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
    let mut out: Vec<(String, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect();
    out.sort();
    assert!(!out.is_empty());
    out
}

/// Every float parameter's id, whether it requires a gradient, and its values.
#[derive(Default)]
pub struct Params(pub Vec<(burn::module::ParamId, bool, Vec<f32>)>);

impl burn::module::ModuleVisitor for Params {
    fn visit_float<const D: usize>(
        &mut self,
        param: &burn::module::Param<burn::tensor::Tensor<D>>,
    ) {
        let t = param.val();
        let values = t
            .clone()
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .expect("f32");
        self.0.push((param.id, t.is_require_grad(), values));
    }
}

pub fn params(model: &forefly_model::ForeFly) -> Params {
    use burn::module::Module as _;
    let mut p = Params::default();
    model.visit(&mut p);
    p
}

/// The batch contract of the stage tests: no guidance, short instructions.
pub const SHAPE: BatchShape = BatchShape {
    recent: 5,
    max_instruction: 16,
    pad_id: 0,
    guidance: None,
    clearance: false,
    phrase: None,
};

/// [`flight`] as one training episode: its samples, poses and an
/// instruction of five tokens, the target 100 m east.
pub struct FlightEpisode {
    pub samples: Vec<Sample>,
    positions: Vec<[f64; 3]>,
    yaws: Vec<f64>,
}

const TOKENS: [u32; 5] = [5, 9, 17, 4, 33];

impl FlightEpisode {
    pub fn new() -> Self {
        let poses = flight();
        Self {
            samples: build_samples("e", &poses, &SampleConfig::default()).expect("samples"),
            positions: poses.iter().map(|p| p.position).collect(),
            yaws: poses.iter().map(|p| p.yaw_rad).collect(),
        }
    }

    /// The episode with `features` as its frames.
    pub fn view<'a>(&'a self, features: &'a EpisodeFeatures) -> EpisodeView<'a> {
        EpisodeView {
            tokens: &TOKENS,
            positions: &self.positions,
            yaws: &self.yaws,
            target: [100.0, 0.0, 1.0],
            features,
            phrase: None,
        }
    }
}

/// [`smooth_features`] of width 32 with every frame's front global token
/// NaN: a loss over them is not finite.
pub fn nan_features(steps: usize) -> EpisodeFeatures {
    let good = smooth_features(steps, 32);
    let mut values: Vec<f32> = (0..steps).flat_map(|t| good.frame(t).to_vec()).collect();
    for t in 0..steps {
        values[t * 5 * 17 * 32 + 3] = f32::NAN;
    }
    EpisodeFeatures::from_values(steps, 32, values).expect("valid")
}

/// The tiny preset with the MLP head (stage 1's), initialised on `device`.
pub fn tiny(device: &burn::tensor::Device) -> forefly_model::ForeFly {
    forefly_model::ForeFlyConfig::tiny()
        .with_head(forefly_model::HeadVariant::Mlp)
        .init(device)
        .expect("valid")
}

/// The pipeline tests' run: 4 demonstrations and 2 held out, 4 pretraining
/// steps, 1.5 epochs of batch 8, checkpoints every 3 steps, no closed loop.
pub fn short_run() -> forefly_train::RunConfig {
    forefly_train::RunConfig {
        episodes: 4,
        holdout_episodes: 2,
        eval_episodes: 1,
        pretrain_steps: 4,
        epochs: 1.5,
        batch: 8,
        checkpoint_every: 3,
        ema_decay: 0.9,
        evaluate: false,
        ..forefly_train::RunConfig::default()
    }
}

/// Stops the run at its first stage-2 checkpoint (once) and keeps the notes
/// it was told.
#[derive(Default)]
pub struct StopInStage2 {
    pub stopped: std::sync::atomic::AtomicBool,
    pub notes: std::sync::Mutex<Vec<String>>,
}

impl forefly_train::Observer for StopInStage2 {
    fn note(&self, line: &str) {
        self.notes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(line.to_owned());
    }
    fn checkpointed(&self, progress: &forefly_train::Progress) -> forefly_train::Flow {
        use std::sync::atomic::Ordering;
        if progress.phase == forefly_train::Phase::Stage2
            && !self.stopped.swap(true, Ordering::SeqCst)
        {
            forefly_train::Flow::Stop
        } else {
            forefly_train::Flow::Continue
        }
    }
}

//! One episode ready for training: its instruction tokens, poses, cached
//! features and samples. Expert demonstrations get the samples of appendix
//! A.1-A.3; states visited by the policy in a DAgger round get the expert's
//! action from there as label and no latent targets (what followed them came
//! from the policy's action, not from the label).

use std::path::Path;

use forefly_agent::{EpisodeFeatures, EpisodeView, TargetPhrase, pose_records};
use forefly_data::{ActionLabel, PoseRecord, Sample, SampleConfig, build_samples};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// An episode with everything a batch reads.
#[derive(Debug, Clone)]
pub struct Demo {
    /// Episode id.
    pub id: String,
    /// Instruction token ids.
    pub tokens: Vec<u32>,
    /// Positions, metres.
    pub positions: Vec<[f64; 3]>,
    /// Yaws, radians.
    pub yaws: Vec<f64>,
    /// Centre of the target object, metres (for the guidance vector).
    pub target: [f64; 3],
    /// `ψ` of every frame.
    pub features: EpisodeFeatures,
    /// One sample per state.
    pub samples: Vec<Sample>,
    /// Whether these are DAgger states labelled by the expert.
    pub corrected: bool,
    /// The target's class and colour, the grounding head's labels
    /// ([`Demo::with_phrase`]; `None`: not known).
    pub phrase: Option<TargetPhrase>,
}

impl Demo {
    /// An expert demonstration: the samples of [`build_samples`].
    pub fn expert(
        id: &str,
        tokens: Vec<u32>,
        poses: &[PoseRecord],
        target: [f64; 3],
        features: EpisodeFeatures,
        cfg: &SampleConfig,
    ) -> Result<Self> {
        check_len(id, poses.len(), &features)?;
        let samples = build_samples(id, poses, cfg)?;
        Ok(Self::assemble(
            id, tokens, poses, target, features, samples, false,
        ))
    }

    /// States visited by a policy, labelled with the expert's action from
    /// each (`labels[t]`): the memories of [`build_samples`] on the visited
    /// poses, the expert's labels, no latent targets.
    pub fn corrected(
        id: &str,
        tokens: Vec<u32>,
        poses: &[PoseRecord],
        target: [f64; 3],
        features: EpisodeFeatures,
        labels: &[ActionLabel],
        cfg: &SampleConfig,
    ) -> Result<Self> {
        check_len(id, poses.len(), &features)?;
        if labels.len() != poses.len() {
            return Err(TrainError::Mismatch {
                episode: id.to_owned(),
                what: "labels",
                expected: poses.len(),
                got: labels.len(),
            });
        }
        let mut samples = build_samples(id, poses, cfg)?;
        for (s, label) in samples.iter_mut().zip(labels) {
            s.action = *label;
            s.proximal_target = None;
            s.route_target = None;
            s.kappa = None;
        }
        Ok(Self::assemble(
            id, tokens, poses, target, features, samples, true,
        ))
    }

    fn assemble(
        id: &str,
        tokens: Vec<u32>,
        poses: &[PoseRecord],
        target: [f64; 3],
        features: EpisodeFeatures,
        samples: Vec<Sample>,
        corrected: bool,
    ) -> Self {
        Self {
            corrected,
            target,
            id: id.to_owned(),
            tokens,
            positions: poses.iter().map(|p| p.position).collect(),
            yaws: poses.iter().map(|p| p.yaw_rad).collect(),
            features,
            samples,
            phrase: None,
        }
    }

    /// The same demonstration with the grounding head's labels `phrase`.
    pub fn with_phrase(mut self, phrase: Option<TargetPhrase>) -> Self {
        self.phrase = phrase;
        self
    }

    /// What a batch reads of it.
    pub fn view(&self) -> EpisodeView<'_> {
        EpisodeView {
            tokens: &self.tokens,
            positions: &self.positions,
            yaws: &self.yaws,
            target: self.target,
            features: &self.features,
            phrase: self.phrase,
        }
    }
}

/// What [`Demo::save`] writes beside the features.
#[derive(Serialize, Deserialize)]
struct DemoRecord {
    id: String,
    tokens: Vec<u32>,
    poses: Vec<PoseRecord>,
    /// Centre of the target object, metres.
    target: [f64; 3],
    /// `Some` for corrected (DAgger) states.
    labels: Option<Vec<[f64; 4]>>,
    /// The grounding head's labels.
    #[serde(default)]
    phrase: Option<TargetPhrase>,
}

impl Demo {
    /// Writes `stem.json` (id, tokens, poses, DAgger labels) and
    /// `stem.safetensors` (the features, tagged with `encoder`).
    pub fn save(&self, stem: &Path, encoder: &str) -> Result<()> {
        let record = DemoRecord {
            id: self.id.clone(),
            tokens: self.tokens.clone(),
            poses: pose_records(&self.positions, &self.yaws),
            target: self.target,
            labels: self.corrected.then(|| {
                self.samples
                    .iter()
                    .map(|s| {
                        let d = s.action.direction;
                        [d[0], d[1], d[2], s.action.magnitude_m]
                    })
                    .collect()
            }),
            phrase: self.phrase,
        };
        self.features
            .save(&stem.with_extension("safetensors"), encoder)?;
        let json = serde_json::to_vec(&record).map_err(|e| TrainError::Cache {
            path: stem.with_extension("json"),
            reason: e.to_string(),
        })?;
        let path = stem.with_extension("json");
        forefly_metrics::write_atomic(&path, &json).map_err(crate::error::io(&path))
    }

    /// Reads what [`save`](Self::save) wrote, rebuilding the samples with `cfg`.
    pub fn load(stem: &Path, encoder: &str, d: usize, cfg: &SampleConfig) -> Result<Self> {
        let path = stem.with_extension("json");
        let bytes =
            forefly_metrics::read_regular_binary(&path).map_err(|source| TrainError::Io {
                path: path.clone(),
                source,
            })?;
        let r: DemoRecord = serde_json::from_slice(&bytes).map_err(|e| TrainError::Cache {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let features = EpisodeFeatures::load(&stem.with_extension("safetensors"), encoder, d)?;
        let demo = match r.labels {
            None => Self::expert(&r.id, r.tokens, &r.poses, r.target, features, cfg),
            Some(l) => {
                let labels: Vec<ActionLabel> = l
                    .iter()
                    .map(|a| ActionLabel {
                        direction: [a[0], a[1], a[2]],
                        magnitude_m: a[3],
                    })
                    .collect();
                Self::corrected(&r.id, r.tokens, &r.poses, r.target, features, &labels, cfg)
            }
        }?;
        Ok(demo.with_phrase(r.phrase))
    }
}

fn check_len(id: &str, poses: usize, features: &EpisodeFeatures) -> Result<()> {
    if features.steps() != poses {
        return Err(TrainError::Mismatch {
            episode: id.to_owned(),
            what: "feature frames",
            expected: poses,
            got: features.steps(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TARGET: [f64; 3] = [60.0, 20.0, 1.0];

    fn poses(n: usize) -> Vec<PoseRecord> {
        (0..n)
            .map(|k| PoseRecord {
                position: [5.0 * k as f64, 0.0, 30.0],
                yaw_rad: 0.0,
            })
            .collect()
    }

    fn features(n: usize) -> EpisodeFeatures {
        EpisodeFeatures::from_values(n, 2, vec![0.5; n * 5 * 17 * 2]).expect("valid")
    }

    #[test]
    fn corrected_states_carry_the_expert_label_and_no_latent_target() {
        let label = ActionLabel {
            direction: [0.0, 1.0, 0.0],
            magnitude_m: 4.0,
        };
        let d = Demo::corrected(
            "r",
            vec![3],
            &poses(6),
            TARGET,
            features(6),
            &[label; 6],
            &SampleConfig::default(),
        )
        .expect("valid");
        assert_eq!(d.samples.len(), 6);
        assert!(
            d.samples
                .iter()
                .all(|s| s.action == label && s.is_terminal())
        );
        let e = Demo::expert(
            "e",
            vec![3],
            &poses(6),
            TARGET,
            features(6),
            &SampleConfig::default(),
        )
        .expect("valid");
        assert_eq!(e.samples[0].proximal_target, Some(1));
        // Memories are the same: they depend on the poses only.
        assert_eq!(e.samples[4].recent, d.samples[4].recent);
    }

    #[test]
    fn saved_demos_read_back_equal() {
        let dir = std::env::temp_dir().join(format!("forefly-demo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp");
        let label = ActionLabel {
            direction: [0.6, 0.8, 0.0],
            magnitude_m: 2.5,
        };
        let cfg = SampleConfig::default();
        let c = Demo::corrected(
            "r",
            vec![3, 4],
            &poses(7),
            TARGET,
            features(7),
            &[label; 7],
            &cfg,
        )
        .expect("valid");
        let e = Demo::expert("e", vec![5], &poses(7), TARGET, features(7), &cfg).expect("valid");
        for d in [&c, &e] {
            let stem = dir.join(&d.id);
            d.save(&stem, "enc").expect("save");
            let back = Demo::load(&stem, "enc", 2, &cfg).expect("load");
            assert_eq!(back.samples, d.samples);
            assert_eq!((back.corrected, &back.tokens), (d.corrected, &d.tokens));
            assert_eq!((&back.positions, back.target), (&d.positions, d.target));
            assert_eq!(back.features, d.features);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn lengths_that_disagree_are_typed_errors() {
        let e = Demo::expert(
            "e",
            vec![],
            &poses(6),
            TARGET,
            features(5),
            &SampleConfig::default(),
        )
        .expect_err("mismatch");
        assert!(e.to_string().contains("feature frames"), "{e}");
        let e = Demo::corrected(
            "r",
            vec![],
            &poses(6),
            TARGET,
            features(6),
            &[ActionLabel::STOP; 2],
            &SampleConfig::default(),
        )
        .expect_err("mismatch");
        assert!(e.to_string().contains("labels"), "{e}");
    }
}

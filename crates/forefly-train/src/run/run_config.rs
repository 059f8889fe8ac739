//! The configuration of a whole run: what `cargo xtask train` takes as
//! flags, as a plain serde value a library user fills in.

use forefly_agent::{LandingNotice, Reflex};
use forefly_model::{ForeFlyConfig, PixelDetectorConfig, Preset};
use serde::{Deserialize, Serialize};

use crate::error::Result;

/// Everything a run of [`crate::train_and_evaluate`] depends on but the
/// device and the folder. [`Default`] is the README's `cargo xtask train`:
/// the tiny preset on 200 demonstrations and their 200 perturbed flights,
/// three epochs, about 24 minutes on 2 CPU cores (docs/results.md
/// gives today's measured time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Model preset (`tiny` or `small` on a CPU; `paper` needs a GPU).
    pub preset: Preset,
    /// Training demonstrations (seen split).
    pub episodes: usize,
    /// Demonstrations after the training ones in the same stream, never
    /// trained on: the open-loop diagnostics after every phase (and the
    /// episodes to tune on; the evaluation episodes are for final tables).
    pub holdout_episodes: usize,
    /// Evaluation episodes per split (100: one success moves SR by 1 point).
    pub eval_episodes: usize,
    /// Epochs of stage 2 over the demonstrations (stage 1 runs a third). 3
    /// by default: over three seeds it flew 80.1 % of 250 held-out training
    /// episodes per seed against 78.4 % with 2.5 (docs/history/20-three-epochs.md).
    pub epochs: f64,
    /// Samples per step.
    pub batch: usize,
    /// Peak learning rate of both stages.
    pub lr: f64,
    /// Times each stop sample is drawn per epoch
    /// ([`crate::TrainSet::with_stops_repeated`]; 1: once, like any other).
    pub stop_repeat: usize,
    /// Times each turn state is drawn per epoch
    /// ([`crate::TrainSet::with_turns_repeated`]; 1: once).
    pub turn_repeat: usize,
    /// Times each detour state is drawn per epoch
    /// ([`crate::TrainSet::with_detours_repeated`]; 1, the default: once;
    /// over three seeds 4 halved one seed's collisions and lowered the
    /// held-out SR on average, docs/history/07-collisions-and-detour-states.md).
    pub detour_repeat: usize,
    /// Times each near state is drawn per epoch
    /// ([`crate::TrainSet::with_near_repeated`]; 1, the default: once).
    pub near_repeat: usize,
    /// A near state counts only this far from the target or further
    /// (metres, horizontally): 60 leaves out the approach and the glide among
    /// the target's distractors (30-60 m from it); 0, the default: everywhere.
    pub near_from_m: f64,
    /// Times each glide state is drawn per epoch
    /// ([`crate::TrainSet::with_glides_repeated`]; 1, the default: once).
    pub glide_repeat: usize,
    /// Weight of an extra direction term `1 − d̂ᵀd`
    /// ([`forefly_losses::DirectionLoss`]) added to the paper's `L_W + L_A`
    /// (4: a 10-degree error then costs 0.08 instead of 0.015, the order of
    /// the 0.13 m that `L_A`'s L1 charges for a trained model's magnitude
    /// error). 4 by default: with the weight average, over three seeds, it
    /// flew 68.5 % of 250 held-out training episodes per seed against 66.0 %
    /// without it, colliding in 25.7 % of 200 against 29.0 %
    /// (docs/history/10-direction-term-with-average.md); 0: the paper's
    /// objective alone.
    pub direction_weight: f64,
    /// Weight of the target probe's term ([`forefly_losses::TargetBelowLoss`]):
    /// the network also predicts, from the action queries' states, whether
    /// the target is below it (the ideal detector's label, a training
    /// signal only; [`forefly_model::ForeFlyConfig::target_probe`]), so that
    /// it learns to find the instruction's target in its views. 1 by
    /// default (issue 17, docs/history/27-distractor-world-no-notice.md);
    /// 0: no probe. Unused when [`RunConfig::grounding_weight`] is above 0.
    pub target_probe_weight: f64,
    /// Weight of the grounding head's terms (the target-below
    /// cross-entropy and the class and colour it reads in the instruction,
    /// [`forefly_losses::PhraseLoss`]); above 0 the network gets the head
    /// ([`forefly_model::TargetGrounding`], which the action reads, in place
    /// of the probe) and the encoder a (class, colour) presence head
    /// pretrained on the world's labels (or, with [`RunConfig::detector`],
    /// reads the pixel detector). 1 by default, with the detector: seed 0
    /// flew 32 % of the 50 held-out training episodes against the probe's
    /// 18 % (docs/history/30-pixel-detector.md); without the detector it
    /// flew fewer than the probe (12 against 18 %, docs/history/28-grounding-head.md).
    /// 0: the target probe ([`RunConfig::target_probe_weight`]) instead.
    pub grounding_weight: f64,
    /// Training episodes the expert also flies with noise injected
    /// ([`crate::Prepared::perturbed`], DART): their states, off the route,
    /// are labelled with the expert's way back. 0: none. At most the run's
    /// training episodes are flown (each once); results.json records the
    /// count flown as `run.perturbed_flown` beside the count asked.
    pub perturbed_episodes: usize,
    /// Standard deviation of the yaw added to the perturbed flights' actions, degrees.
    pub perturb_deg: f64,
    /// Encoder pretraining steps (64 views each). 1,200 by default: over
    /// three seeds ahead of 300 on held-out training episodes, with fewer
    /// collisions (docs/history/24-encoder-pretrained-1200-steps.md).
    pub pretrain_steps: usize,
    /// Weight of the landmark-colour labels in the encoder's pretraining
    /// ([`crate::PretrainConfig::colour_weight`]): 1 by default, so that the
    /// instruction's colours can be found in the features (issue 17); 0:
    /// classes and depth alone.
    pub colour_weight: f64,
    /// Channels of a convolutional stem before the encoder's patches
    /// ([`forefly_model::VisualEncoderConfig::stem_channels`]), pretrained
    /// with per-pixel class and colour probes, so that a car a few pixels
    /// wide is resolved (issue 17). 0: none.
    pub stem_channels: usize,
    /// A per-pixel landmark detector on the down view
    /// ([`forefly_model::PixelDetector`]), trained after the encoder on the
    /// world's per-pixel labels, whose pair scores the grounding head reads
    /// in place of the encoder's presence head (which the encoder then does
    /// not get). Needs [`RunConfig::grounding_weight`] above 0. `true` by
    /// default (docs/history/30-pixel-detector.md); `false`: the presence
    /// head on the encoder's tokens.
    pub detector: bool,
    /// Optimizer steps of the pixel detector's training (`None`, the
    /// default: [`RunConfig::detector_training_steps`], 5/2 of
    /// [`RunConfig::pretrain_steps`], 3,000 at its default 1,200: held-out
    /// training SR 70 against 52 % with 1,200 steps, seed 0; target-below
    /// precision / recall 0.77 / 0.92 against 0.69 / 0.86; about 150 s
    /// more, docs/history/32-word-pointers-and-reflex.md).
    pub detector_steps: Option<usize>,
    /// The pixel detector's learning rate at its last step as a fraction of
    /// its first (a cosine decay, [`crate::DetectorConfig::final_lr_ratio`]);
    /// 1: constant.
    pub detector_final_lr: f64,
    /// The dilations of the pixel detector's neighbourhoods
    /// ([`PixelDetectorConfig::dilations`]: each a 5x5 sample of the pixels
    /// around, that many pixels apart); `[1, 3]` by default (history 30).
    pub detector_dilations: Vec<usize>,
    /// The width of the pixel detector's two hidden layers
    /// ([`PixelDetectorConfig::hidden`]); 48 by default (32: held-out SR 62
    /// and 50 % against 68, seed 0, history 37).
    pub detector_hidden: usize,
    /// Whether the pixel detector trains on its views turned by the
    /// square's eight symmetries ([`crate::DetectorConfig::flips`]).
    pub detector_flips: bool,
    /// Whether the action reads where in the down view the grounding head
    /// finds the named object (each token's score,
    /// [`forefly_model::ForeFlyConfig::grounding_cells`]), not only whether.
    pub grounding_cells: bool,
    /// The grounding head reads the target's class and colour with word
    /// pointers ([`forefly_model::WordPointer`]: where the target's words
    /// stand, answered by the words themselves), so a class never a target
    /// in training (unseen_object's statues and kiosks) is read too; `true`
    /// by default (docs/history/32-word-pointers-and-reflex.md). `false`: linear heads
    /// on the read phrase, which answer the training targets' classes only.
    pub word_pointers: bool,
    /// Whether the depth reflex guards the model's actions in every
    /// closed-loop flight of the run ([`forefly_agent::DepthReflex`]: its
    /// own depth views, no map; off with blank views). `none` by default
    /// (docs/history/45-the-reflex-leaves-the-policy-path.md): the reflex
    /// is a hand-written rule between the network and the UAV, which issue
    /// 17 keeps out of the model's policy path; `depth` (the default from
    /// history 32 to 44: on 200 training-split episodes no run trains on,
    /// one checkpoint collided in 0.5 % against 26 % and flew SR 54
    /// against 48 %) flies the network with it, as an option outside that
    /// rule, labelled so wherever it is reported.
    pub reflex: Reflex,
    /// DAgger rounds after the two stages. 0 by default: in the distractor
    /// world one round turned wrong stops into flights that never stop (seed
    /// 0's held-out SR 76 -> 58 %, docs/history/41-dagger-in-the-distractor-world.md).
    pub dagger_rounds: usize,
    /// Training episodes flown per DAgger round.
    pub dagger_episodes: usize,
    /// A DAgger flight's states are kept until it is this far from the
    /// route, metres.
    pub dagger_max_deviation_m: f64,
    /// A DAgger flight's states are kept until it is horizontally this
    /// close to the target, metres (0, the default: all): with 65 m the
    /// relabelled states are the flight to the target's surroundings (its
    /// drift and its collisions), never the stops among its distractors,
    /// 30-60 m from it, where one round taught the agent not to stop (history 41).
    pub dagger_target_margin_m: f64,
    /// Peak learning rate of the DAgger rounds (`None`: [`RunConfig::lr`]).
    pub dagger_lr: Option<f64>,
    /// Epochs over the aggregated set per DAgger round.
    pub dagger_epochs: f64,
    /// Decay of an exponential moving average of the weights kept through
    /// stage 2 and each DAgger round ([`crate::WeightAverage`], restarted at
    /// each phase's start). The run's model (`model/`, evaluated as
    /// `forefly`, flown by DAgger) is then the last phase's average; the
    /// last step's weights are saved in `model-last` and flown beside it on
    /// the held-out training episodes as `forefly-last`. 0.999 by default
    /// (an average over about the last thousand steps: over three seeds it
    /// flew 66.0 % of 250 held-out training episodes against 61.5 % for the
    /// last step's weights, docs/history/09-weight-average.md); 0: none, the last step's
    /// weights.
    pub ema_decay: f64,
    /// Start stage 2's head (FGAR, or an ablation's) on the stage-1 head's
    /// decoder, its foresight branches closed at zero
    /// ([`forefly_model::HeadStart::Stage1Decoder`]): stage 2 begins at the
    /// stage-1 action instead of an action loss back at its untrained value.
    /// `false`: a fresh head ([`forefly_model::HeadStart::Fresh`]).
    pub keep_stage1_decoder: bool,
    /// Start the query priming closed (the priming attentions' output
    /// projections at zero, [`forefly_model::ForeFly::with_priming_closed`]):
    /// the foresight queries enter the LLM unprimed at stage 1's first step
    /// and the priming grows from there (default;
    /// docs/history/17-priming-starts-closed.md measures both). `false`: the
    /// attentions drawn like every other layer.
    pub priming_starts_closed: bool,
    /// Seed of everything (data stream, initialisation, batch order).
    pub seed: u64,
    /// Training steps between checkpoints.
    pub checkpoint_every: usize,
    /// Threads rendering demonstrations.
    pub threads: usize,
    /// Data-parallel replicas of each training step (each a thread taking
    /// an equal part of the batch, replica `k` on the `k`-th of
    /// [`crate::Devices::replica_devices`], cycling; the same step up to
    /// float rounding, see [`crate::StageConfig::replicas`]), and of the
    /// pixel detector's steps ([`crate::DetectorConfig::replicas`]). 2: both
    /// cores of a 2-core CPU busy. The effective batch is
    /// [`RunConfig::batch`] whatever the count.
    pub replicas: usize,
    /// Evaluate closed loop after training.
    pub evaluate: bool,
    /// Give the model TravelUAV's navigation aids as a guidance token
    /// ([`forefly_agent`]) and read its history and actions in the
    /// target-aligned start frame; `false`: instruction and views alone, in
    /// the body frame.
    pub guidance: bool,
    /// Whether the guidance token ends with a landing notice
    /// ([`LandingNotice`]): `none` (the default) leaves where to descend and
    /// stop to the model's views, memories and instruction; `ideal` is
    /// TravelUAV's ground-truth assistant level, 1 exactly when the target's
    /// true centre is in the down camera's footprint. Recorded in the
    /// network's configuration as its guidance width (5 or 6).
    pub landing_notice: LandingNotice,
    /// End the guidance token with the clearance entries
    /// ([`forefly_agent::ClearanceSensor`]: how far the UAV's sphere could
    /// fly along eight level headings of the action frame before it
    /// touches a surface its depth views see): a measurement of its own
    /// views for the network to act on, no rule (needs [`RunConfig::guidance`]
    /// and [`RunConfig::depth`]). Recorded in the network's configuration as
    /// its guidance width (8 more).
    pub clearance: bool,
    /// Give the visual encoder each camera's depth as a fourth channel
    /// (TravelUAV's cameras record depth; [`forefly_data::depth_byte`]);
    /// `false`: RGB alone.
    pub depth: bool,
    /// Train on a dataset folder instead of rendering demonstrations: a
    /// `cargo xtask gen-data` folder or a TravelUAV folder (detected from its
    /// layout, [`forefly_data::Dataset`]). Its last `holdout_episodes` (all
    /// but one at most) are held out, the first `episodes` of the rest
    /// trained on. DAgger and the closed-loop evaluation fly the built-in
    /// world: they run on a gen-data folder of this world and are skipped
    /// for TravelUAV. `None`: the built-in world's demonstrations.
    pub data: Option<std::path::PathBuf>,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            preset: Preset::Tiny,
            episodes: 200,
            holdout_episodes: 50,
            eval_episodes: 100,
            epochs: 3.0,
            batch: 16,
            lr: 1e-3,
            stop_repeat: 8,
            turn_repeat: 4,
            detour_repeat: 1,
            near_repeat: 1,
            near_from_m: 0.0,
            glide_repeat: 1,
            direction_weight: 4.0,
            target_probe_weight: 1.0,
            grounding_weight: 1.0,
            perturbed_episodes: 200,
            perturb_deg: 20.0,
            pretrain_steps: 1200,
            colour_weight: 1.0,
            stem_channels: 0,
            detector: true,
            detector_steps: None,
            detector_final_lr: 1.0,
            detector_dilations: vec![1, 3],
            detector_hidden: 48,
            detector_flips: false,
            grounding_cells: false,
            word_pointers: true,
            reflex: Reflex::None,
            dagger_rounds: 0,
            dagger_episodes: 60,
            dagger_max_deviation_m: 25.0,
            dagger_target_margin_m: 0.0,
            dagger_lr: None,
            dagger_epochs: 0.5,
            ema_decay: 0.999,
            keep_stage1_decoder: true,
            priming_starts_closed: true,
            seed: 0,
            checkpoint_every: 100,
            threads: 2,
            replicas: 2,
            evaluate: true,
            guidance: true,
            landing_notice: LandingNotice::None,
            clearance: false,
            depth: true,
            data: None,
        }
    }
}

impl RunConfig {
    /// The network this run trains: the preset, with the guidance token
    /// when [`RunConfig::guidance`] is on; the word pointers' words are the
    /// built-in tokenizer's (the one every run reads its instructions with).
    pub fn model_config(&self) -> Result<ForeFlyConfig> {
        let mut config = self.preset.config().with_guidance_dims(if self.guidance {
            self.landing_notice.dims()
                + if self.clearance {
                    forefly_agent::CLEARANCE_DIMS
                } else {
                    0
                }
        } else {
            0
        });
        config.visual.channels = if self.depth { 4 } else { 3 };
        config.visual.stem_channels = self.stem_channels;
        config.grounding = self.grounding_weight > 0.0;
        config.grounding_cells = self.grounding_cells;
        config.target_probe = self.target_probe_weight > 0.0 && !config.grounding;
        if config.grounding && self.detector {
            config.visual.detector = Some(
                PixelDetectorConfig::new(
                    config.visual.channels,
                    crate::data::phrase::PAIR_LABELS / config.grounding_colours.max(1),
                    config.grounding_colours,
                )
                // The built-in cameras' depth is along each ray (history 31).
                .with_ray_fov_deg(Some(forefly_sim::CameraConfig::default().down_fov_deg))
                .with_coordinates(true)
                .with_mean_pool(true)
                .with_dilations(self.detector_dilations.clone())
                .with_hidden(self.detector_hidden),
            );
        } else if config.grounding {
            config.visual.pair_labels = crate::data::phrase::PAIR_LABELS;
        }
        if config.grounding && self.word_pointers {
            let tokenizer = forefly_model::InstructionTokenizer::builtin()?;
            let (classes, colours) = crate::data::phrase::answer_words(&tokenizer)?;
            config.grounding_class_words = classes;
            config.grounding_colour_words = colours;
        }
        Ok(config)
    }

    /// The pixel detector's training steps: [`RunConfig::detector_steps`]
    /// where given, else 5/2 of the encoder's pretraining steps.
    pub fn detector_training_steps(&self) -> usize {
        self.detector_steps
            .unwrap_or(self.pretrain_steps.saturating_mul(5) / 2)
    }

    /// The DAgger rounds' peak learning rate.
    pub fn dagger_peak_lr(&self) -> f64 {
        self.dagger_lr.unwrap_or(self.lr)
    }

    /// The default folder of this run: `runs/train-<preset>-s<seed>`.
    pub fn default_out(&self) -> std::path::PathBuf {
        std::path::PathBuf::from("runs").join(format!("train-{}-s{}", self.preset, self.seed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_readme_run_and_reads_back_from_json() {
        let c = RunConfig::default();
        assert!(c.validate().is_ok());
        assert_eq!(c.default_out(), std::path::Path::new("runs/train-tiny-s0"));
        assert_eq!(
            c.model_config().expect("config").guidance_dims,
            LandingNotice::None.dims()
        );
        // The detector of history 31: axis depth, pixel places, mean pooling.
        let det = c
            .model_config()
            .expect("config")
            .visual
            .detector
            .expect("a detector");
        assert_eq!(
            (det.ray_fov_deg, det.coordinates, det.mean_pool),
            (Some(90.0), true, true)
        );
        // 3,000 detector steps at the default (history 32), 5/2 of ψ's.
        assert_eq!(c.detector_training_steps(), 3000);
        let short = RunConfig {
            pretrain_steps: 2,
            ..RunConfig::default()
        };
        assert_eq!(short.detector_training_steps(), 5);
        // The word pointers read the built-in tokenizer's answer words.
        let m = c.model_config().expect("config");
        assert_eq!(m.grounding_class_words.len(), 6);
        assert_eq!(m.grounding_colour_words.len(), 8);
        let off = RunConfig {
            word_pointers: false,
            ..RunConfig::default()
        };
        assert!(
            off.model_config()
                .expect("config")
                .grounding_class_words
                .is_empty()
        );
        let json = serde_json::to_string(&c).expect("json");
        assert_eq!(serde_json::from_str::<RunConfig>(&json).expect("back"), c);
        // Fields left out take their defaults; misspelt ones are refused.
        let some: RunConfig =
            serde_json::from_str(r#"{"episodes": 8, "preset": "small"}"#).expect("partial");
        assert_eq!(
            (some.episodes, some.preset, some.batch),
            (8, Preset::Small, 16)
        );
        assert!(serde_json::from_str::<RunConfig>(r#"{"epoch": 1}"#).is_err());
    }
}

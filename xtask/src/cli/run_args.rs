//! The flags of a training run (`train`, `ablate`) and the library's
//! [`RunConfig`] they make.

use std::path::PathBuf;

use anyhow::Result;
use forefly_model::{DeviceSpec, Preset};
use forefly_train::{Devices, RunConfig};

use super::devices;

/// The flags of a run ([`RunConfig`]'s fields; defaults are its defaults).
#[derive(clap::Args, Debug, Clone)]
#[command(allow_negative_numbers = true)]
pub(crate) struct RunArgs {
    /// Model preset: tiny or small (small trains about 3x slower per sample:
    /// it does not fit the default run's 15-minute budget on 2 cores).
    #[arg(long, default_value = "tiny")]
    pub(crate) preset: Preset,
    /// Training demonstrations (seen split): 200 rendered from the built-in
    /// world by default; with --data, the most taken from the dataset (all
    /// but the held-out ones by default).
    #[arg(long)]
    pub(crate) episodes: Option<usize>,
    /// Held-out training-split demonstrations after the training ones: the
    /// open-loop diagnostics after every phase.
    #[arg(long, default_value_t = 50)]
    pub(crate) holdout_episodes: usize,
    /// Evaluation episodes per split (100: one success moves SR by 1 point).
    #[arg(long, default_value_t = 100)]
    pub(crate) eval_episodes: usize,
    /// Epochs of stage 2 over the demonstrations (stage 1 runs a third of
    /// them; 3 by default: over three seeds ahead of 2.5 on held-out
    /// training episodes, docs/history/20-three-epochs.md).
    #[arg(long, default_value_t = 3.0)]
    pub(crate) epochs: f64,
    /// Samples per step.
    #[arg(long, default_value_t = 16)]
    pub(crate) batch: usize,
    /// Peak learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub(crate) lr: f64,
    /// Times each stop sample (the end of a demonstration) is drawn per
    /// epoch: the rare state a magnitude regression otherwise outvotes.
    #[arg(long, default_value_t = 8)]
    pub(crate) stop_repeat: usize,
    /// Times each turn state (a label turning more than 15 degrees from the
    /// previous one: first heading, corners, glide start) is drawn per epoch.
    #[arg(long, default_value_t = 4)]
    pub(crate) turn_repeat: usize,
    /// Times each detour state (a label more than 30 degrees off the
    /// horizontal bearing to the target, further than 20 m from it: where
    /// the expert's route leaves the bearing) is drawn per epoch (1, the
    /// default: once; over three seeds 4 scored lower on held-out training
    /// episodes, docs/history/07-collisions-and-detour-states.md).
    #[arg(long, default_value_t = 1)]
    pub(crate) detour_repeat: usize,
    /// Times each near state (the depth views' clearance under 10 m along
    /// some level heading, over 10 m below: a wall beside the UAV at its
    /// cruise) is drawn per epoch (1, the default: once).
    #[arg(long, default_value_t = 1)]
    pub(crate) near_repeat: usize,
    /// A near state counts only this far from the target or further (metres,
    /// horizontally; 0, the default: everywhere).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) near_from_m: f64,
    /// Times each glide state (a label pointing more than about 24 degrees
    /// down: the descent onto the target) is drawn per epoch (1, the
    /// default: once).
    #[arg(long, default_value_t = 1)]
    pub(crate) glide_repeat: usize,
    /// Weight of an extra direction term (1 - cos between the predicted and
    /// the labelled direction) added to the paper's L_W + L_A (4 by default:
    /// with the weight average, over three seeds, 68.5 % of held-out
    /// training episodes against 66.0 % without it, fewer collisions,
    /// docs/history/10-direction-term-with-average.md); 0: the paper's objective alone.
    #[arg(long, default_value_t = 4.0)]
    pub(crate) direction_weight: f64,
    /// Training episodes the expert also flies with a slowly drifting yaw
    /// added to its actions, every visited state labelled with its clean
    /// action from there (DART: the way back from the drift a learned policy
    /// makes). 0: none.
    #[arg(long, default_value_t = 200)]
    pub(crate) perturbed_episodes: usize,
    /// Standard deviation of that yaw, degrees.
    #[arg(long, default_value_t = 20.0)]
    pub(crate) perturb_deg: f64,
    /// Encoder pretraining steps (64 views each; 1,200 by default: over
    /// three seeds ahead of 300 on held-out training episodes, with fewer
    /// collisions, docs/history/24-encoder-pretrained-1200-steps.md)
    #[arg(long, default_value_t = forefly_train::RunConfig::default().pretrain_steps)]
    pub(crate) pretrain_steps: usize,
    /// Weight of the landmark-colour labels in the encoder's pretraining (1
    /// by default: the instruction's colours can then be found in the
    /// features; 0: classes and depth alone).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().colour_weight)]
    pub(crate) colour_weight: f64,
    /// Channels of a convolutional stem before the encoder's patches,
    /// pretrained with per-pixel class and colour probes (0: none).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().stem_channels)]
    pub(crate) stem_channels: usize,
    /// A per-pixel landmark detector on the down view, read by the grounding
    /// head in place of the encoder's presence head (needs
    /// `--grounding-weight` above 0; on by default); `--detector true|false`.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().detector, action = clap::ArgAction::Set)]
    pub(crate) detector: bool,
    /// Optimizer steps of the pixel detector's training (default: 5/2 of
    /// --pretrain-steps, 3,000 at its default).
    #[arg(long)]
    pub(crate) detector_steps: Option<usize>,
    /// The pixel detector's learning rate at its last step, as a fraction of
    /// its first (a cosine decay; 1: constant).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().detector_final_lr)]
    pub(crate) detector_final_lr: f64,
    /// The dilations of the pixel detector's 5x5 neighbourhoods, pixels
    /// (default 1,3).
    #[arg(long, value_delimiter = ',', default_values_t = forefly_train::RunConfig::default().detector_dilations)]
    pub(crate) detector_dilations: Vec<usize>,
    /// The width of the pixel detector's hidden layers (default 48).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().detector_hidden)]
    pub(crate) detector_hidden: usize,
    /// The pixel detector trains on its views turned by the square's eight
    /// symmetries; `--detector-flips true|false`.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().detector_flips, action = clap::ArgAction::Set)]
    pub(crate) detector_flips: bool,
    /// The action reads where in the down view the grounding head finds the
    /// named object (each token's score), not only whether;
    /// `--grounding-cells true|false`.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().grounding_cells, action = clap::ArgAction::Set)]
    pub(crate) grounding_cells: bool,
    /// The grounding head reads the target's class and colour with word
    /// pointers (an open vocabulary: a class never a target in training is
    /// read too; on by default); `--word-pointers true|false`.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().word_pointers, action = clap::ArgAction::Set)]
    pub(crate) word_pointers: bool,
    /// `none` (the default): the network's actions fly as they are;
    /// `depth`: the depth reflex, a hand-written rule on the agent's own
    /// depth views (off with blank views), guards every action of the run's
    /// flights: outside issue 17's rules for the model's policy path.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().reflex)]
    pub(crate) reflex: forefly_train::Reflex,
    /// Weight of the target probe's term: the network also predicts from its
    /// action queries whether the target is below it (a training signal
    /// only; 1 by default; 0: no probe).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().target_probe_weight)]
    pub(crate) target_probe_weight: f64,
    /// Weight of the grounding head's terms: above 0 the network gets a
    /// learned detector of the instruction's object in the down view, which
    /// the action reads, in place of the probe, fed by the pixel detector
    /// (`--detector`, on by default) or else by a (class, colour) presence
    /// head on the encoder's tokens (1 by default: with the detector it flew
    /// 32 % of the held-out training episodes against the probe's 18 %,
    /// docs/history/30-pixel-detector.md; 0: the probe)
    #[arg(long, default_value_t = forefly_train::RunConfig::default().grounding_weight)]
    pub(crate) grounding_weight: f64,
    /// DAgger rounds after the two stages (0 by default: on the held-out
    /// training episodes they lowered SR, docs/history/08-dagger-again.md).
    #[arg(long, default_value_t = 0)]
    pub(crate) dagger_rounds: usize,
    /// Training episodes flown per DAgger round.
    #[arg(long, default_value_t = 60)]
    pub(crate) dagger_episodes: usize,
    /// DAgger keeps a flight's states until it is this far from the route, metres.
    #[arg(long, default_value_t = 25.0)]
    pub(crate) dagger_max_deviation: f64,
    /// DAgger keeps a flight's states until it is horizontally this close to
    /// the target, metres (0: all): its drift and collisions on the way
    /// relabelled, its stops among the distractors not.
    #[arg(long, default_value_t = forefly_train::RunConfig::default().dagger_target_margin_m)]
    pub(crate) dagger_target_margin: f64,
    /// Peak learning rate of the DAgger rounds (default: --lr).
    #[arg(long)]
    pub(crate) dagger_lr: Option<f64>,
    /// Epochs over the aggregated set per DAgger round.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) dagger_epochs: f64,
    /// Decay of an exponential moving average of the weights through stage 2
    /// and the DAgger rounds: the run's model (`model/`, `forefly`) is then
    /// the average, the last step's weights going to `model-last/` (flown on
    /// the held-out episodes as `forefly-last`). 0.999 by default (over three
    /// seeds it scored higher on held-out training episodes than the last
    /// step's weights, docs/history/09-weight-average.md); 0: none.
    #[arg(long, default_value_t = 0.999)]
    pub(crate) ema_decay: f64,
    /// Start stage 2's head (FGAR) on the stage-1 head's decoder, its
    /// foresight branches closed at zero, so stage 2 begins at the stage-1
    /// action; `--keep-stage1-decoder false`: a fresh head.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub(crate) keep_stage1_decoder: bool,
    /// Start the query priming closed: its attentions' output projections
    /// at zero, so the foresight queries enter the LLM unprimed at stage 1's
    /// first step and the priming grows from there; `--priming-starts-closed
    /// false`: drawn like every other layer.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub(crate) priming_starts_closed: bool,
    /// Device: flex, ndarray or wgpu.
    #[arg(long, default_value = "flex")]
    pub(crate) device: String,
    /// Devices the replicas of a training step run on, comma-separated, one
    /// replica each unless --replicas says otherwise (`flex,flex`: two
    /// replicas sharing the CPU; `wgpu:0,wgpu:1`: one per GPU;
    /// `ws://HOST:PORT,ws://HOST:PORT`: one on each `cargo xtask serve`
    /// worker, with the `remote` feature, docs/scale.md). The first local
    /// one (flex when all are workers) is the main device: the model, the
    /// optimizer step, the checkpoints, the encoder and the closed-loop
    /// flights live there. Replaces --device.
    #[arg(long, value_delimiter = ',', conflicts_with = "device")]
    pub(crate) devices: Vec<DeviceSpec>,
    /// Seed of everything (data stream, initialisation, batch order).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Run folder (default: runs/train-<preset>-s<seed>).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 100)]
    pub(crate) checkpoint_every: usize,
    /// Threads rendering demonstrations.
    #[arg(long, default_value_t = 2)]
    pub(crate) threads: usize,
    /// Data-parallel replicas of each training step, one thread each,
    /// sharing the --batch (2, the default without --devices: both cores of
    /// a 2-core CPU; 1: the single-thread arithmetic; with --devices: one
    /// per device by default, replica k on the k-th device, cycling).
    #[arg(long)]
    pub(crate) replicas: Option<usize>,
    /// Skip the closed-loop evaluation.
    #[arg(long)]
    pub(crate) no_eval: bool,
    /// Give the model TravelUAV's navigation aids (start-to-target bearing,
    /// position in the target frame, height; the landing notice at
    /// --landing-notice ideal) as a
    /// guidance token; `--guidance false` trains the instruction-and-views
    /// model alone.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub(crate) guidance: bool,
    /// Whether the guidance token ends with a landing notice: `none` (the
    /// default: the model finds where to land from its views and the
    /// instruction) or `ideal` (TravelUAV's ground-truth assistant level: 1
    /// exactly when the target's true centre is in the down camera's view).
    #[arg(long, default_value = "none")]
    pub(crate) landing_notice: forefly_train::LandingNotice,
    /// End the guidance token with the clearance entries: how far the UAV
    /// could fly along eight level headings before it touches what its
    /// depth views see (a measurement for the network, no rule; needs
    /// --guidance and --depth).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub(crate) clearance: bool,
    /// Give the visual encoder each camera's depth as a fourth channel
    /// (TravelUAV's cameras record it); `--depth false`: RGB alone. Default:
    /// true, or with --data whether the dataset records depth.
    #[arg(long, action = clap::ArgAction::Set)]
    pub(crate) depth: Option<bool>,
    /// Train on a dataset folder instead of rendering demonstrations: a
    /// gen-data folder or a TravelUAV folder (<scene>/<trajectory>/...),
    /// detected from its layout. Its last --holdout-episodes are held out.
    #[arg(long)]
    pub(crate) data: Option<PathBuf>,
}

impl RunArgs {
    /// The devices of `--devices`, or of `--device` when it is not given.
    pub(crate) fn devices(&self) -> Result<Devices> {
        if self.devices.is_empty() {
            devices(&self.device)
        } else {
            Ok(Devices::spread(&self.devices)?)
        }
    }

    /// The library's configuration of these flags; with --data, the
    /// dataset is opened to fill in what was left to it (the episode count,
    /// whether depth is recorded).
    pub(crate) fn config(&self) -> Result<RunConfig> {
        let dataset = match &self.data {
            Some(dir) => Some(forefly_data::Dataset::open(dir)?),
            None => None,
        };
        let episodes = match (self.episodes, &dataset) {
            (Some(n), _) => n,
            (None, Some(d)) => d.len(),
            (None, None) => 200,
        };
        let depth = match (self.depth, &dataset) {
            (Some(d), _) => d,
            (None, None) => true,
            (None, Some(d)) => {
                let recorded = d.may_record_labels() && d.read(0)?.frames.depth.is_some();
                if !recorded {
                    eprintln!(
                        "{}: no depth recorded: the encoder reads RGB alone (as --depth false)",
                        d.root().display()
                    );
                }
                recorded
            }
        };
        Ok(RunConfig {
            preset: self.preset,
            episodes,
            holdout_episodes: self.holdout_episodes,
            eval_episodes: self.eval_episodes,
            epochs: self.epochs,
            batch: self.batch,
            lr: self.lr,
            stop_repeat: self.stop_repeat,
            turn_repeat: self.turn_repeat,
            detour_repeat: self.detour_repeat,
            near_repeat: self.near_repeat,
            near_from_m: self.near_from_m,
            glide_repeat: self.glide_repeat,
            direction_weight: self.direction_weight,
            perturbed_episodes: self.perturbed_episodes,
            perturb_deg: self.perturb_deg,
            pretrain_steps: self.pretrain_steps,
            colour_weight: self.colour_weight,
            stem_channels: self.stem_channels,
            detector: self.detector,
            detector_steps: self.detector_steps,
            detector_final_lr: self.detector_final_lr,
            detector_dilations: self.detector_dilations.clone(),
            detector_hidden: self.detector_hidden,
            detector_flips: self.detector_flips,
            grounding_cells: self.grounding_cells,
            word_pointers: self.word_pointers,
            reflex: self.reflex,
            target_probe_weight: self.target_probe_weight,
            grounding_weight: self.grounding_weight,
            dagger_rounds: self.dagger_rounds,
            dagger_episodes: self.dagger_episodes,
            dagger_max_deviation_m: self.dagger_max_deviation,
            dagger_target_margin_m: self.dagger_target_margin,
            dagger_lr: self.dagger_lr,
            dagger_epochs: self.dagger_epochs,
            ema_decay: self.ema_decay,
            keep_stage1_decoder: self.keep_stage1_decoder,
            priming_starts_closed: self.priming_starts_closed,
            seed: self.seed,
            checkpoint_every: self.checkpoint_every,
            threads: self.threads,
            replicas: self.replicas.unwrap_or(match self.devices.len() {
                0 => RunConfig::default().replicas,
                n => n,
            }),
            evaluate: !self.no_eval,
            guidance: self.guidance,
            landing_notice: self.landing_notice,
            clearance: self.clearance,
            depth,
            data: self.data.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Train {
        #[command(flatten)]
        run: RunArgs,
    }

    /// Every flag's default is written twice, in `RunArgs` and in
    /// `RunConfig::default()`: this pins the two together.
    #[test]
    fn flag_defaults_are_the_library_defaults() {
        let parsed = Train::try_parse_from(["train"]).expect("no flags parse");
        let config = parsed.run.config().expect("the default flags are valid");
        assert_eq!(config, RunConfig::default());
    }

    /// Without --replicas, one replica per device of --devices, and the
    /// library's default without --devices.
    #[test]
    fn replicas_follow_the_devices() {
        let replicas = |argv: &[&str]| {
            let parsed = Train::try_parse_from(argv).expect("the flags parse");
            parsed.run.config().expect("the flags are valid").replicas
        };
        assert_eq!(replicas(&["train"]), RunConfig::default().replicas);
        assert_eq!(replicas(&["train", "--devices", "flex"]), 1);
        assert_eq!(replicas(&["train", "--devices", "flex,flex,flex"]), 3);
        assert_eq!(
            replicas(&["train", "--devices", "flex", "--replicas", "4"]),
            4
        );
    }
}

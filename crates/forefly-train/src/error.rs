//! The crate's one error type.

use std::path::PathBuf;

use forefly_agent::AgentError;

/// Everything that can go wrong preparing data for or running training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A feature cache is malformed or does not match the encoder.
    #[error("{path}: feature cache: {reason}")]
    Cache {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A network whose pixel detector was trained on down views of another
    /// field of view than the world renders.
    #[error(
        "the network's pixel detector was trained on {trained_deg}-degree down views, \
         the world renders {rendered_deg}-degree ones (`CameraConfig::down_fov_deg`): \
         render the field it was trained on, or train it on this one"
    )]
    DownViewField {
        /// The detector's field, degrees.
        trained_deg: f64,
        /// The camera's down field, degrees.
        rendered_deg: f64,
    },
    /// Frames of another size than the encoder reads.
    #[error("frames are {width}x{height} pixels, the encoder reads {expected}x{expected}")]
    FrameSize {
        /// Frame width, pixels.
        width: usize,
        /// Frame height, pixels.
        height: usize,
        /// The encoder's image side, pixels.
        expected: usize,
    },
    /// Feature values of the wrong count for their shape.
    #[error("{values} feature values for T = {steps}, d = {d}: expected {expected} (T, d >= 1)")]
    FeatureShape {
        /// Values given.
        values: usize,
        /// Frames `T`.
        steps: usize,
        /// Width `d`.
        d: usize,
        /// `T * 5 * 17 * d`.
        expected: usize,
    },
    /// A stage was given no sample.
    #[error("the training set has no sample")]
    EmptyTrainSet,
    /// The loss became NaN or infinite; the step was not applied.
    #[error("step {step}: the loss is not finite (terms: {terms:?}); stopped before applying it")]
    NonFiniteLoss {
        /// Step index within the stage.
        step: usize,
        /// Each term's value at that step.
        terms: Vec<(String, f64)>,
    },
    /// Two parts of an episode disagree in length.
    #[error("episode {episode}: {got} {what}, expected {expected}")]
    Mismatch {
        /// Episode id.
        episode: String,
        /// What was counted.
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Found count.
        got: usize,
    },
    /// The weight average and the trained model differ in structure.
    #[error("the weight average holds {average} parameters; the trained model has {trained}")]
    AverageStructure {
        /// Float parameters of the average.
        average: usize,
        /// Float parameters of the trained model.
        trained: usize,
    },
    /// A training checkpoint is missing, malformed or does not match.
    #[error("{path}: checkpoint: {reason}")]
    Checkpoint {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A network's guidance token reads another width than this build gives.
    #[error("the model's guidance token reads {got} values; this build gives {expected}")]
    GuidanceDims {
        /// The width the network reads.
        got: usize,
        /// [`forefly_agent::GUIDANCE_DIMS`].
        expected: usize,
    },
    /// An encoder that reads depth was given frames without it.
    #[error("the visual encoder reads {channels} channels per pixel; these frames carry no depth")]
    MissingDepth {
        /// The encoder's input channels.
        channels: usize,
    },
    /// A recorded episode has no depth for an encoder that reads it.
    #[error(
        "episode {episode} records no depth, but the visual encoder reads {channels} channels (RGB and depth); train with depth off (`depth: false`, `--depth false`)"
    )]
    DataWithoutDepth {
        /// Episode id.
        episode: String,
        /// The encoder's input channels.
        channels: usize,
    },
    /// A training dataset folder holds an episode of the built-in world's
    /// evaluation streams (a `gen-data --purpose eval` folder, say).
    #[error(
        "{dir}: episode {episode} is a {split} evaluation episode; train on training demonstrations only (cargo xtask gen-data --purpose train)"
    )]
    EvaluationEpisode {
        /// The dataset folder.
        dir: PathBuf,
        /// The first evaluation episode's id.
        episode: String,
        /// Its split.
        split: String,
    },
    /// A tensor could not be read back to the host.
    #[error("reading back {what}: {reason}")]
    Readback {
        /// Which tensor.
        what: &'static str,
        /// What burn said.
        reason: String,
    },
    /// A run folder already holds a run and resuming was not asked for.
    #[error("{}: holds a run already: resume it, or use another folder", dir.display())]
    RunExists {
        /// The run folder.
        dir: PathBuf,
    },
    /// Another live process holds the run folder ([`crate::RunLock`]).
    #[error("{}: in use by {} (one writer per run folder: wait for it, or use another folder)", dir.display(), pid.map_or_else(|| "another process".to_string(), |p| format!("process {p}")))]
    RunLocked {
        /// The run folder.
        dir: PathBuf,
        /// The holder's process id, when it could be read.
        pid: Option<u32>,
    },
    /// The observer asked the run to stop ([`crate::Observer::stop_requested`])
    /// during a phase that keeps no checkpoint of its own; nothing of the
    /// phase was kept, and `--resume` runs it again.
    #[error(
        "stopped at the observer's request during {during}; nothing of it was kept (resume runs it again)"
    )]
    Stopped {
        /// The phase that was abandoned.
        during: String,
    },
    /// The observer stopped the run after a checkpoint; it resumes from there.
    #[error("stopped at the observer's request after {phase} step {step}, with a checkpoint; resume from {}", dir.display())]
    Interrupted {
        /// The phase of the last checkpoint.
        phase: crate::Phase,
        /// Its next step.
        step: usize,
        /// The checkpoints' folder.
        dir: PathBuf,
    },
    /// The loss became non-finite; the run stopped with its checkpoints.
    #[error("{source}; the last good checkpoint is in {}", dir.display())]
    Diverged {
        /// The non-finite loss.
        source: Box<TrainError>,
        /// The checkpoints' folder.
        dir: PathBuf,
    },
    /// A run's configuration is outside its domain.
    #[error("invalid run config: {field} = {value}: {reason}")]
    InvalidRun {
        /// Field of [`crate::RunConfig`].
        field: &'static str,
        /// The value given.
        value: String,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A word the grounding head reads as one answer is not one token of
    /// the instruction tokenizer.
    #[error("the grounding head reads `{word}` as one token, but the tokenizer gives {tokens}")]
    AnswerWord {
        /// The word, with its leading space.
        word: String,
        /// Tokens it encodes to.
        tokens: usize,
    },
    /// One episode failed in the simulator.
    #[error("episode {episode}: {source}")]
    Episode {
        /// Its id.
        episode: String,
        /// The simulator's error.
        source: forefly_sim::SimError,
    },
    /// A rendered demonstration is not the episode expected in its place.
    #[error("demonstration {demo} does not match episode {episode}")]
    DemoOrder {
        /// The demonstration's id.
        demo: String,
        /// The episode's id.
        episode: String,
    },
    /// A JSON file could not be written or read.
    #[error("{}: JSON: {reason}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde said.
        reason: String,
    },
    /// A baseline policy name is not one of [`forefly_agent::Baseline::ALL`].
    #[error("unknown policy {name:?}: expected random, fixed, bearing, bearing-avoid or expert")]
    UnknownPolicy {
        /// The name given.
        name: String,
    },
    /// A landing-notice level that does not exist.
    #[error("unknown landing notice `{name}` (expected none or ideal)")]
    UnknownLandingNotice {
        /// The name given.
        name: String,
    },
    /// A reflex that does not exist.
    #[error("unknown reflex `{name}` (expected none or depth)")]
    UnknownReflex {
        /// The name given.
        name: String,
    },
    /// An input ablation that does not exist.
    #[error("unknown {what} `{name}` (expected {expected})")]
    UnknownInput {
        /// Which input (`instructions`, `views`).
        what: &'static str,
        /// The name given.
        name: String,
        /// The names there are.
        expected: &'static str,
    },
    /// A data-parallel replica failed on its device (burn panicked there).
    #[error("the training replica on device #{device} failed: {reason}")]
    Replica {
        /// Its index in the run's replica devices.
        device: usize,
        /// burn's message.
        reason: String,
    },
    /// A remote worker's replica failed mid-run (the worker is gone): the
    /// run stopped with its checkpoints.
    #[error(
        "worker {worker} failed during a training step ({reason}); the last checkpoint is in {}: start the worker again and continue with --resume",
        dir.display()
    )]
    WorkerLost {
        /// The worker's address (`ws://host:port`).
        worker: String,
        /// burn's message.
        reason: String,
        /// The checkpoints' folder.
        dir: PathBuf,
    },
    /// A worker thread panicked.
    #[error("a {what} thread panicked")]
    WorkerPanicked {
        /// What the thread did.
        what: &'static str,
    },
    /// A rayon pool for the parts of a training step or of a closed-loop
    /// forward could not be started.
    #[error("could not start a rayon thread pool: {reason}")]
    ThreadPool {
        /// rayon's reason.
        reason: String,
    },
    /// The metrics crate refused an episode.
    #[error(transparent)]
    Metrics(#[from] forefly_metrics::MetricsError),
    /// The data crate refused something.
    #[error(transparent)]
    Data(#[from] forefly_data::DataError),
    /// The simulator refused something.
    #[error(transparent)]
    Sim(#[from] forefly_sim::SimError),
    /// The model crate refused something.
    #[error(transparent)]
    Model(#[from] forefly_model::ModelError),
    /// An agent-crate error without a variant of its own here (the
    /// clearance entries' errors).
    #[error(transparent)]
    Agent(Box<AgentError>),
}

/// The agent crate's errors as this crate's variants of the same name, so
/// a caller matching on [`TrainError`] sees the same error whichever crate
/// the failing piece now lives in.
impl From<AgentError> for TrainError {
    fn from(e: AgentError) -> Self {
        match e {
            AgentError::Io { path, source } => Self::Io { path, source },
            AgentError::Cache { path, reason } => Self::Cache { path, reason },
            AgentError::DownViewField {
                trained_deg,
                rendered_deg,
            } => Self::DownViewField {
                trained_deg,
                rendered_deg,
            },
            AgentError::FrameSize {
                width,
                height,
                expected,
            } => Self::FrameSize {
                width,
                height,
                expected,
            },
            AgentError::FeatureShape {
                values,
                steps,
                d,
                expected,
            } => Self::FeatureShape {
                values,
                steps,
                d,
                expected,
            },
            AgentError::Mismatch {
                episode,
                what,
                expected,
                got,
            } => Self::Mismatch {
                episode,
                what,
                expected,
                got,
            },
            AgentError::GuidanceDims { got, expected, .. } => Self::GuidanceDims { got, expected },
            e @ (AgentError::ClearanceDepth { .. } | AgentError::MissingClearance { .. }) => {
                Self::Agent(Box::new(e))
            }
            AgentError::MissingDepth { channels } => Self::MissingDepth { channels },
            AgentError::Readback { what, reason } => Self::Readback { what, reason },
            AgentError::Episode { episode, source } => Self::Episode { episode, source },
            AgentError::UnknownPolicy { name } => Self::UnknownPolicy { name },
            AgentError::UnknownLandingNotice { name } => Self::UnknownLandingNotice { name },
            AgentError::UnknownReflex { name } => Self::UnknownReflex { name },
            AgentError::UnknownInput {
                what,
                name,
                expected,
            } => Self::UnknownInput {
                what,
                name,
                expected,
            },
            AgentError::WorkerPanicked { what } => Self::WorkerPanicked { what },
            AgentError::ThreadPool { reason } => Self::ThreadPool { reason },
            AgentError::Metrics(e) => Self::Metrics(e),
            AgentError::Data(e) => Self::Data(e),
            AgentError::Sim(e) => Self::Sim(e),
            AgentError::Model(e) => Self::Model(e),
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, TrainError>;

/// Maps an I/O error on `path` into [`TrainError::Io`].
pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |source| TrainError::Io { path, source }
}

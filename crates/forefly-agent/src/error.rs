//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong encoding views, batching states, flying a
/// policy closed loop or evaluating it.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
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
    /// Depth bytes of the wrong count for the clearance sensor's rig.
    #[error("{got} depth values for the clearance sensor, expected {expected} (5 views x H x W)")]
    ClearanceDepth {
        /// Values given.
        got: usize,
        /// `5 * H * W` of the sensor's camera.
        expected: usize,
    },
    /// A network that reads the clearance entries given features without
    /// them (frames without depth, or features computed elsewhere).
    #[error(
        "episode `{episode}`: the network reads clearance entries, its features have none \
         (frames without depth views?)"
    )]
    MissingClearance {
        /// The episode (or its index in a set, where it has no id).
        episode: String,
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
    /// A network's guidance token reads another width than this build gives.
    #[error(
        "the model's guidance token reads {got} values; this build gives {expected} (landing notice `ideal`) or one fewer (`none`), each with {clearance} clearance entries more or without them"
    )]
    GuidanceDims {
        /// The width the network reads.
        got: usize,
        /// [`crate::GUIDANCE_DIMS`].
        expected: usize,
        /// [`crate::CLEARANCE_DIMS`].
        clearance: usize,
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
    /// An encoder that reads depth was given frames without it.
    #[error("the visual encoder reads {channels} channels per pixel; these frames carry no depth")]
    MissingDepth {
        /// The encoder's input channels.
        channels: usize,
    },
    /// A tensor could not be read back to the host.
    #[error("reading back {what}: {reason}")]
    Readback {
        /// Which tensor.
        what: &'static str,
        /// What burn said.
        reason: String,
    },
    /// One episode failed in the simulator.
    #[error("episode {episode}: {source}")]
    Episode {
        /// Its id.
        episode: String,
        /// The simulator's error.
        source: forefly_sim::SimError,
    },
    /// A baseline policy name is not one of [`crate::Baseline::ALL`].
    #[error("unknown policy {name:?}: expected random, fixed, bearing, bearing-avoid or expert")]
    UnknownPolicy {
        /// The name given.
        name: String,
    },
    /// A worker thread panicked.
    #[error("a {what} thread panicked")]
    WorkerPanicked {
        /// What the thread did.
        what: &'static str,
    },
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
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, AgentError>;

/// Maps an I/O error on `path` into [`AgentError::Io`].
pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> AgentError {
    let path = path.into();
    move |source| AgentError::Io { path, source }
}

/// The values of `t` on the host, as f32 (`what` names the tensor in the
/// error).
pub(crate) fn host<const N: usize>(
    t: burn::tensor::Tensor<N>,
    what: &'static str,
) -> Result<Vec<f32>> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec()
        .map_err(|e| AgentError::Readback {
            what,
            reason: format!("{e:?}"),
        })
}

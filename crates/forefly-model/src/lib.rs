//! ForeFly's network in burn 0.22 (Sec. 3.3-3.5 of the paper), written once
//! and run on whichever backend the `Device` names: flex or ndarray on a CPU,
//! wgpu on a GPU ([`DeviceChoice`] is the one place that choice is made).
//!
//! So far it holds the ViT visual encoder `ψ`, the trajectory encoder, the dual-memory foresight query
//! priming, the action heads of Table 5 (MLP, Direct Dual-Future, FGAR
//! without `B^c`, FGAR) and the LLM `f_theta`: a Llama decoder (RMSNorm, RoPE in
//! Hugging Face's rotate-half form, SwiGLU, grouped-query attention) whose
//! field names are the checkpoint keys, and a loader for Hugging Face
//! safetensors checkpoints (single file or sharded), proven against
//! transformers' logits on committed tiny checkpoints.

mod budget;
mod checkpoint;
mod cpu_kernels;
mod detector;
mod device;
mod error;
mod forefly;
mod grounding;
mod heads;
mod hf;
mod llama;
mod llama_config;
mod lora;
mod mask;
mod neighbourhood;
mod preset;
mod priming;
mod remote;
mod rope;
mod softmax;
mod stem;
mod tokenizer;
mod trajectory;
mod visual;
mod word_pointer;
mod zero;

pub use checkpoint::{
    CONFIG_FILE, WEIGHTS_FILE, load_checkpoint, load_weights, read_config, save_checkpoint,
    save_weights,
};
pub use detector::{PixelDetector, PixelDetectorConfig, PixelLogits};
pub use device::{DeviceChoice, DeviceSpec};
pub use error::{ModelError, Result};
pub use forefly::{ForeFly, ForeFlyConfig, ForeFlyInput, ForeFlyOutput};
pub use grounding::{DOWN_VIEW, Grounding, TargetGrounding, TargetGroundingConfig};
pub use heads::{ActionHead, ActionHeadConfig, ActionMlp, ActionOutput, HeadStart, HeadVariant};
pub use hf::load_llama;
pub use llama::{DecoderLayer, Llama, Mlp, SelfAttention};
pub use llama_config::LlamaConfig;
pub use lora::{LoraConfig, ParamCounts, param_counts};
pub use mask::{mask, mask_to_device};
pub use preset::Preset;
pub use priming::{ForesightQueries, ForesightQueriesConfig};
pub use remote::{CONNECT_RETRIES_S, REMOTE, remote_device, serve};
pub use rope::{Rope, Rotation};
pub use stem::{ConvStem, ConvStemConfig};
pub use tokenizer::{InstructionTokenizer, PAD_TOKEN};
pub use trajectory::{TrajectoryEncoder, TrajectoryEncoderConfig, body_frame_history};
pub use visual::{TOKENS_PER_VIEW, VisualEncoder, VisualEncoderConfig};
pub use word_pointer::{WordPointer, WordPointerConfig};

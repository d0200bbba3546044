//! The three XR-MBT networks for inference — AGRoL's DiffMLP synthesis with its DDIM sampler,
//! the SPC PointNet encoder–decoder and the residual MPE — with their configs, safetensors
//! weights, CPU kernels and (feature `webgpu`) WebGPU kernels. Builds for wasm32.
//!
//! Weight layout: a linear layer `name` is `name.weight` `[in, out]` (so `y = x · W + b` on
//! row-major activations) and `name.bias` `[out]`; a time-mixing layer is `[W_out, W_in]`;
//! a layer norm is `name.gamma`, `name.beta`.

pub mod config;
pub mod cpu;
#[cfg(feature = "webgpu")]
pub mod gpu;
pub mod layers;
pub mod model;
pub mod mpe;
pub mod pipeline;
pub mod spc;
pub mod synthesis;
pub mod weights;

pub use config::{MpeConfig, SpcConfig, SynthesisConfig};
pub use model::Networks;
pub use weights::{Weights, WeightsError};

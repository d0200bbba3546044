//! Simulation side of xr-mbt: motion import (ASF/AMC, BVH, DeepMimic) retargeted to the
//! canonical skeleton, the Anny body model, the headset / controller / depth-sensor simulator
//! and the dataset builder. The runtime never depends on this crate.

pub mod anny;
pub mod asf;
pub mod body;
pub mod bvh;
pub mod dataset;
pub mod deepmimic;
/// The headset/controller offsets live in core: the runtime applies their inverse.
pub use xrmbt_core::devices;
pub mod error;
pub mod gltf;
pub mod labels;
pub mod motion;
pub mod raster;
pub mod retarget;
pub mod sensor;
pub mod split;

pub use error::{Error, Result};
pub use motion::{load_clip, MotionClip, SourceFormat};

//! Pure maths shared by the runtime, the simulator and training: the canonical 22-joint
//! skeleton, forward kinematics, rotation conversions, heading normalisation, AGRoL's
//! device → joint offsets, 3-point features, depth → point-cloud helpers and AGRoL's metrics.
//!
//! Conventions (see DESIGN.md): right-handed, Y up, metres, seconds (WebXR `local-floor`).
//! The canonical rest pose is a T-pose facing −Z (the viewer's forward) with the subject's
//! left side towards −X, and every joint frame aligned with the world axes.

pub mod depth_legs;
pub mod devices;
pub mod features;
pub mod feet;
pub mod gait;
pub mod heading;
pub mod ik;
pub mod lead;
pub mod metrics;
pub mod points;
pub mod proportions;
pub mod rng;
pub mod rotation;
pub mod skeleton;

/// The networks' frame rate (AGRoL's): motion is resampled to it, display frames are resampled
/// to it, and every per-frame constant of the runtime is in its frames.
pub const MODEL_RATE_HZ: f32 = 60.0;

pub use glam;
pub use heading::HeadingFrame;
pub use rng::Rng;
pub use skeleton::{Joint, Pose, Skeleton, JOINT_NAMES, NUM_JOINTS, PARENTS};

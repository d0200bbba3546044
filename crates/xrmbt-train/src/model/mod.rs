//! The networks in burn for training, laid out exactly like `xrmbt-nn`'s inference code so
//! that [`to_weights`](synthesis::SynthesisNet::to_weights) exports what the runtime loads.

pub mod layers;
pub mod losses;
pub mod mpe;
pub mod normalization;
pub mod spc;
pub mod synthesis;

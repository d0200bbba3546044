//! The `xrmbt` command line's library: data commands, inspection pictures, the networks in
//! burn for training, losses, training windows and loops.

pub mod cli_data;
pub mod ema;
pub mod error;
pub mod eval;
pub mod fit_probe;
pub mod model;
pub mod plot;
pub mod recording;
pub mod render;
pub mod spc_mpe;
pub mod track;
pub mod train;
pub mod windows;

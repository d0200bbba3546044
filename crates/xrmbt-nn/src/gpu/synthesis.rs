//! The synthesis (AGRoL's DiffMLP and its DDIM sampler) as a GPU program.

use super::program::NO_ACTIVATION;
use super::program::{Builder, Command, GpuBlock, GpuLinear, Kernel, Params, ACCUMULATE};
use crate::config::MOTION_DIM;
use crate::synthesis::Synthesis;
use xrmbt_core::features::FEATURE_DIM;

/// The synthesis's buffers and recorded commands.
pub(super) struct SynthesisProgram {
    /// `[W × 54]` 3-point features, written per frame.
    pub(super) sparse: wgpu::Buffer,
    /// `[W × 132]` the session's diffusion noise.
    pub(super) noise: wgpu::Buffer,
    /// `[W × 132]` the sampled pose.
    pub(super) pose: wgpu::Buffer,
    pub(super) commands: Vec<Command>,
}

impl SynthesisProgram {
    /// The sparse half once, then per respaced step (newest noise level first) motion
    /// projection + blocks + output, and the DDIM update between steps.
    pub(super) fn record(g: &Builder, s: &Synthesis) -> Self {
        let (w, d) = (s.config.window, s.config.latent);
        let sparse = g.storage(w * FEATURE_DIM);
        let noise = g.storage(w * MOTION_DIM);
        let xt = g.storage(w * MOTION_DIM);
        let x0 = g.storage(w * MOTION_DIM);
        let pose = g.storage(w * MOTION_DIM);
        let sparse_h = g.storage(w * d);
        let h = g.storage(w * d);
        let a = g.storage(w * d);
        let embeddings = g.upload(&s.step_embeddings.concat());
        let motion_in = GpuLinear::new(g, &s.motion_in);
        let sparse_in = GpuLinear::new(g, &s.sparse_in);
        let output = GpuLinear::new(g, &s.output);
        let blocks: Vec<GpuBlock> = s.blocks.iter().map(|b| GpuBlock::new(g, b)).collect();
        let mut commands = Vec::new();
        g.linear(
            &mut commands,
            &sparse_in,
            &sparse,
            w,
            0,
            &sparse_h,
            NO_ACTIVATION,
        );
        // The regression variant's motion input stays zero.
        if s.config.diffusion {
            Builder::copy(&mut commands, &noise, 0, &xt, 0, w * MOTION_DIM);
        }
        for i in (0..s.steps.len()).rev() {
            Builder::copy(&mut commands, &sparse_h, 0, &h, 0, w * d);
            g.linear(&mut commands, &motion_in, &xt, w, 0, &h, ACCUMULATE);
            for (k, block) in blocks.iter().enumerate() {
                let offset = (i * s.blocks.len() + k) * d;
                block.record(g, &mut commands, &h, &a, w, d, Some((&embeddings, offset)));
            }
            let last = i == 0;
            g.linear(
                &mut commands,
                &output,
                &h,
                w,
                0,
                if last { &pose } else { &x0 },
                NO_ACTIVATION,
            );
            if !last {
                let t = s.steps[i];
                let (ab, ab_next) = (s.alphas_cumprod[t], s.alphas_cumprod[s.steps[i - 1]]);
                let p = Params::ddim(w * MOTION_DIM, ab, ab_next);
                let e = &g.empty;
                g.dispatch(
                    &mut commands,
                    Kernel::Ddim,
                    p,
                    [&x0, e, e, &xt],
                    w * MOTION_DIM,
                );
            }
        }
        Self {
            sparse,
            noise,
            pose,
            commands,
        }
    }
}

//! The residual MPE as a GPU program: over the window, its output added to the synthesis pose
//! of the newest frame only.

use super::program::{Builder, Command, FrameRecorder, GpuBlock, GpuLinear, Kernel, Params};
use super::program::{ACCUMULATE, NO_ACTIVATION, RING_SLOT_OFFSET};
use super::spc::SpcProgram;
use crate::config::MOTION_DIM;
use crate::mpe::Mpe;

/// The MPE's buffers and recorded commands.
pub(super) struct MpeProgram {
    window: usize,
    /// MPE's measured input `[W × (54 + 36)]` (3-point features ‖ IK legs) and its row width
    /// when the model reads the IK legs; MPE reads the synthesis's 3-point features otherwise.
    pub(super) measured: Option<(wgpu::Buffer, usize)>,
    /// The newest frame's pose: synthesis + residual.
    pub(super) pose: wgpu::Buffer,
    commands: Vec<Command>,
    input_uniform: wgpu::Buffer,
}

impl MpeProgram {
    /// `sparse` and `synthesis_pose` are the synthesis's `[W × 54]` input and `[W × 132]`
    /// output; `spc` gives the ring of SPC features.
    pub(super) fn record(
        g: &Builder,
        m: &Mpe,
        sparse: &wgpu::Buffer,
        synthesis_pose: &wgpu::Buffer,
        spc: &SpcProgram,
        window: usize,
    ) -> Self {
        let w = window;
        let mc = &m.config;
        let in_dim = mc.input_dim();
        let input = g.storage(w * in_dim);
        let measured_dim = mc.measured_dim();
        let measured = mc
            .ik_legs
            .then(|| (g.storage(w * measured_dim), measured_dim));
        let pose = g.storage(MOTION_DIM);
        let mut commands = Vec::new();
        let p = Params::mpe_input(w, measured_dim, MOTION_DIM, spc.ring_width);
        let input_uniform = g.dispatch(
            &mut commands,
            Kernel::MpeInput,
            p,
            [
                measured.as_ref().map_or(sparse, |(b, _)| b),
                synthesis_pose,
                &spc.ring_feature,
                &input,
            ],
            w * in_dim,
        );
        let md = mc.latent;
        let mh = g.storage(w * md);
        let ma = g.storage(w * md);
        g.linear(
            &mut commands,
            &GpuLinear::new(g, &m.input),
            &input,
            w,
            0,
            &mh,
            NO_ACTIVATION,
        );
        for block in &m.blocks {
            GpuBlock::new(g, block).record(g, &mut commands, &mh, &ma, w, md, None);
        }
        let newest = 4 * (w - 1) * MOTION_DIM;
        Builder::copy(&mut commands, synthesis_pose, newest, &pose, 0, MOTION_DIM);
        g.linear(
            &mut commands,
            &GpuLinear::new(g, &m.output),
            &mh,
            1,
            w - 1,
            &pose,
            ACCUMULATE,
        );
        Self {
            window,
            measured,
            pose,
            commands,
            input_uniform,
        }
    }

    /// Record one frame; `slot` is the ring slot the frame wrote (the window's oldest is the
    /// one after it).
    pub(super) fn encode_frame(&self, frame: &mut FrameRecorder, slot: usize) {
        let oldest = ((slot + 1) % self.window) as u32;
        let queue = frame.queue;
        queue.write_buffer(&self.input_uniform, RING_SLOT_OFFSET, &oldest.to_le_bytes());
        frame.record(&self.commands);
    }
}

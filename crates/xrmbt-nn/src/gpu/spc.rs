//! The SPC PointNet as a GPU program: the encoder into a ring of per-frame global features,
//! and the decoder's per-point logits from their temporal mean.

use super::program::{f32_bytes, ACCUMULATE, NO_ACTIVATION, RELU, RING_SLOT_OFFSET};
use super::program::{Builder, Command, FrameRecorder, GpuLinear, Kernel, Params};
use crate::config::NUM_CLASSES;
use crate::spc::Spc;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::points::CENTROID_DIM;
use xrmbt_core::skeleton::NUM_JOINTS;

/// The SPC's buffers and recorded commands, and the ring MPE reads.
pub(super) struct SpcProgram {
    window: usize,
    global_dim: usize,
    /// `[P × 3]` body points, written per frame with depth.
    points: wgpu::Buffer,
    /// `[W × global]` the ring of global features.
    ring_global: wgpu::Buffer,
    global_tmp: wgpu::Buffer,
    /// `[W × ring_width]` the ring of SPC features [‖ label centroids] ‖ depth flag (MPE's
    /// input).
    pub(super) ring_feature: wgpu::Buffer,
    /// Width of one ring slot of `ring_feature`.
    pub(super) ring_width: usize,
    /// The global feature of a frame without points.
    zero_global: wgpu::Buffer,
    /// `[P × 23]` the newest frame's logits.
    pub(super) logits: wgpu::Buffer,
    /// Per ring slot: the encoder into that slot.
    encode: Vec<Vec<Command>>,
    decode: Vec<Command>,
    ring_mean_uniform: wgpu::Buffer,
    /// The label centroids' uniform, where the MPE reads them.
    centroids_uniform: Option<wgpu::Buffer>,
}

impl SpcProgram {
    /// `sparse` is the synthesis's `[W × 54]` 3-point features (the decoder reads the newest
    /// frame's); with `centroids` each ring slot also holds the frame's label centroids.
    pub(super) fn record(
        g: &Builder,
        spc: &Spc,
        sparse: &wgpu::Buffer,
        window: usize,
        centroids: bool,
    ) -> Self {
        let w = window;
        let c = &spc.config;
        let global_dim = c.global_dim();
        let feature = c.feature;
        let ring_width = feature + if centroids { CENTROID_DIM } else { 0 } + 1;
        let points = g.storage(c.points * 3);
        let ring_global = g.storage(w * global_dim);
        let ring_feature = g.storage(w * ring_width);
        let logits = g.storage(c.points * NUM_CLASSES);
        let zero_global = g.upload(spc.encode(&vec![0.0; c.points * 3], &mut spc.scratch()));
        let encoder: Vec<GpuLinear> = spc.encoder.iter().map(|l| GpuLinear::new(g, l)).collect();
        let outs: Vec<wgpu::Buffer> = spc
            .encoder
            .iter()
            .map(|l| g.storage(c.points * l.out))
            .collect();
        let feature_layer = GpuLinear::new(g, &spc.feature);
        let mut encode = Vec::new();
        for slot in 0..w {
            let mut program = Vec::new();
            let mut input = &points;
            for (layer, out) in encoder.iter().zip(&outs) {
                g.linear(&mut program, layer, input, c.points, 0, out, RELU);
                input = out;
            }
            let e = &g.empty;
            let p = Params {
                rows: c.points as u32,
                out: global_dim as u32,
                y_offset: (slot * global_dim) as u32,
                ..Default::default()
            };
            g.dispatch(
                &mut program,
                Kernel::MaxPool,
                p,
                [input, e, e, &ring_global],
                global_dim,
            );
            let p = Params {
                rows: 1,
                inp: global_dim as u32,
                out: feature as u32,
                x_offset: (slot * global_dim) as u32,
                y_offset: (slot * ring_width) as u32,
                ..Default::default()
            };
            g.dispatch(
                &mut program,
                Kernel::Linear,
                p,
                [
                    &ring_global,
                    &feature_layer.w,
                    &feature_layer.b,
                    &ring_feature,
                ],
                feature,
            );
            encode.push(program);
        }

        // Decoder: the mean global feature and the frame's 3-point features enter the first
        // layer as a per-frame bias, then the per-point layers on the local features.
        let mut decode = Vec::new();
        let mean = g.storage(global_dim);
        let e = &g.empty;
        let p = Params {
            rows: w as u32,
            inp: c.temporal_frames.min(w) as u32,
            out: global_dim as u32,
            ..Default::default()
        };
        let ring_mean_uniform = g.dispatch(
            &mut decode,
            Kernel::RingMean,
            p,
            [&ring_global, e, e, &mean],
            global_dim,
        );
        let first = &spc.decoder[0];
        let (l, d0) = (c.local_dim(), first.out);
        let first_w = g.upload(&first.w);
        let first_b = g.upload(&first.b);
        let zeros = g.upload(&vec![0.0; d0]);
        let frame_bias = g.storage(d0);
        let p = Params {
            rows: 1,
            inp: global_dim as u32,
            out: d0 as u32,
            w_offset: (l * d0) as u32,
            ..Default::default()
        };
        g.dispatch(
            &mut decode,
            Kernel::Linear,
            p,
            [&mean, &first_w, &first_b, &frame_bias],
            d0,
        );
        let p = Params {
            rows: 1,
            inp: FEATURE_DIM as u32,
            out: d0 as u32,
            flags: ACCUMULATE,
            x_offset: ((w - 1) * FEATURE_DIM) as u32,
            w_offset: ((l + global_dim) * d0) as u32,
            ..Default::default()
        };
        g.dispatch(
            &mut decode,
            Kernel::Linear,
            p,
            [sparse, &first_w, &zeros, &frame_bias],
            d0,
        );
        let mut hidden = g.storage(c.points * d0);
        let p = Params {
            rows: c.points as u32,
            inp: l as u32,
            out: d0 as u32,
            flags: RELU,
            ..Default::default()
        };
        g.dispatch(
            &mut decode,
            Kernel::Linear,
            p,
            [&outs[outs.len() - 2], &first_w, &frame_bias, &hidden],
            c.points * d0,
        );
        for layer in &spc.decoder[1..] {
            let next = g.storage(c.points * layer.out);
            let gl = GpuLinear::new(g, layer);
            g.linear(&mut decode, &gl, &hidden, c.points, 0, &next, RELU);
            hidden = next;
        }
        let gl = GpuLinear::new(g, &spc.logits);
        g.linear(
            &mut decode,
            &gl,
            &hidden,
            c.points,
            0,
            &logits,
            NO_ACTIVATION,
        );
        let centroids_uniform = centroids.then(|| {
            let p = Params {
                rows: c.points as u32,
                inp: feature as u32,
                out: NUM_CLASSES as u32,
                ring_width: ring_width as u32,
                ..Default::default()
            };
            let e = &g.empty;
            let buffers = [&logits, &points, e, &ring_feature];
            g.dispatch(&mut decode, Kernel::LabelCentroids, p, buffers, NUM_JOINTS)
        });
        Self {
            window,
            global_dim,
            points,
            ring_global,
            global_tmp: g.storage(global_dim),
            ring_feature,
            ring_width,
            zero_global,
            logits,
            encode,
            decode,
            ring_mean_uniform,
            centroids_uniform,
        }
    }

    /// Write and record one frame: its points' features into ring slot `slot` (zero features
    /// and flag without points), the whole ring at a session's start, and the logits of a
    /// frame with points.
    pub(super) fn encode_frame(
        &self,
        frame: &mut FrameRecorder,
        points: Option<&[f32]>,
        slot: usize,
        session_start: bool,
    ) {
        let (w, row, g) = (self.window, self.ring_width, self.global_dim);
        let queue = frame.queue;
        if session_start {
            // The window's earlier frames had no depth: zero features and flags.
            queue.write_buffer(&self.ring_feature, 0, &vec![0u8; 4 * w * row]);
        }
        match points {
            Some(points) => {
                queue.write_buffer(&self.points, 0, &f32_bytes(points));
                let flag_at = (4 * (slot * row + row - 1)) as u64;
                queue.write_buffer(&self.ring_feature, flag_at, &1.0f32.to_le_bytes());
                frame.record(&self.encode[slot]);
            }
            None => {
                let row_at = (4 * slot * row) as u64;
                queue.write_buffer(&self.ring_feature, row_at, &vec![0u8; 4 * row]);
                frame.encoder.copy_buffer_to_buffer(
                    &self.zero_global,
                    0,
                    &self.ring_global,
                    (4 * slot * g) as u64,
                    Some((4 * g) as u64),
                );
            }
        }
        if session_start {
            // Every other slot starts with this frame's global feature (a buffer cannot be
            // copied onto itself, hence the detour).
            let bytes = Some((4 * g) as u64);
            let from = (4 * slot * g) as u64;
            let encoder = &mut frame.encoder;
            encoder.copy_buffer_to_buffer(&self.ring_global, from, &self.global_tmp, 0, bytes);
            for other in (0..w).filter(|&k| k != slot) {
                let to = (4 * other * g) as u64;
                encoder.copy_buffer_to_buffer(&self.global_tmp, 0, &self.ring_global, to, bytes);
            }
        }
        if points.is_some() {
            let slot = (slot as u32).to_le_bytes();
            queue.write_buffer(&self.ring_mean_uniform, RING_SLOT_OFFSET, &slot);
            if let Some(uniform) = &self.centroids_uniform {
                queue.write_buffer(uniform, RING_SLOT_OFFSET, &slot);
            }
            frame.record(&self.decode);
        }
    }
}

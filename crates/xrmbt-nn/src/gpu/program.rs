//! What every network's GPU program is made of: the kernels of `kernels.wgsl`, their uniform,
//! the recorded commands of a frame, and the builder that makes buffers and records
//! dispatches. The numbers the WGSL shares with Rust (workgroup size, flag bits, the uniform's
//! fields) are written here once and emitted into the shader's source.

use crate::cpu::LAYER_NORM_EPSILON;
use crate::layers::{Linear, MlpBlock};
use wgpu::util::DeviceExt;

const KERNELS: &str = include_str!("kernels.wgsl");

/// Invocations per workgroup of every kernel.
const WORKGROUP_SIZE: u32 = 64;

/// `Params::flags` bits 0–1: the activation applied before storing.
pub(super) const NO_ACTIVATION: u32 = 0;
pub(super) const SILU: u32 = 1;
pub(super) const RELU: u32 = 2;
const ACTIVATION_MASK: u32 = 3;
/// `Params::flags` bit 2: add to the output instead of overwriting it.
pub(super) const ACCUMULATE: u32 = 4;

/// Defines the kernels' uniform once, as the Rust struct and as its WGSL declaration.
macro_rules! uniform_struct {
    ($(#[$meta:meta])* struct $name:ident { $($(#[doc = $doc:literal])* $field:ident: $ty:ident,)* }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default)]
        pub(super) struct $name {
            $($(#[doc = $doc])* pub(super) $field: $ty,)*
        }

        impl $name {
            const WGSL: &'static str = concat!(
                "struct ", stringify!($name), " {\n",
                $("    ", stringify!($field), ": ", stringify!($ty), ",\n",)*
                "}\n"
            );

            /// The uniform's bytes as the shader reads them (little-endian, no padding).
            fn bytes(&self) -> Vec<u8> {
                let mut bytes = Vec::with_capacity(std::mem::size_of::<Self>());
                $(bytes.extend_from_slice(&self.$field.to_le_bytes());)*
                bytes
            }
        }
    };
}

uniform_struct! {
    /// The kernels' uniform (`p` in the WGSL): sizes, offsets (in floats) and constants; each
    /// kernel's comment says which fields it reads.
    struct Params {
        rows: u32,
        /// Input width (a linear layer's inputs, a time mix's input frames).
        inp: u32,
        /// Output width.
        out: u32,
        /// Activation and accumulate bits.
        flags: u32,
        x_offset: u32,
        w_offset: u32,
        y_offset: u32,
        /// The ring slot of the newest frame (`ring_mean`, `label_centroids`) or of the
        /// window's oldest (`mpe_input`); rewritten per frame.
        ring_slot: u32,
        /// `mpe_input`, `label_centroids`: the width of one ring slot (SPC feature [‖ label
        /// centroids] ‖ depth flag).
        ring_width: u32,
        padding0: u32,
        padding1: u32,
        padding2: u32,
        c0: f32,
        c1: f32,
        c2: f32,
        c3: f32,
    }
}

impl Params {
    /// `mpe_input`'s uniform: `frames` rows of [measured ‖ synthesis pose ‖ ring slot], each
    /// part this many floats wide.
    pub(super) fn mpe_input(frames: usize, measured: usize, pose: usize, ring: usize) -> Self {
        Self {
            rows: frames as u32,
            inp: measured as u32,
            out: pose as u32,
            ring_width: ring as u32,
            ..Default::default()
        }
    }

    /// `ddim`'s uniform: `values` floats from noise level ᾱ to the next step's ᾱ'.
    pub(super) fn ddim(values: usize, alpha_bar: f64, alpha_bar_next: f64) -> Self {
        Self {
            out: values as u32,
            c0: alpha_bar_next.sqrt() as f32,
            c1: (1.0 - alpha_bar_next).sqrt() as f32,
            c2: alpha_bar.sqrt() as f32,
            c3: (1.0 - alpha_bar).sqrt() as f32,
            ..Default::default()
        }
    }
}

/// Byte offset of `ring_slot` in the uniform, for its per-frame rewrite.
pub(super) const RING_SLOT_OFFSET: u64 = std::mem::offset_of!(Params, ring_slot) as u64;

/// The WGSL source: the shared constants and the uniform's declaration, then the kernels.
pub(super) fn shader_source() -> String {
    format!(
        "const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;\n\
         const ACTIVATION_MASK: u32 = {ACTIVATION_MASK}u;\n\
         const SILU: u32 = {SILU}u;\n\
         const RELU: u32 = {RELU}u;\n\
         const ACCUMULATE: u32 = {ACCUMULATE}u;\n\
         const LAYER_NORM_EPSILON: f32 = {LAYER_NORM_EPSILON:e};\n\
         {}\n{KERNELS}",
        Params::WGSL
    )
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kernel {
    Linear = 0,
    TimeMix,
    LayerNorm,
    AddRows,
    Ddim,
    MaxPool,
    RingMean,
    MpeInput,
    LabelCentroids,
}

impl Kernel {
    pub(super) const ALL: [Kernel; 9] = [
        Kernel::Linear,
        Kernel::TimeMix,
        Kernel::LayerNorm,
        Kernel::AddRows,
        Kernel::Ddim,
        Kernel::MaxPool,
        Kernel::RingMean,
        Kernel::MpeInput,
        Kernel::LabelCentroids,
    ];

    pub(super) fn entry_point(self) -> &'static str {
        match self {
            Kernel::Linear => "linear",
            Kernel::TimeMix => "time_mix",
            Kernel::LayerNorm => "layer_norm",
            Kernel::AddRows => "add_rows",
            Kernel::Ddim => "ddim",
            Kernel::MaxPool => "max_pool",
            Kernel::RingMean => "ring_mean",
            Kernel::MpeInput => "mpe_input",
            Kernel::LabelCentroids => "label_centroids",
        }
    }
}

/// A recorded GPU command of a frame.
pub(super) enum Command {
    Dispatch {
        kernel: Kernel,
        bind_group: wgpu::BindGroup,
        workgroups: u32,
    },
    Copy {
        src: wgpu::Buffer,
        src_offset: u64,
        dst: wgpu::Buffer,
        dst_offset: u64,
        floats: u64,
    },
}

pub(super) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Makes the buffers and records the dispatches of the programs.
pub(super) struct Builder {
    pub(super) device: wgpu::Device,
    pub(super) layout: wgpu::BindGroupLayout,
    /// Bound where a kernel reads nothing.
    pub(super) empty: wgpu::Buffer,
}

impl Builder {
    /// The bind-group layout every kernel shares and a builder on it.
    pub(super) fn new(device: &wgpu::Device) -> Self {
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("xr-mbt kernels"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage(1, true),
                storage(2, true),
                storage(3, true),
                storage(4, false),
            ],
        });
        let empty = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        Self {
            device: device.clone(),
            layout,
            empty,
        }
    }

    /// One compute pipeline per kernel, indexed by `Kernel as usize`.
    pub(super) fn pipelines(&self) -> Vec<wgpu::ComputePipeline> {
        let device = &self.device;
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&self.layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kernels.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shader_source().into()),
        });
        Kernel::ALL
            .iter()
            .map(|k| {
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(k.entry_point()),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some(k.entry_point()),
                    compilation_options: Default::default(),
                    cache: None,
                })
            })
            .collect()
    }

    pub(super) fn storage(&self, floats: usize) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (4 * floats.max(1)) as u64,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    pub(super) fn upload(&self, data: &[f32]) -> wgpu::Buffer {
        let bytes = if data.is_empty() {
            vec![0u8; 4]
        } else {
            f32_bytes(data)
        };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: &bytes,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// Record one dispatch over `threads` invocations with `buffers` (x, w, bias, y) as the
    /// kernel's bindings 1–4; returns its uniform (for per-frame values such as ring indices).
    pub(super) fn dispatch(
        &self,
        program: &mut Vec<Command>,
        kernel: Kernel,
        params: Params,
        buffers: [&wgpu::Buffer; 4],
        threads: usize,
    ) -> wgpu::Buffer {
        let uniform = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: &params.bytes(),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
        let [x, w, b, y] = buffers;
        let entries = [&uniform, x, w, b, y]
            .iter()
            .enumerate()
            .map(|(i, buffer)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: buffer.as_entire_binding(),
            })
            .collect::<Vec<_>>();
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.layout,
            entries: &entries,
        });
        program.push(Command::Dispatch {
            kernel,
            bind_group,
            workgroups: (threads as u32).div_ceil(WORKGROUP_SIZE).max(1),
        });
        uniform
    }

    /// `y = act(x · W + b)` over `rows` rows from row `x_row` of `x`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn linear(
        &self,
        program: &mut Vec<Command>,
        layer: &GpuLinear,
        x: &wgpu::Buffer,
        rows: usize,
        x_row: usize,
        y: &wgpu::Buffer,
        flags: u32,
    ) {
        let params = Params {
            rows: rows as u32,
            inp: layer.inp as u32,
            out: layer.out as u32,
            flags,
            x_offset: (x_row * layer.inp) as u32,
            ..Default::default()
        };
        self.dispatch(
            program,
            Kernel::Linear,
            params,
            [x, &layer.w, &layer.b, y],
            rows * layer.out,
        );
    }

    pub(super) fn copy(
        program: &mut Vec<Command>,
        src: &wgpu::Buffer,
        src_offset: usize,
        dst: &wgpu::Buffer,
        dst_offset: usize,
        floats: usize,
    ) {
        program.push(Command::Copy {
            src: src.clone(),
            src_offset: src_offset as u64,
            dst: dst.clone(),
            dst_offset: dst_offset as u64,
            floats: floats as u64,
        });
    }
}

/// One frame's recording: the queue for its writes, its command encoder and the kernels'
/// pipelines.
pub(super) struct FrameRecorder<'a> {
    pub(super) queue: &'a wgpu::Queue,
    pub(super) encoder: wgpu::CommandEncoder,
    pipelines: &'a [wgpu::ComputePipeline],
}

impl<'a> FrameRecorder<'a> {
    pub(super) fn new(
        device: &wgpu::Device,
        queue: &'a wgpu::Queue,
        pipelines: &'a [wgpu::ComputePipeline],
    ) -> Self {
        let encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        Self {
            queue,
            encoder,
            pipelines,
        }
    }

    /// Record a program: consecutive dispatches share a compute pass.
    pub(super) fn record(&mut self, program: &[Command]) {
        let mut i = 0;
        while i < program.len() {
            if let Command::Copy {
                src,
                src_offset,
                dst,
                dst_offset,
                floats,
            } = &program[i]
            {
                let bytes = Some(4 * floats);
                self.encoder
                    .copy_buffer_to_buffer(src, *src_offset, dst, *dst_offset, bytes);
                i += 1;
                continue;
            }
            let mut pass = self
                .encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            while let Some(Command::Dispatch {
                kernel,
                bind_group,
                workgroups,
            }) = program.get(i)
            {
                pass.set_pipeline(&self.pipelines[*kernel as usize]);
                pass.set_bind_group(0, bind_group, &[]);
                pass.dispatch_workgroups(*workgroups, 1, 1);
                i += 1;
            }
        }
    }
}

/// A linear layer's weights on the GPU.
pub(super) struct GpuLinear {
    pub(super) w: wgpu::Buffer,
    pub(super) b: wgpu::Buffer,
    pub(super) inp: usize,
    pub(super) out: usize,
}

impl GpuLinear {
    pub(super) fn new(g: &Builder, l: &Linear) -> Self {
        Self {
            w: g.upload(&l.w),
            b: g.upload(&l.b),
            inp: l.inp,
            out: l.out,
        }
    }
}

/// An MLP block's weights on the GPU (the synthesis's and MPE's blocks).
pub(super) struct GpuBlock {
    gamma0: wgpu::Buffer,
    beta0: wgpu::Buffer,
    time_m: wgpu::Buffer,
    time_b: wgpu::Buffer,
    gamma1: wgpu::Buffer,
    beta1: wgpu::Buffer,
    fc: GpuLinear,
}

impl GpuBlock {
    pub(super) fn new(g: &Builder, b: &MlpBlock) -> Self {
        Self {
            gamma0: g.upload(&b.norm0.gamma),
            beta0: g.upload(&b.norm0.beta),
            time_m: g.upload(&b.time.m),
            time_b: g.upload(&b.time.b),
            gamma1: g.upload(&b.norm1.gamma),
            beta1: g.upload(&b.norm1.beta),
            fc: GpuLinear::new(g, &b.fc),
        }
    }

    /// The block on `h` `[frames × dim]` in place (`a` is scratch of its size), after adding
    /// the embedding at `embedding.1` of `embedding.0` when given.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn record(
        &self,
        g: &Builder,
        program: &mut Vec<Command>,
        h: &wgpu::Buffer,
        a: &wgpu::Buffer,
        frames: usize,
        dim: usize,
        embedding: Option<(&wgpu::Buffer, usize)>,
    ) {
        let empty = &g.empty;
        let rows = |r: usize| Params {
            rows: r as u32,
            out: dim as u32,
            ..Default::default()
        };
        if let Some((e, offset)) = embedding {
            let p = Params {
                x_offset: offset as u32,
                ..rows(frames)
            };
            g.dispatch(
                program,
                Kernel::AddRows,
                p,
                [e, empty, empty, h],
                frames * dim,
            );
        }
        let norm = |program: &mut Vec<Command>, gamma, beta| {
            g.dispatch(
                program,
                Kernel::LayerNorm,
                rows(frames),
                [h, gamma, beta, a],
                frames,
            );
        };
        norm(program, &self.gamma0, &self.beta0);
        let p = Params {
            inp: frames as u32,
            flags: SILU | ACCUMULATE,
            ..rows(frames)
        };
        g.dispatch(
            program,
            Kernel::TimeMix,
            p,
            [a, &self.time_m, &self.time_b, h],
            frames * dim,
        );
        norm(program, &self.gamma1, &self.beta1);
        g.linear(program, &self.fc, a, frames, 0, h, SILU | ACCUMULATE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uniform_is_packed_as_declared() {
        let p = Params {
            rows: 1,
            ring_slot: 7,
            c3: 2.0,
            ..Default::default()
        };
        let bytes = p.bytes();
        // WGSL's uniform layout rules want a struct size that is a multiple of 16.
        assert_eq!(bytes.len(), std::mem::size_of::<Params>());
        assert_eq!(bytes.len() % 16, 0);
        let at = RING_SLOT_OFFSET as usize;
        assert_eq!(&bytes[at..at + 4], &7u32.to_le_bytes());
        assert_eq!(&bytes[bytes.len() - 4..], &2.0f32.to_le_bytes());
        assert!(Params::WGSL.contains("    ring_slot: u32,\n"));
    }

    #[test]
    fn the_shader_source_starts_with_the_shared_numbers() {
        let source = shader_source();
        assert!(source.starts_with("const WORKGROUP_SIZE: u32 = 64u;"));
        assert!(source.contains("const LAYER_NORM_EPSILON: f32 = 1e-5;"));
        assert!(source.contains("struct Params {"));
        // The kernels use the emitted names, not their own copies of the numbers.
        assert!(!KERNELS.contains("struct Params {"));
        assert!(!KERNELS.contains("workgroup_size(64)"));
    }
}

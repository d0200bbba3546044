//! The WebGPU backend (wgpu + the WGSL kernels of `gpu/kernels.wgsl`): the three networks of
//! one model frame as one submission. Weights live on the GPU; every buffer, uniform and bind
//! group is made once at load, so a frame writes its inputs (the window's 3-point features, the
//! body points, two ring indices), records the prepared dispatches and reads back one small
//! buffer: the synthesis pose and the MPE pose of the newest frame and the SPC logits.
//!
//! The maths is the CPU backend's (same folded layers, same ring of SPC features); a test
//! checks both agree within 1e-3 on lavapipe.

use crate::config::{MOTION_DIM, NUM_CLASSES};
use crate::layers::{Linear, MlpBlock};
use crate::pipeline::Networks;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use wgpu::util::DeviceExt;
use xrmbt_core::features::FEATURE_DIM;

const KERNELS: &str = include_str!("gpu/kernels.wgsl");
const WORKGROUP: u32 = 64;

/// Why the WebGPU backend could not start or run.
#[derive(Debug, Clone, PartialEq)]
pub struct GpuError(pub String);

impl std::fmt::Display for GpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WebGPU: {}", self.0)
    }
}

impl std::error::Error for GpuError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kernel {
    Linear = 0,
    TimeMix,
    LayerNorm,
    AddRows,
    Ddim,
    MaxPool,
    RingMean,
    MpeInput,
}

impl Kernel {
    const ALL: [Kernel; 8] = [
        Kernel::Linear,
        Kernel::TimeMix,
        Kernel::LayerNorm,
        Kernel::AddRows,
        Kernel::Ddim,
        Kernel::MaxPool,
        Kernel::RingMean,
        Kernel::MpeInput,
    ];

    fn entry_point(self) -> &'static str {
        match self {
            Kernel::Linear => "linear",
            Kernel::TimeMix => "time_mix",
            Kernel::LayerNorm => "layer_norm",
            Kernel::AddRows => "add_rows",
            Kernel::Ddim => "ddim",
            Kernel::MaxPool => "max_pool",
            Kernel::RingMean => "ring_mean",
            Kernel::MpeInput => "mpe_input",
        }
    }
}

const NO_ACTIVATION: u32 = 0;
const SILU: u32 = 1;
const RELU: u32 = 2;
const ACCUMULATE: u32 = 4;

/// The kernels' uniform (`Params` in the WGSL).
#[derive(Clone, Copy, Debug, Default)]
struct Params {
    rows: u32,
    inp: u32,
    out: u32,
    flags: u32,
    x_off: u32,
    w_off: u32,
    y_off: u32,
    extra: u32,
    c: [f32; 4],
}

impl Params {
    fn bytes(&self) -> [u8; 48] {
        let mut b = [0u8; 48];
        let ints = [
            self.rows, self.inp, self.out, self.flags, self.x_off, self.w_off, self.y_off,
            self.extra,
        ];
        for (i, v) in ints.iter().enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        for (i, v) in self.c.iter().enumerate() {
            b[32 + 4 * i..36 + 4 * i].copy_from_slice(&v.to_le_bytes());
        }
        b
    }
}

/// A recorded GPU command of a frame.
enum Command {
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

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Device, queue and the kernels' pipelines; builds the programs.
struct Builder {
    device: wgpu::Device,
    layout: wgpu::BindGroupLayout,
    /// Bound where a kernel reads nothing.
    empty: wgpu::Buffer,
}

impl Builder {
    fn storage(&self, floats: usize) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (4 * floats.max(1)) as u64,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn upload(&self, data: &[f32]) -> wgpu::Buffer {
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

    /// Record one dispatch over `threads` invocations; returns its uniform (for per-frame
    /// values such as ring indices).
    #[allow(clippy::too_many_arguments)]
    fn dispatch(
        &self,
        program: &mut Vec<Command>,
        kernel: Kernel,
        params: Params,
        x: &wgpu::Buffer,
        w: &wgpu::Buffer,
        b: &wgpu::Buffer,
        y: &wgpu::Buffer,
        threads: usize,
    ) -> wgpu::Buffer {
        let uniform = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: &params.bytes(),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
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
            workgroups: (threads as u32).div_ceil(WORKGROUP).max(1),
        });
        uniform
    }

    /// `y = act(x · W + b)` over `rows` rows (see `Params` for the offsets).
    #[allow(clippy::too_many_arguments)]
    fn linear(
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
            x_off: (x_row * layer.inp) as u32,
            ..Default::default()
        };
        self.dispatch(
            program,
            Kernel::Linear,
            params,
            x,
            &layer.w,
            &layer.b,
            y,
            rows * layer.out,
        );
    }

    fn copy(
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

struct GpuLinear {
    w: wgpu::Buffer,
    b: wgpu::Buffer,
    inp: usize,
    out: usize,
}

impl GpuLinear {
    fn new(g: &Builder, l: &Linear) -> Self {
        Self {
            w: g.upload(&l.w),
            b: g.upload(&l.b),
            inp: l.inp,
            out: l.out,
        }
    }
}

struct GpuBlock {
    gamma0: wgpu::Buffer,
    beta0: wgpu::Buffer,
    time_m: wgpu::Buffer,
    time_b: wgpu::Buffer,
    gamma1: wgpu::Buffer,
    beta1: wgpu::Buffer,
    fc: GpuLinear,
}

impl GpuBlock {
    fn new(g: &Builder, b: &MlpBlock) -> Self {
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
    fn record(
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
                x_off: offset as u32,
                ..rows(frames)
            };
            g.dispatch(
                program,
                Kernel::AddRows,
                p,
                e,
                empty,
                empty,
                h,
                frames * dim,
            );
        }
        let norm = |program: &mut Vec<Command>, gamma, beta| {
            g.dispatch(
                program,
                Kernel::LayerNorm,
                rows(frames),
                h,
                gamma,
                beta,
                a,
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
            a,
            &self.time_m,
            &self.time_b,
            h,
            frames * dim,
        );
        norm(program, &self.gamma1, &self.beta1);
        g.linear(program, &self.fc, a, frames, 0, h, SILU | ACCUMULATE);
    }
}

/// The networks on the GPU, with the per-session state the CPU backend keeps in the pipeline
/// (diffusion noise, the ring of SPC global features and MPE features).
pub struct GpuNetworks {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipelines: Vec<wgpu::ComputePipeline>,
    /// What the adapter says it is (e.g. "llvmpipe (Vulkan)", "SwiftShader (WebGPU)").
    pub adapter: String,
    window: usize,
    global_dim: usize,
    /// Ring row: SPC feature ‖ depth flag.
    ring_row: usize,
    sparse: wgpu::Buffer,
    /// MPE's measured input `[W × (54 + 36)]` (3-point features ‖ IK legs) when its model
    /// reads the IK legs; MPE reads `sparse` otherwise.
    measured: Option<(wgpu::Buffer, usize)>,
    noise: wgpu::Buffer,
    points_buffer: wgpu::Buffer,
    ring_global: wgpu::Buffer,
    global_tmp: wgpu::Buffer,
    ring_feature: wgpu::Buffer,
    zero_global: wgpu::Buffer,
    logits: wgpu::Buffer,
    staging: wgpu::Buffer,
    staging_floats: usize,
    synthesis: Vec<Command>,
    /// Per ring slot: the SPC encoder into that slot.
    spc_encode: Vec<Vec<Command>>,
    spc_decode: Vec<Command>,
    ring_mean_uniform: Option<wgpu::Buffer>,
    mpe: Vec<Command>,
    mpe_input_uniform: Option<wgpu::Buffer>,
    readback: Vec<Command>,
    /// The first validation or device error since the last frame (nothing may panic).
    errors: Arc<Mutex<Option<String>>>,
}

/// One model frame for [`GpuNetworks::run`].
pub struct GpuFrame<'a> {
    /// `[W × 54]` 3-point features, oldest first.
    pub sparse: &'a [f32],
    /// `[W × measured_dim]` MPE's measured input (3-point features ‖ IK legs), required when
    /// the MPE reads the IK legs (`MpeConfig::ik_legs`), ignored otherwise.
    pub measured: Option<&'a [f32]>,
    /// `[P × 3]` body points in the heading frame, or `None` without depth.
    pub points: Option<&'a [f32]>,
    /// The ring slot this frame writes (the window's oldest).
    pub slot: usize,
    /// The first frame of a session: every other slot gets this frame's global feature.
    pub session_start: bool,
    /// Draw the session's diffusion noise anew (`[W × 132]`).
    pub noise: Option<&'a [f32]>,
}

/// What a model frame gives back.
pub struct GpuResult {
    /// Synthesis pose of the newest frame (6D per joint).
    pub y_last: Vec<f32>,
    /// MPE pose of the newest frame; empty without depth networks.
    pub z_last: Vec<f32>,
    /// SPC logits `[P × 23]` when the frame had points.
    pub logits: Option<Vec<f32>>,
}

impl GpuNetworks {
    /// Start the backend on the default adapter (natively: `WGPU_BACKEND` picks Vulkan / GL;
    /// in the browser: WebGPU) and upload the networks.
    pub async fn new(nets: &Networks) -> Result<Self, GpuError> {
        #[cfg(target_arch = "wasm32")]
        let descriptor = wgpu::InstanceDescriptor {
            backends: wgpu::Backends::BROWSER_WEBGPU,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        };
        #[cfg(not(target_arch = "wasm32"))]
        let descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // wgpu's browser instance panics where there is no `navigator.gpu` to reach (Node, a
        // shared worker), and a panic kills the wasm module: ask first.
        #[cfg(target_arch = "wasm32")]
        if !wgpu::util::is_browser_webgpu_supported().await {
            return Err(GpuError(
                "no WebGPU here: navigator.gpu is missing or gives no adapter".into(),
            ));
        }
        let instance = wgpu::Instance::new(descriptor);
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError(format!("no adapter: {e}")))?;
        let info = adapter.get_info();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("xr-mbt"),
                required_features: wgpu::Features::empty(),
                required_limits: wgpu::Limits::downlevel_defaults(),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError(format!("no device: {e}")))?;
        let name = if info.name.is_empty() {
            "unnamed adapter".to_string()
        } else {
            info.name.clone()
        };
        // Errors are collected, never raised: wgpu's default handler panics.
        let errors = Arc::new(Mutex::new(None));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut first = sink.lock().unwrap_or_else(|p| p.into_inner());
            first.get_or_insert_with(|| e.to_string());
        }));
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut networks =
            Self::with_device(nets, device, queue, format!("{name} ({:?})", info.backend));
        if let Some(e) = scope.pop().await {
            return Err(GpuError(format!("setting up the kernels: {e}")));
        }
        networks.errors = errors;
        Ok(networks)
    }

    fn with_device(
        nets: &Networks,
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter: String,
    ) -> Self {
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
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kernels.wgsl"),
            source: wgpu::ShaderSource::Wgsl(KERNELS.into()),
        });
        let pipelines = Kernel::ALL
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
            .collect();
        let empty = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let g = Builder {
            device: device.clone(),
            layout,
            empty,
        };

        // Synthesis: the sparse half once, then per respaced step (newest noise level first)
        // motion projection + blocks + output, and the DDIM update between steps.
        let s = &nets.synthesis;
        let (w, d) = (s.config.window, s.config.latent);
        let sparse = g.storage(w * FEATURE_DIM);
        let noise = g.storage(w * MOTION_DIM);
        let xt = g.storage(w * MOTION_DIM);
        let x0 = g.storage(w * MOTION_DIM);
        let y = g.storage(w * MOTION_DIM);
        let sparse_h = g.storage(w * d);
        let h = g.storage(w * d);
        let a = g.storage(w * d);
        let embeddings = g.upload(&s.step_embeddings.concat());
        let motion_in = GpuLinear::new(&g, &s.motion_in);
        let sparse_in = GpuLinear::new(&g, &s.sparse_in);
        let output = GpuLinear::new(&g, &s.output);
        let blocks: Vec<GpuBlock> = s.blocks.iter().map(|b| GpuBlock::new(&g, b)).collect();
        let mut synthesis = Vec::new();
        g.linear(
            &mut synthesis,
            &sparse_in,
            &sparse,
            w,
            0,
            &sparse_h,
            NO_ACTIVATION,
        );
        // The regression variant's motion input stays zero.
        if s.config.diffusion {
            Builder::copy(&mut synthesis, &noise, 0, &xt, 0, w * MOTION_DIM);
        }
        for i in (0..s.steps.len()).rev() {
            Builder::copy(&mut synthesis, &sparse_h, 0, &h, 0, w * d);
            g.linear(&mut synthesis, &motion_in, &xt, w, 0, &h, ACCUMULATE);
            for (k, block) in blocks.iter().enumerate() {
                let offset = (i * s.blocks.len() + k) * d;
                block.record(
                    &g,
                    &mut synthesis,
                    &h,
                    &a,
                    w,
                    d,
                    Some((&embeddings, offset)),
                );
            }
            let last = i == 0;
            g.linear(
                &mut synthesis,
                &output,
                &h,
                w,
                0,
                if last { &y } else { &x0 },
                NO_ACTIVATION,
            );
            if !last {
                let t = s.steps[i];
                let (ab, ab_prev) = (s.alphas_cumprod[t], s.alphas_cumprod[s.steps[i - 1]]);
                let p = Params {
                    out: (w * MOTION_DIM) as u32,
                    c: [
                        ab_prev.sqrt() as f32,
                        (1.0 - ab_prev).sqrt() as f32,
                        ab.sqrt() as f32,
                        (1.0 - ab).sqrt() as f32,
                    ],
                    ..Default::default()
                };
                let e = &g.empty;
                g.dispatch(
                    &mut synthesis,
                    Kernel::Ddim,
                    p,
                    &x0,
                    e,
                    e,
                    &xt,
                    w * MOTION_DIM,
                );
            }
        }

        // SPC and MPE.
        let mut spc_encode = Vec::new();
        let mut spc_decode = Vec::new();
        let mut mpe = Vec::new();
        let (mut ring_mean_uniform, mut mpe_input_uniform) = (None, None);
        let mut measured = None;
        let points = nets.spc.as_ref().map_or(0, |c| c.config.points);
        let global_dim = nets.spc.as_ref().map_or(0, |c| c.config.global_dim());
        let feature = nets.spc.as_ref().map_or(0, |c| c.config.feature);
        let ring_row = feature + 1;
        let points_buffer = g.storage(points * 3);
        let ring_global = g.storage(w * global_dim);
        let ring_feature = g.storage(w * ring_row);
        let logits = g.storage(points * NUM_CLASSES);
        let z = g.storage(MOTION_DIM);
        let mut zero_global = g.storage(1);
        if let (Some(spc), Some(m)) = (&nets.spc, &nets.mpe) {
            let c = &spc.config;
            zero_global = g.upload(spc.encode(&vec![0.0; c.points * 3], &mut spc.scratch()));
            let encoder: Vec<GpuLinear> =
                spc.encoder.iter().map(|l| GpuLinear::new(&g, l)).collect();
            let outs: Vec<wgpu::Buffer> = spc
                .encoder
                .iter()
                .map(|l| g.storage(c.points * l.out))
                .collect();
            let feature_layer = GpuLinear::new(&g, &spc.feature);
            for slot in 0..w {
                let mut program = Vec::new();
                let mut input = &points_buffer;
                for (layer, out) in encoder.iter().zip(&outs) {
                    g.linear(&mut program, layer, input, c.points, 0, out, RELU);
                    input = out;
                }
                let e = &g.empty;
                let p = Params {
                    rows: c.points as u32,
                    out: global_dim as u32,
                    y_off: (slot * global_dim) as u32,
                    ..Default::default()
                };
                g.dispatch(
                    &mut program,
                    Kernel::MaxPool,
                    p,
                    input,
                    e,
                    e,
                    &ring_global,
                    global_dim,
                );
                let p = Params {
                    rows: 1,
                    inp: global_dim as u32,
                    out: feature as u32,
                    x_off: (slot * global_dim) as u32,
                    y_off: (slot * ring_row) as u32,
                    ..Default::default()
                };
                g.dispatch(
                    &mut program,
                    Kernel::Linear,
                    p,
                    &ring_global,
                    &feature_layer.w,
                    &feature_layer.b,
                    &ring_feature,
                    feature,
                );
                spc_encode.push(program);
            }
            // Decoder: the mean global feature and the frame's 3-point features enter the first
            // layer as a per-frame bias, then the per-point layers on the local features.
            let mean = g.storage(global_dim);
            let e = &g.empty;
            let p = Params {
                rows: w as u32,
                inp: c.temporal_frames.min(w) as u32,
                out: global_dim as u32,
                ..Default::default()
            };
            ring_mean_uniform = Some(g.dispatch(
                &mut spc_decode,
                Kernel::RingMean,
                p,
                &ring_global,
                e,
                e,
                &mean,
                global_dim,
            ));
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
                w_off: (l * d0) as u32,
                ..Default::default()
            };
            g.dispatch(
                &mut spc_decode,
                Kernel::Linear,
                p,
                &mean,
                &first_w,
                &first_b,
                &frame_bias,
                d0,
            );
            let p = Params {
                rows: 1,
                inp: FEATURE_DIM as u32,
                out: d0 as u32,
                flags: ACCUMULATE,
                x_off: ((w - 1) * FEATURE_DIM) as u32,
                w_off: ((l + global_dim) * d0) as u32,
                ..Default::default()
            };
            g.dispatch(
                &mut spc_decode,
                Kernel::Linear,
                p,
                &sparse,
                &first_w,
                &zeros,
                &frame_bias,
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
                &mut spc_decode,
                Kernel::Linear,
                p,
                &outs[outs.len() - 2],
                &first_w,
                &frame_bias,
                &hidden,
                c.points * d0,
            );
            for layer in &spc.decoder[1..] {
                let next = g.storage(c.points * layer.out);
                let gl = GpuLinear::new(&g, layer);
                g.linear(&mut spc_decode, &gl, &hidden, c.points, 0, &next, RELU);
                hidden = next;
            }
            let gl = GpuLinear::new(&g, &spc.logits);
            g.linear(
                &mut spc_decode,
                &gl,
                &hidden,
                c.points,
                0,
                &logits,
                NO_ACTIVATION,
            );

            // MPE over the window; its output only for the newest frame, added to y there.
            let mc = &m.config;
            let in_dim = mc.input_dim();
            let input = g.storage(w * in_dim);
            let xd = mc.measured_dim();
            if mc.ik_legs {
                measured = Some((g.storage(w * xd), xd));
            }
            let p = Params {
                rows: w as u32,
                inp: ring_row as u32,
                x_off: xd as u32,
                w_off: MOTION_DIM as u32,
                ..Default::default()
            };
            mpe_input_uniform = Some(g.dispatch(
                &mut mpe,
                Kernel::MpeInput,
                p,
                measured.as_ref().map_or(&sparse, |(b, _)| b),
                &y,
                &ring_feature,
                &input,
                w * in_dim,
            ));
            let md = mc.latent;
            let mh = g.storage(w * md);
            let ma = g.storage(w * md);
            g.linear(
                &mut mpe,
                &GpuLinear::new(&g, &m.input),
                &input,
                w,
                0,
                &mh,
                NO_ACTIVATION,
            );
            for block in &m.blocks {
                GpuBlock::new(&g, block).record(&g, &mut mpe, &mh, &ma, w, md, None);
            }
            Builder::copy(&mut mpe, &y, 4 * (w - 1) * MOTION_DIM, &z, 0, MOTION_DIM);
            g.linear(
                &mut mpe,
                &GpuLinear::new(&g, &m.output),
                &mh,
                1,
                w - 1,
                &z,
                ACCUMULATE,
            );
        }

        // Read back: y (newest frame) ‖ z ‖ logits.
        let staging_floats = 2 * MOTION_DIM + points * NUM_CLASSES;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("xr-mbt readback"),
            size: (4 * staging_floats) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut readback = Vec::new();
        Builder::copy(
            &mut readback,
            &y,
            4 * (w - 1) * MOTION_DIM,
            &staging,
            0,
            MOTION_DIM,
        );
        if nets.mpe.is_some() {
            Builder::copy(&mut readback, &z, 0, &staging, 4 * MOTION_DIM, MOTION_DIM);
        }
        Self {
            device,
            queue,
            pipelines,
            adapter,
            window: w,
            global_dim,
            ring_row,
            sparse,
            measured,
            noise,
            points_buffer,
            ring_global,
            global_tmp: g.storage(global_dim),
            ring_feature,
            zero_global,
            logits,
            staging,
            staging_floats,
            synthesis,
            spc_encode,
            spc_decode,
            ring_mean_uniform,
            mpe,
            mpe_input_uniform,
            readback,
            errors: Arc::new(Mutex::new(None)),
        }
    }

    /// Run one model frame: the synthesis sample, then (with SPC + MPE) the frame's SPC
    /// features into its ring slot, the point logits when it has points, and MPE.
    pub async fn run(&mut self, frame: &GpuFrame<'_>) -> Result<GpuResult, GpuError> {
        let w = self.window;
        if frame.sparse.len() != w * FEATURE_DIM || frame.slot >= w {
            return Err(GpuError(format!(
                "a frame needs {} sparse values and a slot below {w}",
                w * FEATURE_DIM
            )));
        }
        self.queue
            .write_buffer(&self.sparse, 0, &f32_bytes(frame.sparse));
        if let Some((buffer, xd)) = &self.measured {
            match frame.measured {
                Some(m) if m.len() == w * xd => {
                    self.queue.write_buffer(buffer, 0, &f32_bytes(m));
                }
                _ => {
                    return Err(GpuError(format!(
                        "this MPE reads the IK legs: a frame needs {} measured values",
                        w * xd
                    )))
                }
            }
        }
        if let Some(noise) = frame.noise {
            self.queue.write_buffer(&self.noise, 0, &f32_bytes(noise));
        }
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        self.encode(&mut encoder, &self.synthesis);
        let depth_networks = !self.spc_encode.is_empty();
        let with_points = depth_networks && frame.points.is_some();
        if depth_networks {
            let (slot, row, g) = (frame.slot, self.ring_row, self.global_dim);
            if frame.session_start {
                // The window's earlier frames had no depth: zero features and flags.
                self.queue
                    .write_buffer(&self.ring_feature, 0, &vec![0u8; 4 * w * row]);
            }
            match frame.points {
                Some(points) => {
                    self.queue
                        .write_buffer(&self.points_buffer, 0, &f32_bytes(points));
                    self.queue.write_buffer(
                        &self.ring_feature,
                        (4 * (slot * row + row - 1)) as u64,
                        &1.0f32.to_le_bytes(),
                    );
                    self.encode(&mut encoder, &self.spc_encode[slot]);
                }
                None => {
                    self.queue.write_buffer(
                        &self.ring_feature,
                        (4 * slot * row) as u64,
                        &vec![0u8; 4 * row],
                    );
                    encoder.copy_buffer_to_buffer(
                        &self.zero_global,
                        0,
                        &self.ring_global,
                        (4 * slot * g) as u64,
                        Some((4 * g) as u64),
                    );
                }
            }
            if frame.session_start {
                // Every other slot starts with this frame's global feature (a buffer cannot be
                // copied onto itself, hence the detour).
                let bytes = Some((4 * g) as u64);
                let from = (4 * slot * g) as u64;
                encoder.copy_buffer_to_buffer(&self.ring_global, from, &self.global_tmp, 0, bytes);
                for other in (0..w).filter(|&k| k != slot) {
                    let to = (4 * other * g) as u64;
                    encoder.copy_buffer_to_buffer(
                        &self.global_tmp,
                        0,
                        &self.ring_global,
                        to,
                        bytes,
                    );
                }
            }
            let extra = |uniform: &Option<wgpu::Buffer>, value: usize| {
                if let Some(u) = uniform {
                    self.queue
                        .write_buffer(u, EXTRA_OFFSET, &(value as u32).to_le_bytes());
                }
            };
            if with_points {
                extra(&self.ring_mean_uniform, slot);
                self.encode(&mut encoder, &self.spc_decode);
            }
            extra(&self.mpe_input_uniform, (slot + 1) % w);
            self.encode(&mut encoder, &self.mpe);
        }
        self.encode(&mut encoder, &self.readback);
        let logits_at = 4 * 2 * MOTION_DIM as u64;
        if with_points {
            let bytes = self.staging.size() - logits_at;
            encoder.copy_buffer_to_buffer(&self.logits, 0, &self.staging, logits_at, Some(bytes));
        }
        self.queue.submit([encoder.finish()]);

        let state = Arc::new(Mutex::new(MapState::default()));
        let callback_state = state.clone();
        self.staging
            .map_async(wgpu::MapMode::Read, .., move |result| {
                let mut s = callback_state.lock().unwrap_or_else(|e| e.into_inner());
                s.result = Some(result);
                if let Some(waker) = s.waker.take() {
                    waker.wake();
                }
            });
        // Natively nothing runs the GPU's callbacks but a poll; in the browser the event loop
        // does (and `poll` does nothing).
        #[cfg(not(target_arch = "wasm32"))]
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError(format!("poll: {e}")))?;
        Mapped { state }
            .await
            .map_err(|e| GpuError(format!("read-back: {e}")))?;
        let values: Vec<f32> = {
            let view = self
                .staging
                .get_mapped_range(..)
                .map_err(|e| GpuError(format!("read-back: {e:?}")))?;
            view.chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        };
        self.staging.unmap();
        if let Some(error) = self.errors.lock().unwrap_or_else(|e| e.into_inner()).take() {
            return Err(GpuError(error));
        }
        debug_assert_eq!(values.len(), self.staging_floats);
        Ok(GpuResult {
            y_last: values[..MOTION_DIM].to_vec(),
            z_last: if depth_networks {
                values[MOTION_DIM..2 * MOTION_DIM].to_vec()
            } else {
                Vec::new()
            },
            logits: with_points.then(|| values[2 * MOTION_DIM..].to_vec()),
        })
    }

    /// Record a program: consecutive dispatches share a compute pass.
    fn encode(&self, encoder: &mut wgpu::CommandEncoder, program: &[Command]) {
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
                encoder.copy_buffer_to_buffer(src, *src_offset, dst, *dst_offset, Some(4 * floats));
                i += 1;
                continue;
            }
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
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

/// Byte offset of `extra` in `Params`.
const EXTRA_OFFSET: u64 = 28;

#[derive(Default)]
struct MapState {
    result: Option<Result<(), wgpu::BufferAsyncError>>,
    waker: Option<Waker>,
}

/// Resolves when a `map_async` callback has run.
struct Mapped {
    state: Arc<Mutex<MapState>>,
}

impl Future for Mapped {
    type Output = Result<(), wgpu::BufferAsyncError>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        match s.result.take() {
            Some(r) => Poll::Ready(r),
            None => {
                s.waker = Some(cx.waker().clone());
                Poll::Pending
            }
        }
    }
}

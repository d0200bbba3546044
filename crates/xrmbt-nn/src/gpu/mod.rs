//! The WebGPU backend (wgpu + the WGSL kernels of `kernels.wgsl`): the three networks of one
//! model frame as one submission. Weights live on the GPU; every buffer, uniform and bind
//! group is made once at load, so a frame writes its inputs (the window's 3-point features, the
//! body points, two ring indices), records the prepared dispatches and reads back one small
//! buffer: the synthesis pose and the MPE pose of the newest frame and the SPC logits.
//!
//! `program.rs` holds what the networks' programs share (kernels, uniform, buffers, layers);
//! `synthesis.rs`, `spc.rs` and `mpe.rs` record each network. The maths is the CPU backend's
//! (same folded layers, same ring of SPC features); a test checks both agree within 1e-3 on
//! lavapipe.

mod mpe;
mod program;
mod spc;
mod synthesis;

use crate::config::{MOTION_DIM, NUM_CLASSES};
use crate::model::Networks;
use mpe::MpeProgram;
use program::{f32_bytes, Builder, Command, FrameRecorder};
use spc::SpcProgram;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use synthesis::SynthesisProgram;
use xrmbt_core::features::FEATURE_DIM;

/// Why the WebGPU backend could not start or run.
#[derive(Debug, Clone, PartialEq)]
pub struct GpuError(pub String);

impl std::fmt::Display for GpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WebGPU: {}", self.0)
    }
}

impl std::error::Error for GpuError {}

/// The networks on the GPU, with the per-session state the CPU backend keeps in the pipeline
/// (diffusion noise, the ring of SPC global features and MPE features).
pub struct GpuNetworks {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipelines: Vec<wgpu::ComputePipeline>,
    /// What the adapter says it is (e.g. "llvmpipe (Vulkan)", "SwiftShader (WebGPU)").
    pub adapter: String,
    window: usize,
    synthesis: SynthesisProgram,
    /// The 3-point features as measured, for SPC and MPE, where the synthesis reads its own
    /// size-scaled copy (`SynthesisConfig::reference_head_height`); else they share its input.
    measured_sparse: Option<wgpu::Buffer>,
    /// SPC + MPE, for a model with depth networks.
    depth: Option<(SpcProgram, MpeProgram)>,
    /// Read back: synthesis pose (newest frame) ‖ MPE pose ‖ logits.
    staging: wgpu::Buffer,
    readback: Vec<Command>,
    /// The first validation or device error since the last frame (nothing may panic).
    errors: Arc<Mutex<Option<String>>>,
}

/// One model frame for [`GpuNetworks::run`].
pub struct GpuFrame<'a> {
    /// `[W × 54]` 3-point features, oldest first.
    pub sparse: &'a [f32],
    /// The same with the positions scaled to the synthesis's reference size, required when
    /// the synthesis is size-invariant (`SynthesisConfig::reference_head_height`).
    pub synthesis_sparse: Option<&'a [f32]>,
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
    /// Synthesis pose of the window's frames, oldest first, `[W × 132]` (6D per joint).
    pub synthesis_window: Vec<f32>,
    /// MPE pose of the newest frame; empty without depth networks.
    pub mpe_pose: Vec<f32>,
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
        let g = Builder::new(&device);
        let pipelines = g.pipelines();
        let window = nets.synthesis.config.window;
        let synthesis = SynthesisProgram::record(&g, &nets.synthesis);
        let measured_sparse = nets
            .synthesis
            .config
            .reference_head_height
            .map(|_| g.storage(window * FEATURE_DIM));
        let sparse = measured_sparse.as_ref().unwrap_or(&synthesis.sparse);
        let depth = match (&nets.spc, &nets.mpe) {
            (Some(spc), Some(mpe)) => {
                let spc = SpcProgram::record(&g, spc, sparse, window, mpe.config.label_centroids);
                let mpe = MpeProgram::record(&g, mpe, sparse, &synthesis.pose, &spc, window);
                Some((spc, mpe))
            }
            _ => None,
        };
        let points = nets.spc.as_ref().map_or(0, |c| c.config.points);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("xr-mbt readback"),
            size: (4 * ((window + 1) * MOTION_DIM + points * NUM_CLASSES)) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // Read back: the synthesis window (the mirror twin's input), MPE's pose, the logits.
        let mut readback = Vec::new();
        let window_len = window * MOTION_DIM;
        Builder::copy(&mut readback, &synthesis.pose, 0, &staging, 0, window_len);
        if let Some((_, mpe)) = &depth {
            Builder::copy(
                &mut readback,
                &mpe.pose,
                0,
                &staging,
                4 * window_len,
                MOTION_DIM,
            );
        }
        Self {
            device,
            queue,
            pipelines,
            adapter,
            window,
            synthesis,
            measured_sparse,
            depth,
            staging,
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
        let queue = &self.queue;
        match (&self.measured_sparse, frame.synthesis_sparse) {
            (None, _) => queue.write_buffer(&self.synthesis.sparse, 0, &f32_bytes(frame.sparse)),
            (Some(measured), Some(scaled)) if scaled.len() == w * FEATURE_DIM => {
                queue.write_buffer(measured, 0, &f32_bytes(frame.sparse));
                queue.write_buffer(&self.synthesis.sparse, 0, &f32_bytes(scaled));
            }
            (Some(_), _) => {
                return Err(GpuError(format!(
                    "this synthesis is size-invariant: a frame needs its {} scaled values",
                    w * FEATURE_DIM
                )))
            }
        }
        if let Some((buffer, width)) = self.depth.as_ref().and_then(|(_, m)| m.measured.as_ref()) {
            match frame.measured {
                Some(m) if m.len() == w * width => {
                    queue.write_buffer(buffer, 0, &f32_bytes(m));
                }
                _ => {
                    return Err(GpuError(format!(
                        "this MPE reads the IK legs: a frame needs {} measured values",
                        w * width
                    )))
                }
            }
        }
        if let Some(noise) = frame.noise {
            queue.write_buffer(&self.synthesis.noise, 0, &f32_bytes(noise));
        }
        let mut recorder = FrameRecorder::new(&self.device, queue, &self.pipelines);
        recorder.record(&self.synthesis.commands);
        let with_points = self.depth.is_some() && frame.points.is_some();
        if let Some((spc, mpe)) = &self.depth {
            let (slot, start) = (frame.slot, frame.session_start);
            spc.encode_frame(&mut recorder, frame.points, slot, start);
            mpe.encode_frame(&mut recorder, slot);
        }
        recorder.record(&self.readback);
        let mut encoder = recorder.encoder;
        let logits_at = 4 * ((w + 1) * MOTION_DIM) as u64;
        if let (Some((spc, _)), true) = (&self.depth, with_points) {
            let bytes = self.staging.size() - logits_at;
            encoder.copy_buffer_to_buffer(&spc.logits, 0, &self.staging, logits_at, Some(bytes));
        }
        queue.submit([encoder.finish()]);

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
        Ok(GpuResult {
            synthesis_window: values[..w * MOTION_DIM].to_vec(),
            mpe_pose: if self.depth.is_some() {
                values[w * MOTION_DIM..(w + 1) * MOTION_DIM].to_vec()
            } else {
                Vec::new()
            },
            logits: with_points.then(|| values[(w + 1) * MOTION_DIM..].to_vec()),
        })
    }
}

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

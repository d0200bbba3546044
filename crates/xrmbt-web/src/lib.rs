//! wasm-bindgen bindings of the xr-mbt tracker. The JS wrapper in `pkg/` (the public API)
//! reads WebXR objects, packs them into flat arrays and calls these; every call validates its
//! input and returns an `Error` naming the field instead of panicking, so the module and the
//! tracker stay usable after bad input.

pub mod tracker;

use std::cell::RefCell;
use std::rc::Rc;
use tracker::{out, DepthData, DepthImage, DepthInput, PoseInput, TrackInput, Tracker};
use wasm_bindgen::prelude::*;
use xrmbt_nn::model::load_networks;
use xrmbt_nn::pipeline::MirrorTwin;
use xrmbt_nn::Networks;

/// Floats per packed pose: position (3) + orientation quaternion (4).
const POSE_FLOATS: usize = 7;

#[cfg(target_arch = "wasm32")]
#[wasm_bindgen]
extern "C" {
    // Both browsers and Node ≥ 16 have a global `performance`.
    #[wasm_bindgen(js_namespace = performance)]
    fn now() -> f64;
}

/// Milliseconds from a monotonic clock: `performance.now()` in wasm, `Instant` natively.
#[cfg(target_arch = "wasm32")]
pub fn clock_ms() -> f64 {
    now()
}

#[cfg(not(target_arch = "wasm32"))]
pub fn clock_ms() -> f64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e3
}

/// A model's files by name (`synthesis.json`, `synthesis.safetensors`, …), as fetched by JS.
#[wasm_bindgen]
#[derive(Default)]
pub struct ModelFiles {
    files: Vec<(String, Vec<u8>)>,
}

#[wasm_bindgen]
impl ModelFiles {
    #[wasm_bindgen(constructor)]
    pub fn new() -> ModelFiles {
        ModelFiles::default()
    }

    pub fn add(&mut self, name: String, bytes: Vec<u8>) {
        self.files.retain(|(n, _)| *n != name);
        self.files.push((name, bytes));
    }
}

/// The names of the files a model may have, in fetch order.
/// Throws what `setBodySize(height, armSpan)` would for this size (nothing when it is valid).
#[wasm_bindgen(js_name = checkBodySize)]
pub fn check_body_size(height: f32, arm_span: f32) -> Result<(), JsError> {
    tracker::check_body_size(xrmbt_core::proportions::BodySize { height, arm_span })
        .map_err(|e| JsError::new(&e.0))
}

/// Throws what `calibrate(seconds)` would (nothing when it is valid).
#[wasm_bindgen(js_name = checkCalibration)]
pub fn check_calibration(seconds: f64) -> Result<(), JsError> {
    tracker::check_calibration(seconds).map_err(|e| JsError::new(&e.0))
}

#[wasm_bindgen(js_name = modelFileNames)]
pub fn model_file_names() -> Vec<String> {
    xrmbt_nn::model::MODEL_FILES
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// The canonical joint names, in the order of every per-joint array.
#[wasm_bindgen(js_name = jointNames)]
pub fn joint_names() -> Vec<String> {
    xrmbt_core::JOINT_NAMES
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// The canonical parent of each joint (−1 for the pelvis).
#[wasm_bindgen(js_name = jointParents)]
pub fn joint_parents() -> Vec<i32> {
    xrmbt_core::PARENTS
        .iter()
        .map(|p| p.map_or(-1, |p| p as i32))
        .collect()
}

/// The canonical skeleton's rest offsets (joint relative to parent, metres, T-pose).
#[wasm_bindgen(js_name = restOffsets)]
pub fn rest_offsets() -> Vec<f32> {
    xrmbt_core::Skeleton::default()
        .offsets
        .iter()
        .flat_map(|o| o.to_array())
        .collect()
}

/// The names of the output record's fields, in the order of `outputLayout()`.
#[wasm_bindgen(js_name = outputFieldNames)]
pub fn output_field_names() -> Vec<String> {
    out::FIELDS
        .iter()
        .map(|(name, _)| name.to_string())
        .collect()
}

/// Offsets (in floats) into the output record of the fields `outputFieldNames()` names.
#[wasm_bindgen(js_name = outputLayout)]
pub fn output_layout() -> Vec<u32> {
    out::FIELDS.iter().map(|&(_, at)| at as u32).collect()
}

/// WebGPU is compiled into the wasm module (natively the backend is tested in `xrmbt-nn`).
const WEBGPU: bool = cfg!(target_arch = "wasm32");

#[wasm_bindgen]
pub struct WasmTracker {
    // Shared with the promise of a WebGPU frame in flight; every method borrows it with
    // `try_borrow`, so a call during that frame is an error, not a panic.
    state: Rc<RefCell<State>>,
}

struct State {
    tracker: Tracker,
    #[cfg(target_arch = "wasm32")]
    gpu: Option<xrmbt_nn::gpu::GpuNetworks>,
    /// A display frame validated and waiting for `finishGpu`.
    #[cfg(target_arch = "wasm32")]
    waiting: Option<tracker::DisplayFrame>,
}

impl State {
    fn new(tracker: Tracker) -> Self {
        Self {
            tracker,
            #[cfg(target_arch = "wasm32")]
            gpu: None,
            #[cfg(target_arch = "wasm32")]
            waiting: None,
        }
    }
}

fn busy() -> JsError {
    JsError::new("a WebGPU frame is still running: await the previous track() first")
}

fn networks_from(files: &ModelFiles, with_depth: bool) -> Result<Networks, JsError> {
    let file = |name: &str| {
        files
            .files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
    };
    load_networks(file, with_depth).map_err(|e| JsError::new(&e))
}

/// Whether this build has the WebGPU backend.
#[wasm_bindgen(js_name = hasWebGpu)]
pub fn has_webgpu() -> bool {
    WEBGPU
}

/// A tracker with the networks on WebGPU (the CPU still does depth → points and the pose).
/// Fails with a clear error where the browser has no adapter or the kernels do not build.
#[cfg(target_arch = "wasm32")]
#[wasm_bindgen(js_name = createWebGpuTracker)]
pub async fn create_webgpu_tracker(
    files: ModelFiles,
    with_depth: bool,
    seed: u32,
) -> Result<WasmTracker, JsError> {
    let networks = networks_from(&files, with_depth)?;
    let gpu = xrmbt_nn::gpu::GpuNetworks::new(&networks)
        .await
        .map_err(|e| JsError::new(&e.to_string()))?;
    let mut state = State::new(Tracker::new(networks, seed as u64, clock_ms));
    state.gpu = Some(gpu);
    Ok(WasmTracker {
        state: Rc::new(RefCell::new(state)),
    })
}

type Poses = (PoseInput, Option<PoseInput>, Option<PoseInput>);

fn poses(packed: &[f32], mask: u32) -> Result<Poses, JsError> {
    if packed.len() != 3 * POSE_FLOATS {
        return Err(JsError::new(&format!(
            "packed poses have {} values, expected {}",
            packed.len(),
            3 * POSE_FLOATS
        )));
    }
    let pose = |k: usize| {
        let p = &packed[k * POSE_FLOATS..(k + 1) * POSE_FLOATS];
        PoseInput {
            position: [p[0], p[1], p[2]],
            orientation: [p[3], p[4], p[5], p[6]],
        }
    };
    Ok((
        pose(0),
        (mask & 1 != 0).then(|| pose(1)),
        (mask & 2 != 0).then(|| pose(2)),
    ))
}

fn matrices(packed: &[f32]) -> Result<[[f32; 16]; 3], JsError> {
    if packed.len() != 48 {
        return Err(JsError::new(&format!(
            "packed depth matrices have {} values, expected 48",
            packed.len()
        )));
    }
    Ok(std::array::from_fn(|k| {
        std::array::from_fn(|i| packed[16 * k + i])
    }))
}

#[wasm_bindgen]
impl WasmTracker {
    /// A tracker on a model's files; `with_depth = false` runs the 3-point synthesis only.
    #[wasm_bindgen(constructor)]
    pub fn new(files: &ModelFiles, with_depth: bool, seed: u32) -> Result<WasmTracker, JsError> {
        let networks = networks_from(files, with_depth)?;
        Ok(WasmTracker {
            state: Rc::new(RefCell::new(State::new(Tracker::new(
                networks,
                seed as u64,
                clock_ms,
            )))),
        })
    }

    /// The adapter the networks run on (e.g. "SwiftShader"), or `undefined` on the CPU.
    #[wasm_bindgen(js_name = gpuAdapter)]
    pub fn gpu_adapter(&self) -> Option<String> {
        #[cfg(target_arch = "wasm32")]
        if let Ok(s) = self.state.try_borrow() {
            return s.gpu.as_ref().map(|g| g.adapter.clone());
        }
        None
    }

    #[wasm_bindgen(js_name = usesDepth)]
    pub fn uses_depth(&self) -> Result<bool, JsError> {
        Ok(self
            .state
            .try_borrow()
            .map_err(|_| busy())?
            .tracker
            .uses_depth())
    }

    pub fn reset(&mut self) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker.reset();
        #[cfg(target_arch = "wasm32")]
        {
            s.waiting = None;
        }
        Ok(())
    }

    /// Pose the avatar on this height and arm span (metres) from the next frame.
    #[wasm_bindgen(js_name = setBodySize)]
    pub fn set_body_size(&mut self, height: f32, arm_span: f32) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker
            .set_body_size(Some(xrmbt_core::proportions::BodySize { height, arm_span }))
            .map_err(|e| JsError::new(&e.0))
    }

    /// Estimate the size from the headset and controllers again (the default).
    #[wasm_bindgen(js_name = estimateBodySize)]
    pub fn estimate_body_size(&mut self) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker
            .set_body_size(None)
            .map_err(|e| JsError::new(&e.0))
    }

    /// Lock planted feet (`enabled`), the arms' swing naming the standing foot (`arms_cue`).
    #[wasm_bindgen(js_name = setFootLock)]
    pub fn set_foot_lock(&mut self, enabled: bool, arms_cue: bool) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        let config = xrmbt_core::feet::FootLockConfig {
            enabled,
            arms_cue,
            ..*s.tracker.foot_lock()
        };
        s.tracker.set_foot_lock(config);
        Ok(())
    }

    /// Also run the networks on the mirrored user and average the two poses (more accurate):
    /// `runs` is `"off"`, `"depth"` (SPC + MPE a second time, on the CPU) or `"all"` (every
    /// network).
    #[wasm_bindgen(js_name = setMirrorTwin)]
    pub fn set_mirror_twin(&mut self, runs: &str) -> Result<(), JsError> {
        let runs = MirrorTwin::from_name(runs).ok_or_else(|| {
            JsError::new(&format!(
                "setMirrorTwin: {runs:?} is not one of \"off\", \"depth\", \"all\""
            ))
        })?;
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker.set_mirror_twin(runs);
        Ok(())
    }

    /// Fit the legs to the depth points below the hips, where the depth sees them (on by
    /// default).
    #[wasm_bindgen(js_name = setDepthLegs)]
    pub fn set_depth_legs(&mut self, on: bool) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker.set_depth_legs(on);
        Ok(())
    }

    /// Take the next `seconds` as the user standing straight (arms out for the arm span).
    pub fn calibrate(&mut self, seconds: f64) -> Result<(), JsError> {
        let mut s = self.state.try_borrow_mut().map_err(|_| busy())?;
        s.tracker.calibrate(seconds).map_err(|e| JsError::new(&e.0))
    }

    /// Multiply-adds per model frame: synthesis, SPC, MPE.
    #[wasm_bindgen(js_name = macsPerFrame)]
    pub fn macs_per_frame(&self) -> Result<Vec<f64>, JsError> {
        let s = self.state.try_borrow().map_err(|_| busy())?;
        Ok(s.tracker.macs_per_frame().map(|m| m as f64).to_vec())
    }

    /// Pointer to the output record (`length` floats, see `outputLayout()`) in the module's memory.
    #[wasm_bindgen(js_name = outputPtr)]
    pub fn output_ptr(&self) -> Result<*const f32, JsError> {
        let s = self.state.try_borrow().map_err(|_| busy())?;
        Ok(s.tracker.output().as_ptr())
    }

    /// On a WebGPU tracker: run the model frames of the display frame the last `track*` call
    /// validated; resolves when the output record is written.
    #[cfg(target_arch = "wasm32")]
    #[wasm_bindgen(js_name = finishGpu)]
    // Holding the state across the GPU wait is the point: every other call `try_borrow`s it
    // and gets the "still running" error instead of racing this frame.
    #[allow(clippy::await_holding_refcell_ref)]
    pub fn finish_gpu(&self) -> js_sys::Promise {
        let state = self.state.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let mut guard = state.try_borrow_mut().map_err(|_| JsValue::from(busy()))?;
            let s = &mut *guard;
            if let (Some(gpu), Some(frame)) = (s.gpu.as_mut(), s.waiting.take()) {
                s.tracker
                    .finish_on_gpu(gpu, frame)
                    .await
                    .map_err(|e| JsValue::from(JsError::new(&e.0)))?;
            }
            Ok(JsValue::UNDEFINED)
        })
    }

    /// `poses`: head, left, right × (position, orientation); `mask` bit 0/1: left/right tracked.
    pub fn track(&mut self, time: f64, poses_packed: &[f32], mask: u32) -> Result<(), JsError> {
        self.run(time, poses_packed, mask, DepthInput::None)
    }

    /// With N × 3 reference-space depth points.
    #[wasm_bindgen(js_name = trackPoints)]
    pub fn track_points(
        &mut self,
        time: f64,
        poses_packed: &[f32],
        mask: u32,
        points: &[f32],
    ) -> Result<(), JsError> {
        self.run(time, poses_packed, mask, DepthInput::Points(points))
    }

    /// With a `float32` depth buffer; `matrices` = normDepthBufferFromNormView,
    /// projectionMatrix, transform (16 each, column-major).
    #[allow(clippy::too_many_arguments)]
    #[wasm_bindgen(js_name = trackDepthFloat32)]
    pub fn track_depth_f32(
        &mut self,
        time: f64,
        poses_packed: &[f32],
        mask: u32,
        data: &[f32],
        width: u32,
        height: u32,
        raw_value_to_meters: f32,
        matrices_packed: &[f32],
    ) -> Result<(), JsError> {
        let depth = DepthData::Float32(data);
        self.run_image(
            time,
            poses_packed,
            mask,
            depth,
            width,
            height,
            raw_value_to_meters,
            matrices_packed,
        )
    }

    /// With a 16-bit depth buffer (`unsigned-short`, or `luminance-alpha` viewed as u16).
    #[allow(clippy::too_many_arguments)]
    #[wasm_bindgen(js_name = trackDepthUint16)]
    pub fn track_depth_u16(
        &mut self,
        time: f64,
        poses_packed: &[f32],
        mask: u32,
        data: &[u16],
        width: u32,
        height: u32,
        raw_value_to_meters: f32,
        matrices_packed: &[f32],
    ) -> Result<(), JsError> {
        let depth = DepthData::Uint16(data);
        self.run_image(
            time,
            poses_packed,
            mask,
            depth,
            width,
            height,
            raw_value_to_meters,
            matrices_packed,
        )
    }
}

impl WasmTracker {
    /// A depth image of either data type; `matrices_packed` as in `trackDepthFloat32`.
    #[allow(clippy::too_many_arguments)]
    fn run_image(
        &mut self,
        time: f64,
        poses_packed: &[f32],
        mask: u32,
        data: DepthData,
        width: u32,
        height: u32,
        raw_value_to_meters: f32,
        matrices_packed: &[f32],
    ) -> Result<(), JsError> {
        let [norm, projection, transform] = matrices(matrices_packed)?;
        let image = DepthImage {
            data,
            width: width as usize,
            height: height as usize,
            raw_value_to_meters,
            norm_depth_buffer_from_norm_view: norm,
            projection_matrix: projection,
            transform,
        };
        self.run(time, poses_packed, mask, DepthInput::Image(image))
    }

    fn run(
        &mut self,
        time: f64,
        poses_packed: &[f32],
        mask: u32,
        depth: DepthInput,
    ) -> Result<(), JsError> {
        let (head, left, right) = poses(poses_packed, mask)?;
        let input = TrackInput {
            time,
            head,
            left,
            right,
            depth,
        };
        let mut guard = self.state.try_borrow_mut().map_err(|_| busy())?;
        let s = &mut *guard;
        #[cfg(target_arch = "wasm32")]
        if s.gpu.is_some() {
            s.waiting = Some(s.tracker.begin(&input).map_err(|e| JsError::new(&e.0))?);
            return Ok(());
        }
        s.tracker
            .track(&input)
            .map(|_| ())
            .map_err(|e| JsError::new(&e.0))
    }
}

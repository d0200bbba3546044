//! The SDK's tracker, in plain Rust (tested natively; `lib.rs` binds it to JS): WebXR-shaped
//! input is validated, resampled from the display rate to the model rate, the depth frame is
//! turned into body points, and the streaming pipeline gives the avatar pose.

use xrmbt_core::devices::DeviceConfig;
use xrmbt_core::features::{RigidPose, ThreePoint};
use xrmbt_core::glam::{Mat4, Quat, Vec3};
use xrmbt_core::heading::HeadingFrame;
use xrmbt_core::points::{BodyPoints, DepthRays, DepthView, NUM_POINTS};
use xrmbt_core::proportions::{BodySize, SizeEstimate};
use xrmbt_core::skeleton::NUM_JOINTS;
use xrmbt_core::Rng;
use xrmbt_nn::config::NUM_CLASSES;
use xrmbt_nn::pipeline::{FrameInput, FrameOutput, MirrorTwin, Pipeline};
use xrmbt_nn::Networks;

/// The networks' frame rate: display frames (72–120 Hz on Quest) are resampled to it.
pub const MODEL_RATE_HZ: f64 = xrmbt_core::MODEL_RATE_HZ as f64;
/// A longer pause between frames (hidden tab, lost tracking) starts a new session, and so does
/// a time this much before the previous frame's (a new clock: a new XR session, or a bad
/// frame's time far ahead); a frame less far back is out of order and rejected.
pub const MAX_GAP_S: f64 = 0.5;
/// Times beyond ±this many seconds (31 years) are rejected: past about 1e17 s a model frame's
/// 1/60 s no longer changes an f64, and WebXR's times are milliseconds since the page loaded.
pub const MAX_TIME_S: f64 = 1e9;
/// Depth pixels back-projected per frame at most (a regular grid over bigger buffers).
pub const MAX_DEPTH_SAMPLES: usize = 40_000;
/// Depth readings used, metres: the sensor's useful range.
pub const DEPTH_RANGE: (f32, f32) = (0.1, 4.0);
/// Positions farther than this from the origin are rejected as garbage (metres).
const MAX_COORDINATE: f32 = 10_000.0;

/// The flat output record (f32), laid out for a zero-copy view from JS.
pub mod out {
    use super::*;
    pub const ROTATIONS: usize = 0; // NUM_JOINTS × (x, y, z, w), local; the pelvis's is world
    pub const ROOT: usize = ROTATIONS + NUM_JOINTS * 4;
    pub const JOINTS: usize = ROOT + 3;
    pub const EVIDENCE: usize = JOINTS + NUM_JOINTS * 3;
    pub const POINTS: usize = EVIDENCE + NUM_JOINTS; // the sampled body points, world
    pub const LABELS: usize = POINTS + NUM_POINTS * 3; // most likely SPC class per point
    pub const POINT_COUNT: usize = LABELS + NUM_POINTS;
    pub const STAGE_MS: usize = POINT_COUNT + 1; // milliseconds of each of `STAGE_NAMES`
    pub const MODEL_FRAMES: usize = STAGE_MS + STAGE_NAMES.len(); // model frames run by the last call
    pub const DEPTH_SAMPLES: usize = MODEL_FRAMES + 1; // depth readings back-projected this call
    pub const SESSION_START: usize = DEPTH_SAMPLES + 1; // a `SessionStart` code, 0: the session goes on
    pub const OFFSETS: usize = SESSION_START + 1; // NUM_JOINTS × (x, y, z): the skeleton posed on
    pub const SIZE: usize = OFFSETS + NUM_JOINTS * 3; // height, arm span (m), confidence, arm span seen (0/1)
    pub const PLANTED: usize = SIZE + 4; // left, right foot locked (0/1)
    pub const LEN: usize = PLANTED + 2;
    /// The stages timed at `STAGE_MS`, in order.
    pub const STAGE_NAMES: [&str; 7] = [
        "depth",
        "features",
        "synthesis",
        "spc",
        "mpe",
        "gpu",
        "twin",
    ];

    /// Every offset by the name the JS side reads it by (`outputLayout()`).
    pub const FIELDS: [(&str, usize); 15] = [
        ("rotations", ROTATIONS),
        ("root", ROOT),
        ("joints", JOINTS),
        ("evidence", EVIDENCE),
        ("points", POINTS),
        ("labels", LABELS),
        ("pointCount", POINT_COUNT),
        ("stageMs", STAGE_MS),
        ("modelFrames", MODEL_FRAMES),
        ("depthSamples", DEPTH_SAMPLES),
        ("sessionStart", SESSION_START),
        ("offsets", OFFSETS),
        ("size", SIZE),
        ("planted", PLANTED),
        ("length", LEN),
    ];
}

/// Why a frame started a new session (its code in the output record's `SESSION_START`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SessionStart {
    /// The first frame, or the first after `reset()`.
    FirstFrame = 1,
    /// More than [`MAX_GAP_S`] after the previous frame.
    TimeGap = 2,
    /// More than [`MAX_GAP_S`] before the previous frame.
    TimeWentBack = 3,
}

/// A pose as WebXR gives it: position and orientation quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseInput {
    pub position: [f32; 3],
    pub orientation: [f32; 4],
}

/// The raw values of a CPU depth buffer: `float32`, or 16-bit (`unsigned-short`, and
/// `luminance-alpha`, whose two bytes per pixel are one little-endian u16).
#[derive(Clone, Copy, Debug)]
pub enum DepthData<'a> {
    Float32(&'a [f32]),
    Uint16(&'a [u16]),
}

impl DepthData<'_> {
    fn len(&self) -> usize {
        match self {
            DepthData::Float32(d) => d.len(),
            DepthData::Uint16(d) => d.len(),
        }
    }

    /// The raw value at buffer index `i` (in range: checked against width × height first).
    fn raw(&self, i: usize) -> f32 {
        match self {
            DepthData::Float32(d) => d[i],
            DepthData::Uint16(d) => d[i] as f32,
        }
    }
}

/// An `XRCPUDepthInformation`-shaped depth frame; matrices column-major as WebXR gives them.
#[derive(Clone, Copy, Debug)]
pub struct DepthImage<'a> {
    pub data: DepthData<'a>,
    pub width: usize,
    pub height: usize,
    pub raw_value_to_meters: f32,
    pub norm_depth_buffer_from_norm_view: [f32; 16],
    pub projection_matrix: [f32; 16],
    /// The depth view's pose in the reference space.
    pub transform: [f32; 16],
}

// Built per call on the stack and borrowed; boxing the image would allocate every frame.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
pub enum DepthInput<'a> {
    None,
    /// N × 3 reference-space points (already back-projected), seen from the headset.
    Points(&'a [f32]),
    Image(DepthImage<'a>),
}

#[derive(Clone, Copy, Debug)]
pub struct TrackInput<'a> {
    /// Seconds, increasing.
    pub time: f64,
    /// Viewer pose in the reference space (`local-floor`: y up, floor at 0).
    pub head: PoseInput,
    /// Controller grip poses; `None` while a controller is not tracked.
    pub left: Option<PoseInput>,
    pub right: Option<PoseInput>,
    pub depth: DepthInput<'a>,
}

/// Invalid input: the message names the field and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackError(pub String);

impl std::fmt::Display for TrackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for TrackError {}

fn fail<T>(message: String) -> Result<T, TrackError> {
    Err(TrackError(message))
}

/// `field` and `part` make the name in the message (`part` may be empty); they are kept apart
/// so that valid input, the every-frame case, formats nothing.
fn check_numbers(field: &str, part: &str, values: &[f32]) -> Result<(), TrackError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return fail(format!(
                "{field}{part}[{i}] is {v}, expected a finite number"
            ));
        }
    }
    Ok(())
}

fn rigid_pose(field: &str, p: &PoseInput) -> Result<RigidPose, TrackError> {
    check_numbers(field, ".position", &p.position)?;
    check_numbers(field, ".orientation", &p.orientation)?;
    let position = Vec3::from_array(p.position);
    if position.abs().max_element() > MAX_COORDINATE {
        return fail(format!(
            "{field}.position {:?} is more than {MAX_COORDINATE} m from the origin",
            p.position
        ));
    }
    let q = Quat::from_array(p.orientation);
    let len = q.length();
    if !(0.5..=2.0).contains(&len) {
        return fail(format!(
            "{field}.orientation has length {len}, expected a unit quaternion (x, y, z, w)"
        ));
    }
    Ok(RigidPose::new(position, q / len))
}

fn matrix(field: &str, m: &[f32; 16]) -> Result<Mat4, TrackError> {
    check_numbers(field, "", m)?;
    let m = Mat4::from_cols_array(m);
    let det = m.determinant();
    if !det.is_finite() || det.abs() < 1e-12 {
        return fail(format!("{field} is not invertible (determinant {det})"));
    }
    Ok(m)
}

/// The check of [`Tracker::set_body_size`], on its own so that the JS side can run it while
/// the tracker is busy with a GPU frame.
pub fn check_body_size(s: BodySize) -> Result<(), TrackError> {
    if s.is_valid() {
        return Ok(());
    }
    let (h, a) = (BodySize::HEIGHT_RANGE, BodySize::ARM_SPAN_RANGE);
    fail(format!(
        "body size height {} m, arm span {} m: expected a height in {}–{} m and an arm span in \
         {}–{} m",
        s.height, s.arm_span, h.0, h.1, a.0, a.1
    ))
}

/// A calibration lasts this long at least and at most (seconds).
pub const CALIBRATION_SECONDS: (f64, f64) = (0.2, 10.0);

/// The check of [`Tracker::calibrate`] (see [`check_body_size`]).
pub fn check_calibration(seconds: f64) -> Result<(), TrackError> {
    let (lo, hi) = CALIBRATION_SECONDS;
    if (lo..=hi).contains(&seconds) {
        return Ok(());
    }
    fail(format!(
        "calibrate: {seconds} s, expected {lo} to {hi} seconds"
    ))
}

/// A display frame between [`Tracker::begin`] and its model frames.
#[derive(Clone, Copy, Debug)]
pub struct DisplayFrame {
    previous: Sample,
    sample: Sample,
    depth_ms: f64,
    had_sensor: bool,
    session_start: Option<SessionStart>,
    frames: usize,
    /// Summed over its model frames: features, synthesis, SPC, MPE, GPU, the mirror twin.
    times: [f64; 6],
}

#[derive(Clone, Copy, Debug)]
struct Sample {
    time: f64,
    three_point: ThreePoint,
}

fn lerp_pose(a: &RigidPose, b: &RigidPose, t: f32) -> RigidPose {
    RigidPose::new(
        a.position.lerp(b.position, t),
        a.rotation.slerp(b.rotation, t).normalize(),
    )
}

pub struct Tracker {
    pipeline: Pipeline,
    devices: DeviceConfig,
    body_points: BodyPoints,
    rng: Rng,
    seed: u64,
    clock: fn() -> f64,
    /// Back-projected depth of the current frame, world space (reused).
    world_points: Vec<Vec3>,
    rays: DepthRays,
    /// Body points waiting for the next model frame, and the sensor position.
    pending: Vec<Vec3>,
    pending_sensor: Option<Vec3>,
    previous: Option<Sample>,
    next_tick: f64,
    /// Last tracked wrist of each hand in the head's heading frame: a lost controller's hand
    /// stays where it was relative to the body.
    held_hands: [Option<RigidPose>; 2],
    output: [f32; out::LEN],
}

impl Tracker {
    /// `clock` returns milliseconds (for the per-stage timings).
    pub fn new(networks: Networks, seed: u64, clock: fn() -> f64) -> Self {
        let body_points = BodyPoints::new(networks.body_filter(), BodyPoints::default().min_points);
        let mut pipeline = Pipeline::new(networks, Default::default(), seed);
        pipeline.clock = Some(clock);
        let mut t = Self {
            pipeline,
            devices: DeviceConfig::default(),
            body_points,
            rng: Rng::new(seed ^ 0xD1B5_4A32_D192_ED03),
            seed,
            clock,
            world_points: Vec::with_capacity(MAX_DEPTH_SAMPLES),
            rays: DepthRays::default(),
            pending: Vec::with_capacity(NUM_POINTS),
            pending_sensor: None,
            previous: None,
            next_tick: 0.0,
            held_hands: [None, None],
            output: [0.0; out::LEN],
        };
        t.reset();
        t
    }

    /// Whether the model has SPC + MPE (uses depth) or is 3-point only.
    pub fn uses_depth(&self) -> bool {
        self.pipeline.has_depth_networks()
    }

    /// Multiply-adds per model frame: synthesis, SPC, MPE.
    pub fn macs_per_frame(&self) -> [u64; 3] {
        self.pipeline.macs_per_frame()
    }

    /// Forget the session and the estimated size (a new user): the next frame starts afresh.
    /// A size set by [`set_body_size`] or [`calibrate`] stays.
    pub fn reset(&mut self) {
        self.pipeline.reset();
        self.pipeline.forget_size();
        self.rng = Rng::new(self.seed ^ 0xD1B5_4A32_D192_ED03);
        self.previous = None;
        self.pending.clear();
        self.pending_sensor = None;
        self.held_hands = [None, None];
        self.output = [0.0; out::LEN];
        for j in 0..NUM_JOINTS {
            self.output[out::ROTATIONS + 4 * j + 3] = 1.0;
        }
        self.write_size();
    }

    /// Pose the avatar on this size (height and arm span in metres, checked against
    /// [`BodySize::HEIGHT_RANGE`] and [`BodySize::ARM_SPAN_RANGE`]); `None` estimates it
    /// from the headset and controllers again.
    pub fn set_body_size(&mut self, size: Option<BodySize>) -> Result<(), TrackError> {
        if let Some(s) = size {
            check_body_size(s)?;
        }
        self.pipeline.set_body_size(size);
        self.write_size();
        Ok(())
    }

    /// Take the next `seconds` (0.2–10) as the user standing straight, arms out for the arm
    /// span, and fix the size from them.
    pub fn calibrate(&mut self, seconds: f64) -> Result<(), TrackError> {
        check_calibration(seconds)?;
        self.pipeline.calibrate(seconds as f32);
        Ok(())
    }

    /// The size estimate (or the size set) so far.
    pub fn size_estimate(&self) -> SizeEstimate {
        self.pipeline.size_estimate()
    }

    /// The skeleton the output is posed on.
    /// The foot lock's thresholds (`xrmbt track --foot-lock`, to choose them on validation).
    pub fn set_foot_lock(&mut self, config: xrmbt_core::feet::FootLockConfig) {
        self.pipeline.set_foot_lock(config);
    }

    pub fn foot_lock(&self) -> &xrmbt_core::feet::FootLockConfig {
        self.pipeline.foot_lock()
    }

    /// Also run the networks (`runs`) on the mirrored user and average the two poses (more
    /// accurate, a second pass of the networks it names; [`Pipeline::set_mirror_twin`]).
    pub fn set_mirror_twin(&mut self, runs: MirrorTwin) {
        self.pipeline.set_mirror_twin(runs);
    }

    /// Fit the legs to the depth points below the hips ([`Pipeline::follow_seen_legs`]). On
    /// by default.
    pub fn set_depth_legs(&mut self, on: bool) {
        self.pipeline.follow_seen_legs = on;
    }

    pub fn skeleton(&self) -> &xrmbt_core::Skeleton {
        &self.pipeline.skeleton
    }

    fn write_size(&mut self) {
        let o = &mut self.output;
        for (j, offset) in self.pipeline.skeleton.offsets.iter().enumerate() {
            o[out::OFFSETS + 3 * j..out::OFFSETS + 3 * j + 3].copy_from_slice(&offset.to_array());
        }
        let e = self.pipeline.size_estimate();
        let posed = self.pipeline.posed_size().unwrap_or(e.size);
        o[out::SIZE..out::SIZE + 4].copy_from_slice(&[
            posed.height,
            posed.arm_span,
            e.confidence,
            if e.arm_span_seen { 1.0 } else { 0.0 },
        ]);
    }

    /// The output record of the last `track`.
    pub fn output(&self) -> &[f32; out::LEN] {
        &self.output
    }

    /// Track one display frame on the CPU backend: the record `out` describes. On error
    /// nothing changes: the tracker keeps its session.
    pub fn track(&mut self, input: &TrackInput) -> Result<&[f32; out::LEN], TrackError> {
        let mut frame = self.begin(input)?;
        while let Some(three_point) = self.next_model_frame(&frame) {
            let depth = self
                .pending_sensor
                .take()
                .map(|s| (self.pending.as_slice(), s));
            let had_depth = depth.is_some();
            let body = self.pipeline.step(&FrameInput { three_point, depth });
            self.model_frame_done(&mut frame, &body, had_depth);
        }
        Ok(self.end(frame))
    }

    /// [`track`]'s second half on the WebGPU backend, after [`begin`]: the model frames of
    /// `frame` through `gpu` (made from this tracker's networks).
    #[cfg(any(target_arch = "wasm32", feature = "webgpu"))]
    pub async fn finish_on_gpu(
        &mut self,
        gpu: &mut xrmbt_nn::gpu::GpuNetworks,
        mut frame: DisplayFrame,
    ) -> Result<&[f32; out::LEN], TrackError> {
        while let Some(three_point) = self.next_model_frame(&frame) {
            let depth = self
                .pending_sensor
                .take()
                .map(|s| (self.pending.as_slice(), s));
            let had_depth = depth.is_some();
            let body = self
                .pipeline
                .step_gpu(gpu, &FrameInput { three_point, depth })
                .await
                .map_err(|e| TrackError(e.to_string()))?;
            self.model_frame_done(&mut frame, &body, had_depth);
        }
        Ok(self.end(frame))
    }

    /// The first half of [`track`]: validate everything (an error leaves the tracker as it
    /// was), turn the depth into body points and schedule the model frames up to `input.time`.
    pub fn begin(&mut self, input: &TrackInput) -> Result<DisplayFrame, TrackError> {
        // Validate everything before touching the state.
        if !input.time.is_finite() {
            return fail(format!("time is {}, expected finite seconds", input.time));
        }
        if input.time.abs() > MAX_TIME_S {
            return fail(format!(
                "time is {} s, beyond ±{MAX_TIME_S} s: expected the frame's time in seconds",
                input.time
            ));
        }
        let head = rigid_pose("head", &input.head)?;
        let left = input
            .left
            .as_ref()
            .map(|p| rigid_pose("left", p))
            .transpose()?;
        let right = input
            .right
            .as_ref()
            .map(|p| rigid_pose("right", p))
            .transpose()?;
        let session_start = match &self.previous {
            None => Some(SessionStart::FirstFrame),
            Some(p) if input.time - p.time > MAX_GAP_S => Some(SessionStart::TimeGap),
            Some(p) if p.time - input.time > MAX_GAP_S => Some(SessionStart::TimeWentBack),
            Some(p) if input.time < p.time => {
                return fail(format!(
                    "time {} is before the previous frame's {}: time must increase (or go back \
                     more than {MAX_GAP_S} s, which starts a new session)",
                    input.time, p.time
                ));
            }
            Some(_) => None,
        };
        let view = match &input.depth {
            DepthInput::Image(img) => Some(self.check_image(img)?),
            DepthInput::Points(p) if p.len() % 3 != 0 => {
                return fail(format!(
                    "depth.points has {} values, not a multiple of 3 (x, y, z per point)",
                    p.len()
                ))
            }
            _ => None,
        };

        let t0 = (self.clock)();
        let three_point = self.three_point(&head, left, right);
        // A 3-point-only model has no use for depth: skip its preprocessing.
        let depth = if self.uses_depth() {
            &input.depth
        } else {
            &DepthInput::None
        };
        let sensor = match (depth, &view) {
            (DepthInput::Points(p), _) => {
                self.world_points.clear();
                self.world_points.extend(
                    p.chunks_exact(3)
                        .map(|c| Vec3::new(c[0], c[1], c[2]))
                        .filter(|v| v.is_finite()),
                );
                Some(head.position)
            }
            (DepthInput::Image(img), Some(view)) => {
                let (near, far) = DEPTH_RANGE;
                view.backproject(
                    |i| img.data.raw(i) * img.raw_value_to_meters,
                    near,
                    far,
                    MAX_DEPTH_SAMPLES,
                    &mut self.rays,
                    &mut self.world_points,
                );
                Some(view.transform.w_axis.truncate())
            }
            _ => None,
        };
        if let Some(sensor) = sensor {
            let picked =
                self.body_points
                    .select(&self.world_points, head.position, sensor, &mut self.rng);
            self.pending.clear();
            if let Some(points) = picked {
                self.pending.extend_from_slice(points);
                self.pending_sensor = Some(sensor);
            } else {
                self.pending_sensor = None;
            }
        }
        let depth_ms = (self.clock)() - t0;

        let sample = Sample {
            time: input.time,
            three_point,
        };
        let previous = match (self.previous, session_start) {
            (Some(p), None) => p,
            _ => {
                // A new session: start the model clock at this frame.
                if self.previous.is_some() {
                    self.pipeline.reset();
                }
                self.next_tick = input.time;
                sample
            }
        };
        Ok(DisplayFrame {
            previous,
            sample,
            depth_ms,
            had_sensor: sensor.is_some(),
            session_start,
            frames: 0,
            times: [0.0; 6],
        })
    }

    /// The next model frame's 3-point pose, interpolated between the display frames.
    fn next_model_frame(&self, frame: &DisplayFrame) -> Option<ThreePoint> {
        if self.next_tick > frame.sample.time + 1e-9 {
            return None;
        }
        let (previous, sample) = (&frame.previous, &frame.sample);
        let span = sample.time - previous.time;
        let t = if span > 1e-9 {
            ((self.next_tick - previous.time) / span).clamp(0.0, 1.0) as f32
        } else {
            1.0
        };
        let (a, b) = (&previous.three_point, &sample.three_point);
        Some(ThreePoint {
            head: lerp_pose(&a.head, &b.head, t),
            left: lerp_pose(&a.left, &b.left, t),
            right: lerp_pose(&a.right, &b.right, t),
        })
    }

    fn model_frame_done(&mut self, frame: &mut DisplayFrame, body: &FrameOutput, had_depth: bool) {
        let st = self.pipeline.timings;
        let stages = [
            st.features_ms,
            st.synthesis_ms,
            st.spc_ms,
            st.mpe_ms,
            st.gpu_ms,
            st.twin_ms,
        ];
        for (sum, v) in frame.times.iter_mut().zip(stages) {
            *sum += v;
        }
        self.write_output(body, had_depth);
        self.next_tick += 1.0 / MODEL_RATE_HZ;
        frame.frames += 1;
    }

    fn end(&mut self, frame: DisplayFrame) -> &[f32; out::LEN] {
        self.previous = Some(frame.sample);
        let o = &mut self.output;
        o[out::STAGE_MS] = frame.depth_ms as f32;
        for (k, v) in frame.times.iter().enumerate() {
            o[out::STAGE_MS + 1 + k] = *v as f32;
        }
        o[out::MODEL_FRAMES] = frame.frames as f32;
        o[out::SESSION_START] = frame.session_start.map_or(0.0, |s| s as u8 as f32);
        o[out::DEPTH_SAMPLES] = if frame.had_sensor {
            self.world_points.len() as f32
        } else {
            0.0
        };
        &self.output
    }

    fn check_image(&self, img: &DepthImage) -> Result<DepthView, TrackError> {
        let pixels = img.width.checked_mul(img.height);
        if pixels != Some(img.data.len()) {
            return fail(format!(
                "depth.data has {} values, but width × height = {} × {}",
                img.data.len(),
                img.width,
                img.height
            ));
        }
        let scale = img.raw_value_to_meters;
        if !(scale.is_finite() && scale > 0.0) {
            return fail(format!(
                "depth.rawValueToMeters is {scale}, expected a positive number"
            ));
        }
        Ok(DepthView {
            width: img.width,
            height: img.height,
            norm_depth_buffer_from_norm_view: matrix(
                "depth.normDepthBufferFromNormView",
                &img.norm_depth_buffer_from_norm_view,
            )?,
            projection: matrix("depth.projectionMatrix", &img.projection_matrix)?,
            transform: matrix("depth.transform", &img.transform)?,
        })
    }

    /// Device poses → joint poses; a lost controller's wrist is held relative to the head.
    fn three_point(
        &mut self,
        headset: &RigidPose,
        left: Option<RigidPose>,
        right: Option<RigidPose>,
    ) -> ThreePoint {
        let d = &self.devices;
        let head = headset.compose(&d.head_to_headset.inverse());
        let frame = HeadingFrame::from_head(head.position, head.rotation);
        let to_local = |p: &RigidPose| {
            RigidPose::new(
                frame.point_to_local(p.position),
                frame.rotation_to_local(p.rotation),
            )
        };
        let to_world = |p: &RigidPose| {
            RigidPose::new(
                frame.point_to_world(p.position),
                frame.rotation_to_world(p.rotation),
            )
        };
        let mut wrists = [RigidPose::IDENTITY; 2];
        let grips = [
            (left, &d.left_wrist_to_grip, -1.0f32),
            (right, &d.right_wrist_to_grip, 1.0),
        ];
        for (k, (grip, offset, side)) in grips.into_iter().enumerate() {
            wrists[k] = match grip {
                Some(g) => {
                    let wrist = g.compose(&offset.inverse());
                    self.held_hands[k] = Some(to_local(&wrist));
                    wrist
                }
                // Never seen: hanging at the side, below the shoulder.
                None => to_world(&self.held_hands[k].unwrap_or(RigidPose::new(
                    Vec3::new(0.2 * side, -0.75, 0.0),
                    Quat::IDENTITY,
                ))),
            };
        }
        ThreePoint {
            head,
            left: wrists[0],
            right: wrists[1],
        }
    }

    fn write_output(&mut self, body: &xrmbt_nn::pipeline::FrameOutput, had_depth: bool) {
        let labels = self.pipeline.point_labels();
        let o = &mut self.output;
        for j in 0..NUM_JOINTS {
            o[out::ROTATIONS + 4 * j..out::ROTATIONS + 4 * j + 4]
                .copy_from_slice(&body.local[j].to_array());
            o[out::JOINTS + 3 * j..out::JOINTS + 3 * j + 3]
                .copy_from_slice(&body.joints[j].to_array());
            o[out::EVIDENCE + j] = body.evidence[j];
        }
        o[out::ROOT..out::ROOT + 3].copy_from_slice(&body.root.to_array());
        let n = if had_depth { self.pending.len() } else { 0 };
        for (i, p) in self.pending.iter().take(n).enumerate() {
            o[out::POINTS + 3 * i..out::POINTS + 3 * i + 3].copy_from_slice(&p.to_array());
            let row = labels.and_then(|l| l.get(i * NUM_CLASSES..(i + 1) * NUM_CLASSES));
            o[out::LABELS + i] = row.map_or(-1.0, |r| {
                (0..NUM_CLASSES).fold(0, |b, c| if r[c] > r[b] { c } else { b }) as f32
            });
        }
        o[out::POINT_COUNT] = n as f32;
        let planted = self.pipeline.planted_feet();
        o[out::PLANTED] = planted[0] as u8 as f32;
        o[out::PLANTED + 1] = planted[1] as u8 as f32;
        self.write_size();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;
    use xrmbt_core::points::gl_projection;
    use xrmbt_core::skeleton::Joint;
    use xrmbt_nn::model::load_networks_dir;

    fn tracker() -> Tracker {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
        Tracker::new(load_networks_dir(&dir, true).unwrap(), 1, || 0.0)
    }

    #[test]
    fn the_tracker_keeps_the_points_its_spc_was_trained_on() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
        let mut networks = load_networks_dir(&dir, true).unwrap();
        let trained = networks.spc.as_ref().unwrap().config.body_radius;
        assert_eq!(tracker().body_points.filter.radius, trained);
        networks.spc.as_mut().unwrap().config.body_radius = 1.3;
        let t = Tracker::new(networks, 1, || 0.0);
        assert_eq!(t.body_points.filter.radius, 1.3);
    }

    fn pose(position: [f32; 3], orientation: Quat) -> PoseInput {
        PoseInput {
            position,
            orientation: orientation.to_array(),
        }
    }

    /// A user standing at the origin, swinging the controllers; `t` seconds.
    fn frame(t: f64) -> TrackInput<'static> {
        let s = (t as f32 * 3.0).sin() * 0.15;
        TrackInput {
            time: t,
            head: pose([0.0, 1.65, 0.0], Quat::from_rotation_x(-0.3)),
            left: Some(pose([-0.25, 1.1 + s, -0.25], Quat::IDENTITY)),
            right: Some(pose([0.25, 1.1 - s, -0.25], Quat::IDENTITY)),
            depth: DepthInput::None,
        }
    }

    /// A view 1.6 m up looking straight down, 90° field of view.
    fn down_view(width: usize, height: usize) -> ([f32; 16], [f32; 16], [f32; 16]) {
        // Square pixels: the horizontal field of view follows the buffer's aspect.
        let fov_y = std::f32::consts::FRAC_PI_2;
        let fov_x = 2.0 * ((width as f32 / height as f32) * (fov_y / 2.0).tan()).atan();
        let projection = gl_projection(fov_x, fov_y, 0.1, 100.0).to_cols_array();
        let transform = Mat4::from_rotation_translation(
            Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
            Vec3::new(0.0, 1.6, 0.0),
        );
        (
            Mat4::IDENTITY.to_cols_array(),
            projection,
            transform.to_cols_array(),
        )
    }

    fn finite(o: &[f32; out::LEN]) -> bool {
        o[..out::POINTS].iter().all(|v| v.is_finite())
    }

    #[test]
    fn resamples_display_frames_to_the_model_rate() {
        let mut t = tracker();
        let mut model_frames = 0.0;
        for i in 0..90 {
            let o = t.track(&frame(i as f64 / 90.0)).unwrap();
            assert!(finite(o));
            model_frames += o[out::MODEL_FRAMES];
            // The head joint stays under the headset (9 cm behind, 8 cm below the eyes).
            let head = Vec3::from_slice(&o[out::JOINTS + 3 * Joint::Head as usize..]);
            assert!((head - Vec3::new(0.0, 1.65, 0.0)).length() < 0.2, "{head}");
        }
        // 90 display frames at 90 Hz span 89/90 s: 60 model frames (the first at t = 0).
        assert_eq!(model_frames, 60.0);
        let left = Vec3::from_slice(&t.output()[out::JOINTS + 20 * 3..]);
        assert!(left.x < -0.1, "left wrist on the left: {left}");
    }

    #[test]
    fn a_time_far_off_restarts_the_session_and_says_why() {
        let mut t = tracker();
        let start = |t: &mut Tracker, time: f64| t.track(&frame(time)).unwrap()[out::SESSION_START];
        assert_eq!(start(&mut t, 0.0), SessionStart::FirstFrame as u8 as f32);
        assert_eq!(start(&mut t, 1.0 / 60.0), 0.0);
        // A time no clock gives is rejected (it once ended the session: every later frame was
        // "before the previous frame's 1e12").
        let e = t.track(&frame(1e12)).unwrap_err();
        assert!(e.0.contains("time is 1000000000000 s, beyond"), "{e}");
        assert_eq!(start(&mut t, 2.0 / 60.0), 0.0);
        // A wild but possible one: a new session, and the next ordinary frame another one.
        assert_eq!(start(&mut t, 1e8), SessionStart::TimeGap as u8 as f32);
        let back = start(&mut t, 2.5 / 60.0);
        assert_eq!(back, SessionStart::TimeWentBack as u8 as f32);
        for k in 4..10 {
            let o = t.track(&frame(k as f64 / 60.0)).unwrap();
            assert!(finite(o));
            assert_eq!(o[out::SESSION_START], 0.0);
        }
        t.reset();
        assert_eq!(start(&mut t, 0.0), SessionStart::FirstFrame as u8 as f32);
    }

    #[test]
    fn bad_input_is_an_error_naming_the_field_and_keeps_the_session() {
        let mut t = tracker();
        t.track(&frame(0.0)).unwrap();
        t.track(&frame(0.1)).unwrap();
        let before = *t.output();
        let mut nan = frame(0.2);
        nan.head.position[1] = f32::NAN;
        let e = t.track(&nan).unwrap_err();
        assert!(
            e.0.contains("head.position[1]") && e.0.contains("NaN"),
            "{e}"
        );
        let e = t.track(&frame(0.05)).unwrap_err();
        assert!(e.0.contains("time") && e.0.contains("increase"), "{e}");
        let mut zero = frame(0.2);
        zero.right.as_mut().unwrap().orientation = [0.0; 4];
        assert!(t.track(&zero).unwrap_err().0.contains("right.orientation"));
        let mut odd = frame(0.2);
        odd.depth = DepthInput::Points(&[0.0; 7]);
        assert!(t.track(&odd).unwrap_err().0.contains("depth.points"));
        let mut short = frame(0.2);
        let (n, p, tr) = down_view(4, 4);
        let data = [1.0f32; 15];
        short.depth = DepthInput::Image(DepthImage {
            data: DepthData::Float32(&data),
            width: 4,
            height: 4,
            raw_value_to_meters: 1.0,
            norm_depth_buffer_from_norm_view: n,
            projection_matrix: p,
            transform: tr,
        });
        assert!(t
            .track(&short)
            .unwrap_err()
            .0
            .contains("depth.data has 15 values"));
        let mut singular = short;
        let data16 = [1.0f32; 16];
        singular.depth = DepthInput::Image(DepthImage {
            data: DepthData::Float32(&data16),
            projection_matrix: [0.0; 16],
            ..match short.depth {
                DepthInput::Image(i) => i,
                _ => unreachable!(),
            }
        });
        assert!(t
            .track(&singular)
            .unwrap_err()
            .0
            .contains("projectionMatrix"));
        // Nothing above changed the tracker; it goes on from where it was.
        assert_eq!(*t.output(), before);
        let o = t.track(&frame(0.2)).unwrap();
        assert!(finite(o) && o[out::MODEL_FRAMES] > 0.0);
    }

    #[test]
    fn lost_controllers_and_missing_or_odd_depth_still_give_a_body() {
        let mut t = tracker();
        let (n, p, tr) = down_view(1000, 1000);
        let huge = vec![1.5f32; 1_000_000];
        let empty: [f32; 0] = [];
        for i in 0..120 {
            let mut f = frame(i as f64 / 60.0);
            if i >= 30 {
                f.left = None; // lost from frame 30 on
            }
            f.depth = match i % 4 {
                0 => DepthInput::None,
                1 => DepthInput::Points(&empty),
                2 => DepthInput::Image(DepthImage {
                    data: DepthData::Float32(&huge),
                    width: 1000,
                    height: 1000,
                    raw_value_to_meters: 1.0,
                    norm_depth_buffer_from_norm_view: n,
                    projection_matrix: p,
                    transform: tr,
                }),
                _ => DepthInput::Image(DepthImage {
                    data: DepthData::Float32(&empty),
                    width: 0,
                    height: 0,
                    raw_value_to_meters: 1.0,
                    norm_depth_buffer_from_norm_view: n,
                    projection_matrix: p,
                    transform: tr,
                }),
            };
            let o = t.track(&f).unwrap();
            assert!(finite(o), "frame {i}");
            if i % 4 == 2 {
                // The floor patch 10 cm up under the user passes the body filter.
                assert_eq!(o[out::POINT_COUNT], NUM_POINTS as f32);
            }
        }
        // The lost left hand stays by the body, not at the origin.
        let left = Vec3::from_slice(&t.output()[out::JOINTS + 20 * 3..]);
        assert!(left.x < -0.05 && left.y > 0.5, "{left}");
    }

    #[test]
    fn float32_and_uint16_buffers_give_the_same_points() {
        let (n, p, tr) = down_view(64, 64);
        let metres = vec![1.5f32; 64 * 64];
        let raw: Vec<u16> = vec![1500; 64 * 64];
        let mut outputs = Vec::new();
        for data in [DepthData::Float32(&metres), DepthData::Uint16(&raw)] {
            let mut t = tracker();
            let mut f = frame(0.0);
            f.depth = DepthInput::Image(DepthImage {
                data,
                width: 64,
                height: 64,
                raw_value_to_meters: if matches!(data, DepthData::Uint16(_)) {
                    0.001
                } else {
                    1.0
                },
                norm_depth_buffer_from_norm_view: n,
                projection_matrix: p,
                transform: tr,
            });
            outputs.push(*t.track(&f).unwrap());
        }
        assert_eq!(outputs[0][out::POINT_COUNT], NUM_POINTS as f32);
        let worst = (out::POINTS..out::LABELS)
            .map(|i| (outputs[0][i] - outputs[1][i]).abs())
            .fold(0.0, f32::max);
        assert!(worst < 1e-4, "{worst}");
    }
}

//! The streaming pipeline: one object per tracking session holding the 3-point window, the
//! SPC features of recent frames and the scratch of every network. Per frame: features in the
//! current heading frame → synthesis (AGRoL) → SPC on the frame's points → MPE → the last
//! frame's pose, mapped back to world space with the root placed under the observed head.

use crate::config::{MOTION_DIM, NUM_CLASSES};
use crate::model::Networks;
use crate::mpe::MpeScratch;
use crate::spc::{softmax_rows, SpcScratch};
use crate::synthesis::SynthesisScratch;
use std::collections::VecDeque;
use xrmbt_core::depth_legs::DepthLegs;
use xrmbt_core::features::{scale_positions, three_point_features, ThreePoint, FEATURE_DIM};
use xrmbt_core::feet::FootLock;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::heading::HeadingFrame;
use xrmbt_core::ik::{leg_features, IkBaseline, LEG_FEATURE_DIM};
use xrmbt_core::lead::LegLead;
use xrmbt_core::points::{label_centroids, NUM_POINTS};
use xrmbt_core::proportions::{standing_head_height, BodySize, SizeEstimate, SizeEstimator};
use xrmbt_core::rotation::quat_from_6d;
use xrmbt_core::skeleton::{mean_with_mirrored, mirror_local_6d, Skeleton, NUM_JOINTS};
use xrmbt_core::{Rng, MODEL_RATE_HZ};

/// One frame in: the 3-point joint poses (after the device → joint offsets) and, when the
/// depth sensor gave enough body points, exactly P of them in world space with the sensor
/// position.
pub struct FrameInput<'a> {
    pub three_point: ThreePoint,
    pub depth: Option<(&'a [Vec3], Vec3)>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct FrameOutput {
    /// Local joint rotations; the pelvis's is global (world).
    pub local: [Quat; NUM_JOINTS],
    pub root: Vec3,
    pub joints: [Vec3; NUM_JOINTS],
    /// Per joint: 0 = synthesised … 1 = seen in this frame's depth.
    pub evidence: [f32; NUM_JOINTS],
}

/// One frame's SPC outputs, kept for the temporal mean and MPE's window.
#[derive(Clone)]
struct SpcFrame {
    global: Vec<f32>,
    feature: Vec<f32>,
    has_depth: bool,
}

/// α of the residual's exponential smoothing at 60 Hz (time constant ≈ 1 / (60 α) s). 0.1
/// (chosen in an early round, whose MPE jittered 13.9 × the ground truth's without it) held
/// the depth's corrections 9 frames behind:
/// with the fourteenth round's weights, on validation, 0.1 / 0.3 / 0.5 / 1 give a lower body
/// of 16.94 / 16.46 / 16.34 / 16.28 cm at 1.56 / 1.61 / 1.70 / 2.24 × the ground truth's
/// jitter, and walks on the runtime path sliding 20.5 / 16.1 / 15.5 / 15.7 cm/s.
pub const DEFAULT_RESIDUAL_SMOOTHING: f32 = 0.5;

/// The headset-position filter's state: the filtered position, its filtered speed (m/s), and
/// the filtered position's velocity smoothed at the derivative cut-off (m/s).
#[derive(Clone, Copy, Debug)]
struct PlacedHead {
    filtered: Vec3,
    speed: f32,
    velocity: Vec3,
}

/// The One Euro filter's parameters (Casiez et al. 2012): cut-off at rest (Hz) and its growth
/// with speed (Hz per m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OneEuro {
    pub min_cutoff_hz: f32,
    pub beta: f32,
    /// How much of the low-pass's lag behind a steady motion is put back, from the filtered
    /// position's own smoothed velocity (0: none, 1: all of it).
    pub lead: f32,
}

/// The headset-position filter by default: on the held-out eval it cut jitter to about half
/// and lowered MPJPE and lower-body error (docs/RESULTS.md). Its lag put back in full takes
/// validation MPJPE from 8.44 to 8.20 cm at 1.89 × the truth's jitter instead of 1.88
/// (docs/RESULTS.md, "Eighteenth round").
pub const DEFAULT_ONE_EURO: OneEuro = OneEuro {
    min_cutoff_hz: 2.0,
    beta: 2.0,
    lead: 1.0,
};

const ONE_EURO_DERIVATIVE_CUTOFF_HZ: f32 = 1.0;

/// The smoothing factor of a first-order low-pass at `cutoff_hz`, sampled at the model rate.
fn one_euro_alpha(cutoff_hz: f32) -> f32 {
    let tau = 1.0 / (2.0 * std::f32::consts::PI * cutoff_hz.max(1e-3));
    1.0 / (1.0 + tau * MODEL_RATE_HZ)
}

/// α per model frame of the skeleton's approach to a new size estimate (about 1 s), so the
/// avatar grows and shrinks smoothly as the estimate settles.
const SIZE_SMOOTHING: f32 = 1.0 / MODEL_RATE_HZ;

/// α of the output pose's exponential smoothing at 60 Hz (1 = none): about 0.4 frames of lag.
/// With the thirteenth round's weights 0.7 takes the validation jitter from 2.19 to 1.60 × the
/// ground truth's for 0.05 cm MPJPE, and the demo's walk still shows depth's gain (with the
/// eleventh round's it did not; docs/RESULTS.md, "Thirteenth round"; `xrmbt eval
/// --output-smoothing A` measures it).
pub const DEFAULT_OUTPUT_SMOOTHING: f32 = 0.7;

/// One step of `state`'s exponential smoothing towards `target` with factor `alpha` (clamped
/// to 0–1; 1 = none). Before a session's first frame (`!started`) it takes `target` exactly:
/// `s + 1·(x − s)` need not round to `x`.
fn smooth_towards(state: &mut [f32], target: impl Iterator<Item = f32>, alpha: f32, started: bool) {
    let a = alpha.clamp(0.0, 1.0);
    for (s, x) in state.iter_mut().zip(target) {
        *s = if started { *s + a * (x - *s) } else { x };
    }
}

/// One model frame between `prepare` and the networks.
struct PreparedFrame {
    three_point: ThreePoint,
    heading: HeadingFrame,
    /// The frame has exactly P body points (now in `points_rel`).
    has_points: bool,
    /// The SPC ring slot this frame writes.
    slot: usize,
    /// The first frame of a session.
    session_start: bool,
}

/// Milliseconds spent in each stage of the last `step` (zero without a clock).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub features_ms: f64,
    pub synthesis_ms: f64,
    pub spc_ms: f64,
    pub mpe_ms: f64,
    /// The WebGPU backend: all three networks, submit to read-back (the others are then 0).
    pub gpu_ms: f64,
    /// The mirror twin's whole frame (its networks on the CPU), 0 without one.
    pub twin_ms: f64,
}

/// What the mirror twin runs again on the mirrored user (x → −x, left and right swapped)
/// before its pose is mirrored back and averaged with the pipeline's. Validation, three MPE
/// seeds, MPJPE / lower body cm: `DepthNetworks` 7.76 / 14.39, `AllNetworks` 7.68 / 14.25
/// (`docs/RESULTS.md`, twenty-sixth round; off 7.94 / 14.74 in the twenty-fourth).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MirrorTwin {
    /// No twin.
    Off,
    /// SPC + MPE on the mirrored points, given the mirror of the pipeline's own synthesis
    /// window: the second view costs no second synthesis (+0.5 ms a frame in wasm against
    /// +1.0, `docs/PERF.md`). Without the depth networks it is `Off`.
    DepthNetworks,
    /// Every network again, the synthesis included. The default: a `track()` call is 2.2 ms
    /// in wasm with it, inside the 3 ms budget, and it is the most accurate on validation.
    #[default]
    AllNetworks,
}

/// The share of a `DepthNetworks` twin's pose in the average (an `AllNetworks` twin's is 0.5,
/// which makes the pipeline mirror-symmetric). Its MPE is given a synthesis window that is not
/// its own; on validation 0.2–0.5 tie (7.74–7.75 cm MPJPE, seed 1; 0.3 and 0.5: 7.84 and 7.83
/// over three seeds), and 0.3 costs the training subjects less (10.02 against 10.10 cm).
const DEPTH_TWIN_WEIGHT: f32 = 0.3;

impl MirrorTwin {
    /// The names the SDK and the command line use: `off`, `depth`, `all`.
    pub const NAMES: [(&'static str, MirrorTwin); 3] = [
        ("off", MirrorTwin::Off),
        ("depth", MirrorTwin::DepthNetworks),
        ("all", MirrorTwin::AllNetworks),
    ];

    pub fn from_name(name: &str) -> Option<MirrorTwin> {
        Self::NAMES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
    }

    pub fn name(self) -> &'static str {
        Self::NAMES
            .iter()
            .find(|(_, t)| *t == self)
            .map_or("off", |(n, _)| n)
    }
}

pub struct Pipeline {
    nets: Networks,
    /// A millisecond clock for `timings` (the platform's: `Instant` natively,
    /// `performance.now` in the browser); `None` measures nothing.
    pub clock: Option<fn() -> f64>,
    pub timings: StageTimes,
    /// The skeleton the output is posed on: the user's, from `size` through the model's
    /// proportion map while `estimate_size` is on, or as the caller set it.
    pub skeleton: Skeleton,
    /// Pose on the user's estimated (or app-set) size; off: on `skeleton` as given. On by
    /// default.
    pub estimate_size: bool,
    size: SizeEstimator,
    /// `size`'s estimate, made once per change of it (every frame while estimating).
    estimate: SizeEstimate,
    /// The size the skeleton is made for, smoothed over frames (`None` before the first).
    posed_size: Option<BodySize>,
    /// Lock planted feet and keep feet out of the floor after the networks. On by default.
    pub plant_feet: bool,
    feet: FootLock,
    /// Fit the legs to the frame's points below the hips (before the foot lock): the depth's
    /// legs, by geometry, where the networks' legs are off. On by default; needs the depth
    /// networks (their points).
    pub follow_seen_legs: bool,
    depth_legs: DepthLegs,
    /// Pin the wrists to the controllers by two-bone arm IK after the networks (the controllers
    /// are measured, the networks' hands are not exact). On by default.
    pub align_hands: bool,
    /// Exponential smoothing of MPE's residual z − y over frames (1 = none): the depth-driven
    /// correction changes with every noisy depth frame, the synthesis under it does not.
    pub residual_smoothing: f32,
    residual: Vec<f32>,
    residual_valid: bool,
    /// Exponential smoothing of the output pose (6D per joint) over frames (1 = none).
    pub output_smoothing: f32,
    /// The legs carried a couple of frames ahead of the networks' (which trail the real ones).
    pub leg_lead: LegLead,
    /// A One Euro filter on the headset position the body hangs from: a low-pass whose cut-off
    /// rises with speed, so tracking noise goes and fast motion keeps up (the head joint then
    /// trails the headset by a few cm at a walk). `None`: the head joint sits on the headset
    /// exactly.
    pub one_euro: Option<OneEuro>,
    /// The filter's state.
    placed: Option<PlacedHead>,
    smoothed: Vec<f32>,
    smoothed_valid: bool,
    history: VecDeque<ThreePoint>,
    /// The IK baseline run beside the networks when MPE reads its legs, and its legs over the
    /// window (oldest first).
    ik: IkBaseline,
    ik_legs: VecDeque<[f32; LEG_FEATURE_DIM]>,
    /// MPE's measured input over the window when it reads the IK legs: 3-point features ‖ legs.
    measured: Vec<f32>,
    /// SPC outputs of the window's frames: a ring, `spc_oldest` its oldest slot; filled at the
    /// first frame of a session. Slots are overwritten in place.
    spc_ring: Vec<SpcFrame>,
    spc_oldest: usize,
    /// The temporal mean of the global features, the last frame's pose (6D), and whether the
    /// last frame's `labels` are valid.
    mean: Vec<f32>,
    last: Vec<f32>,
    labels_valid: bool,
    /// The session's initial diffusion noise, drawn at the start of each session.
    noise: Vec<f32>,
    seed: u64,
    synth: SynthesisScratch,
    spc_scratch: Option<SpcScratch>,
    mpe_scratch: Option<MpeScratch>,
    sparse: Vec<f32>,
    /// The synthesis's own copy of `sparse`, its positions scaled to the network's reference
    /// size (empty where the synthesis reads them as measured).
    synthesis_sparse: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    mpe_input: Vec<f32>,
    points_rel: Vec<f32>,
    /// The frame's points in world space and the sensor's position (for `depth_legs`).
    points_world: Vec<Vec3>,
    sensor: Vec3,
    /// The newest frame's point labels `[P × 23]`: the SPC's logits, softmaxed once decoded.
    labels: Vec<f32>,
    zero_global: Vec<f32>,
    /// [`set_mirror_twin`](Self::set_mirror_twin): a second pipeline fed the mirrored user,
    /// its pose mirrored back and averaged with this one's before the feet and hands; and the
    /// mirrored depth points it is given (reused).
    twin: Option<Box<Pipeline>>,
    twin_runs: MirrorTwin,
    mirrored_points: Vec<Vec3>,
    /// A `DepthNetworks` twin: its synthesis window `y` is written by the pipeline it twins.
    synthesis_given: bool,
}

impl Pipeline {
    /// A pipeline with the default mirror twin ([`MirrorTwin::default`]).
    pub fn new(nets: Networks, skeleton: Skeleton, seed: u64) -> Self {
        let mut p = Self::without_twin(nets, skeleton, seed);
        p.set_mirror_twin(MirrorTwin::default());
        p
    }

    fn without_twin(nets: Networks, skeleton: Skeleton, seed: u64) -> Self {
        let w = nets.synthesis.config.window;
        let in_dim = nets.mpe.as_ref().map_or(0, |m| m.config.input_dim());
        let measured_dim = nets
            .mpe
            .as_ref()
            .filter(|m| m.config.ik_legs)
            .map_or(0, |m| m.config.measured_dim());
        let estimate = SizeEstimator::default().estimate(&nets.proportions);
        let spc_scratch = nets.spc.as_ref().map(|s| s.scratch());
        let mpe_scratch = nets.mpe.as_ref().map(|m| m.scratch());
        let global_dim = nets.spc.as_ref().map_or(0, |s| s.config.global_dim());
        let spc_ring = nets
            .spc
            .as_ref()
            .map(|s| {
                let depth_dim = nets
                    .mpe
                    .as_ref()
                    .map_or(s.config.feature, |m| m.config.depth_dim());
                let frame = SpcFrame {
                    global: vec![0.0; s.config.global_dim()],
                    feature: vec![0.0; depth_dim],
                    has_depth: false,
                };
                vec![frame; w]
            })
            .unwrap_or_default();
        let mut p = Self {
            synth: nets.synthesis.scratch(),
            spc_scratch,
            mpe_scratch,
            sparse: vec![0.0; w * FEATURE_DIM],
            synthesis_sparse: match nets.synthesis.config.reference_head_height {
                Some(_) => vec![0.0; w * FEATURE_DIM],
                None => Vec::new(),
            },
            y: vec![0.0; w * MOTION_DIM],
            z: vec![0.0; MOTION_DIM],
            mpe_input: vec![0.0; w * in_dim],
            points_rel: vec![0.0; NUM_POINTS * 3],
            points_world: vec![Vec3::ZERO; NUM_POINTS],
            sensor: Vec3::ZERO,
            labels: vec![0.0; NUM_POINTS * NUM_CLASSES],
            zero_global: Vec::new(),
            history: VecDeque::with_capacity(w + 1),
            ik: IkBaseline::new(skeleton.clone()),
            ik_legs: VecDeque::with_capacity(w + 1),
            measured: vec![0.0; w * measured_dim],
            noise: Self::draw_noise(w, seed),
            seed,
            nets,
            skeleton,
            estimate_size: true,
            size: SizeEstimator::default(),
            estimate,
            posed_size: None,
            plant_feet: true,
            feet: FootLock::default(),
            follow_seen_legs: true,
            depth_legs: DepthLegs::default(),
            align_hands: true,
            residual_smoothing: DEFAULT_RESIDUAL_SMOOTHING,
            residual: vec![0.0; MOTION_DIM],
            residual_valid: false,
            output_smoothing: DEFAULT_OUTPUT_SMOOTHING,
            leg_lead: LegLead::default(),
            one_euro: Some(DEFAULT_ONE_EURO),
            placed: None,
            smoothed: vec![0.0; MOTION_DIM],
            smoothed_valid: false,
            spc_ring,
            spc_oldest: 0,
            mean: vec![0.0; global_dim],
            last: vec![0.0; MOTION_DIM],
            labels_valid: false,
            clock: None,
            timings: StageTimes::default(),
            twin: None,
            twin_runs: MirrorTwin::Off,
            mirrored_points: Vec::with_capacity(NUM_POINTS),
            synthesis_given: false,
        };
        // SPC of a frame without depth (all-zero points), as in training.
        if let (Some(spc), Some(s)) = (&p.nets.spc, &mut p.spc_scratch) {
            p.zero_global = spc.encode(&vec![0.0; spc.config.points * 3], s).to_vec();
        }
        p
    }

    fn draw_noise(window: usize, seed: u64) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        (0..window * MOTION_DIM).map(|_| rng.normal()).collect()
    }

    pub fn window(&self) -> usize {
        self.nets.synthesis.config.window
    }

    /// Multiply-adds per model frame of each stage: synthesis (all its sampling steps), SPC,
    /// MPE. A FLOP is two of them.
    pub fn macs_per_frame(&self) -> [u64; 3] {
        [
            self.nets.synthesis.macs_per_sample(),
            self.nets.spc.as_ref().map_or(0, |n| n.macs_per_frame()),
            self.nets.mpe.as_ref().map_or(0, |n| n.macs_per_frame()),
        ]
    }

    /// Soft SPC labels `[P × 23]` of the last frame's points; `None` when it had no depth.
    pub fn point_labels(&self) -> Option<&[f32]> {
        let p = self.nets.spc.as_ref()?.config.points;
        self.labels_valid.then(|| &self.labels[..p * NUM_CLASSES])
    }

    pub fn has_depth_networks(&self) -> bool {
        self.nets.spc.is_some() && self.nets.mpe.is_some()
    }

    /// The body filter the depth networks expect their points behind.
    pub fn body_filter(&self) -> xrmbt_core::points::BodyFilter {
        self.nets.body_filter()
    }

    /// Also run the networks (`runs`) on the mirrored user and average the two poses (the
    /// figures at [`MirrorTwin`]). The twin runs on the CPU on either backend.
    /// Changing it starts the twin's session afresh.
    pub fn set_mirror_twin(&mut self, runs: MirrorTwin) {
        let runs = match runs {
            MirrorTwin::DepthNetworks if !self.has_depth_networks() => MirrorTwin::Off,
            runs => runs,
        };
        if runs == self.twin_runs {
            return;
        }
        self.twin_runs = runs;
        self.twin = (runs != MirrorTwin::Off).then(|| {
            let mut twin =
                Pipeline::without_twin(self.nets.clone(), self.skeleton.mirrored(), self.seed);
            // It gives its networks' pose only: the feet and hands are placed on the average.
            twin.estimate_size = false;
            twin.plant_feet = false;
            twin.follow_seen_legs = false;
            twin.align_hands = false;
            twin.synthesis_given = runs == MirrorTwin::DepthNetworks;
            Box::new(twin)
        });
    }

    /// What the mirror twin runs (`Off` without one).
    pub fn mirror_twin(&self) -> MirrorTwin {
        self.twin_runs
    }

    /// The twin's pose for the mirror of `input`, on the mirror of this frame's skeleton and
    /// with this pipeline's filters; `None` without a twin.
    fn step_twin(&mut self, input: &FrameInput) -> Option<[Quat; NUM_JOINTS]> {
        let twin = self.twin.as_mut()?;
        twin.skeleton = self.skeleton.mirrored();
        twin.residual_smoothing = self.residual_smoothing;
        twin.output_smoothing = self.output_smoothing;
        twin.leg_lead.config = self.leg_lead.config;
        twin.one_euro = self.one_euro;
        let flip = |p: Vec3| Vec3::new(-p.x, p.y, p.z);
        let depth = input.depth.map(|(points, sensor)| {
            self.mirrored_points.clear();
            self.mirrored_points
                .extend(points.iter().copied().map(flip));
            (&self.mirrored_points[..], flip(sensor))
        });
        if twin.synthesis_given {
            mirror_local_6d(&self.y, &mut twin.y);
        }
        let out = twin.step(&FrameInput {
            three_point: input.three_point.mirrored(),
            depth,
        });
        Some(out.local)
    }

    /// Forget the session: the next frame starts a new window.
    pub fn reset(&mut self) {
        if let Some(twin) = &mut self.twin {
            twin.reset();
        }
        self.history.clear();
        self.residual_valid = false;
        self.smoothed_valid = false;
        self.leg_lead.reset();
        self.placed = None;
        self.labels_valid = false;
        self.feet.reset();
        self.depth_legs.reset();
        self.noise = Self::draw_noise(self.window(), self.seed);
    }

    /// Forget the user's estimated size (a new user); a size set by `set_body_size` or
    /// `calibrate` stays until `set_body_size(None)`.
    pub fn forget_size(&mut self) {
        self.size.reset();
        self.posed_size = None;
        self.pose_on_estimate();
    }

    /// Until the next frame, the skeleton of the size estimated (or set) so far.
    fn pose_on_estimate(&mut self) {
        self.estimate = self.size.estimate(&self.nets.proportions);
        if self.estimate_size {
            self.skeleton = self.nets.proportions.skeleton(self.estimate.size);
        }
    }

    /// Pose on this size from the next frame (`None`: estimate it from the 3 points again).
    pub fn set_body_size(&mut self, size: Option<BodySize>) {
        self.size.set_size(size);
        self.posed_size = None;
        self.estimate_size = true;
        self.pose_on_estimate();
    }

    /// Take the next `seconds` as the user standing straight (arms out for the arm span) and
    /// fix the size from them.
    pub fn calibrate(&mut self, seconds: f32) {
        self.size
            .calibrate((seconds.max(0.0) * MODEL_RATE_HZ).round() as u32);
        self.estimate_size = true;
    }

    /// The user's size as estimated (or set) so far, and how far to trust it.
    pub fn size_estimate(&self) -> SizeEstimate {
        self.estimate
    }

    /// The size the current skeleton is made for (`None` while the skeleton is the caller's).
    pub fn posed_size(&self) -> Option<BodySize> {
        self.posed_size.filter(|_| self.estimate_size)
    }

    /// The foot lock's thresholds (its state is kept).
    pub fn set_foot_lock(&mut self, config: xrmbt_core::feet::FootLockConfig) {
        self.feet.config = config;
    }

    pub fn foot_lock(&self) -> &xrmbt_core::feet::FootLockConfig {
        &self.feet.config
    }

    /// Whether each foot (left, right) was locked in the last frame.
    pub fn planted_feet(&self) -> [bool; 2] {
        self.feet.planted()
    }

    /// The last frame's points (world), the sensor's position and their soft SPC labels
    /// `[P × 23]`; `None` when it had no depth.
    pub fn labelled_points(&self) -> Option<(&[Vec3], Vec3, &[f32])> {
        let labels = self.point_labels()?;
        let p = labels.len() / NUM_CLASSES;
        Some((&self.points_world[..p], self.sensor, labels))
    }

    /// One frame of the size estimate, and the skeleton moved a little towards it.
    fn update_size(&mut self, tp: &ThreePoint) {
        let map = &self.nets.proportions;
        self.size.observe(tp, map);
        self.estimate = self.size.estimate(map);
        let target = self.estimate.size;
        let size = match self.posed_size {
            None => target,
            Some(s) => BodySize {
                height: s.height + SIZE_SMOOTHING * (target.height - s.height),
                arm_span: s.arm_span + SIZE_SMOOTHING * (target.arm_span - s.arm_span),
            },
        };
        self.posed_size = Some(size);
        self.skeleton = map.skeleton(size);
    }

    /// One model frame on the CPU backend.
    pub fn step(&mut self, input: &FrameInput) -> FrameOutput {
        let clock = self.clock.unwrap_or(|| 0.0);
        let t0 = clock();
        let frame = self.prepare(input);
        let t1 = clock();
        let [synthesis_ms, spc_ms, mpe_ms] = self.run_networks(&frame);
        let t2 = clock();
        let twin = self.step_twin(input);
        self.timings = StageTimes {
            features_ms: t1 - t0,
            synthesis_ms,
            spc_ms,
            mpe_ms,
            gpu_ms: 0.0,
            twin_ms: if twin.is_some() { clock() - t2 } else { 0.0 },
        };
        self.finish(&frame, twin.as_ref())
    }

    /// One model frame with the networks on the WebGPU backend (`gpu` made from this
    /// pipeline's networks). Its outputs match [`step`]'s within the kernels' rounding.
    #[cfg(feature = "webgpu")]
    pub async fn step_gpu(
        &mut self,
        gpu: &mut crate::gpu::GpuNetworks,
        input: &FrameInput<'_>,
    ) -> Result<FrameOutput, crate::gpu::GpuError> {
        let clock = self.clock.unwrap_or(|| 0.0);
        let t0 = clock();
        let frame = self.prepare(input);
        let t1 = clock();
        let result = gpu
            .run(&crate::gpu::GpuFrame {
                sparse: &self.sparse,
                synthesis_sparse: (!self.synthesis_sparse.is_empty())
                    .then_some(&self.synthesis_sparse[..]),
                measured: self.mpe_reads_ik_legs().then_some(&self.measured[..]),
                points: frame.has_points.then_some(&self.points_rel[..]),
                slot: frame.slot,
                session_start: frame.session_start,
                noise: frame.session_start.then_some(&self.noise[..]),
            })
            .await?;
        self.y.copy_from_slice(&result.synthesis_window);
        let w = self.window();
        self.last
            .copy_from_slice(&self.y[(w - 1) * MOTION_DIM..w * MOTION_DIM]);
        if result.mpe_pose.len() == MOTION_DIM {
            self.z.copy_from_slice(&result.mpe_pose);
        }
        self.labels_valid = false;
        if let Some(logits) = result.logits {
            let n = logits.len().min(self.labels.len());
            self.labels[..n].copy_from_slice(&logits[..n]);
            softmax_rows(&mut self.labels[..n]);
            self.labels_valid = true;
        }
        let t2 = clock();
        let twin = self.step_twin(input);
        self.timings = StageTimes {
            features_ms: t1 - t0,
            gpu_ms: t2 - t1,
            twin_ms: if twin.is_some() { clock() - t2 } else { 0.0 },
            ..Default::default()
        };
        Ok(self.finish(&frame, twin.as_ref()))
    }

    /// The 3-point window and its features in the current heading frame, the frame's points
    /// in that frame, and the SPC ring slot it takes.
    fn prepare(&mut self, input: &FrameInput) -> PreparedFrame {
        let w = self.window();
        if self.estimate_size {
            self.update_size(&input.three_point);
        }
        let session_start = self.history.is_empty();
        if session_start {
            // A new session: the window starts filled with the first frame.
            for _ in 0..=w {
                self.history.push_back(input.three_point);
            }
        } else {
            self.history.push_back(input.three_point);
            while self.history.len() > w + 1 {
                self.history.pop_front();
            }
        }
        let cur = input.three_point;
        let heading = HeadingFrame::from_head(cur.head.position, cur.head.rotation);
        for k in 0..w {
            let f = three_point_features(&self.history[k], &self.history[k + 1], &heading);
            self.sparse[k * FEATURE_DIM..(k + 1) * FEATURE_DIM].copy_from_slice(&f);
        }
        if !self.synthesis_sparse.is_empty() {
            self.synthesis_sparse.copy_from_slice(&self.sparse);
            let head_height = standing_head_height(&self.skeleton);
            let scale = self.nets.synthesis.config.input_scale(head_height);
            scale_positions(&mut self.synthesis_sparse, scale);
        }
        if self.mpe_reads_ik_legs() {
            self.step_ik(&cur, session_start);
        }
        let p = self.nets.spc.as_ref().map_or(0, |s| s.config.points);
        let depth = input.depth.filter(|(pts, _)| p > 0 && pts.len() == p);
        if let Some((pts, sensor)) = depth {
            // Points relative to the sensor, in the heading frame (as in training).
            for (i, q) in pts.iter().enumerate() {
                let r = heading.vector_to_local(*q - sensor);
                self.points_rel[i * 3..i * 3 + 3].copy_from_slice(&r.to_array());
            }
            self.points_world[..p].copy_from_slice(pts);
            self.sensor = sensor;
        }
        // This frame's ring slot is the oldest one; the next frame's is the one after.
        let slot = if session_start { 0 } else { self.spc_oldest };
        self.spc_oldest = (slot + 1) % w;
        PreparedFrame {
            three_point: cur,
            heading,
            has_points: depth.is_some(),
            slot,
            session_start,
        }
    }

    fn mpe_reads_ik_legs(&self) -> bool {
        self.nets.mpe.as_ref().is_some_and(|m| m.config.ik_legs)
    }

    /// One frame of the IK baseline, its legs appended to the window, and MPE's measured input
    /// (3-point features ‖ IK legs per frame) rebuilt.
    fn step_ik(&mut self, cur: &ThreePoint, session_start: bool) {
        let w = self.window();
        if session_start {
            self.ik.reset();
            self.ik_legs.clear();
        }
        self.ik.skeleton.clone_from(&self.skeleton);
        let legs = leg_features(&self.ik.solve(cur).0);
        while self.ik_legs.len() < w {
            // A new session: the window starts filled with the first frame, as `history`.
            self.ik_legs.push_back(legs);
        }
        self.ik_legs.push_back(legs);
        self.ik_legs.pop_front();
        let d = FEATURE_DIM + LEG_FEATURE_DIM;
        for (k, legs) in self.ik_legs.iter().enumerate() {
            let row = &mut self.measured[k * d..(k + 1) * d];
            row[..FEATURE_DIM]
                .copy_from_slice(&self.sparse[k * FEATURE_DIM..(k + 1) * FEATURE_DIM]);
            row[FEATURE_DIM..].copy_from_slice(legs);
        }
    }

    /// The networks on the CPU: the synthesis pose of the newest frame in `last`, and with
    /// SPC + MPE the frame's ring slot, point labels and MPE pose `z`. Returns milliseconds of
    /// synthesis, SPC and MPE.
    fn run_networks(&mut self, frame: &PreparedFrame) -> [f64; 3] {
        let clock = self.clock.unwrap_or(|| 0.0);
        let t1 = clock();
        let w = self.window();
        let sparse = match self.synthesis_sparse.is_empty() {
            true => &self.sparse,
            false => &self.synthesis_sparse,
        };
        // A `DepthNetworks` twin was given the mirror of its pipeline's window.
        if !self.synthesis_given {
            self.nets
                .synthesis
                .sample_from(sparse, &self.noise, &mut self.synth, &mut self.y);
        }
        let t2 = clock();
        self.labels_valid = false;
        self.last
            .copy_from_slice(&self.y[(w - 1) * MOTION_DIM..w * MOTION_DIM]);
        let (Some(spc), Some(mpe), Some(ss), Some(ms)) = (
            &self.nets.spc,
            &self.nets.mpe,
            &mut self.spc_scratch,
            &mut self.mpe_scratch,
        ) else {
            return [t2 - t1, 0.0, 0.0];
        };
        let p = spc.config.points;
        let frame_features = &self.sparse[(w - 1) * FEATURE_DIM..w * FEATURE_DIM];
        let newest = frame.slot;
        let slot = &mut self.spc_ring[newest];
        if frame.has_points {
            slot.global
                .copy_from_slice(spc.encode(&self.points_rel[..p * 3], ss));
            spc.feature(&slot.global, &mut slot.feature[..spc.config.feature]);
        } else {
            ss.global.copy_from_slice(&self.zero_global);
            slot.global.copy_from_slice(&self.zero_global);
            slot.feature.fill(0.0);
        }
        slot.has_depth = frame.has_points;
        if frame.session_start {
            // A new session: the earlier frames of the window had no depth.
            let first = slot.clone();
            for (k, f) in self.spc_ring.iter_mut().enumerate() {
                if k != newest {
                    f.global.copy_from_slice(&first.global);
                    f.feature.fill(0.0);
                    f.has_depth = false;
                }
            }
        }
        if frame.has_points {
            let t = spc.config.temporal_frames.min(w);
            self.mean.fill(0.0);
            for back in 0..t {
                let f = &self.spc_ring[(newest + w - back) % w];
                for (m, g) in self.mean.iter_mut().zip(&f.global) {
                    *m += g / t as f32;
                }
            }
            // `encode` above left this frame's per-point local features in the scratch.
            spc.decode(
                &self.mean,
                frame_features,
                ss,
                &mut self.labels[..p * NUM_CLASSES],
            );
            softmax_rows(&mut self.labels[..p * NUM_CLASSES]);
            self.labels_valid = true;
            if mpe.config.label_centroids {
                let f = spc.config.feature;
                let slot = &mut self.spc_ring[newest];
                label_centroids(
                    &self.labels[..p * NUM_CLASSES],
                    &self.points_rel[..p * 3],
                    &mut slot.feature[f..],
                );
            }
        }
        let t3 = clock();
        let in_dim = mpe.config.input_dim();
        let xd = mpe.config.measured_dim();
        let measured = if mpe.config.ik_legs {
            &self.measured
        } else {
            &self.sparse
        };
        // Window frame k (oldest first) is ring slot oldest + k; the oldest is after the newest.
        let oldest = (newest + 1) % w;
        for k in 0..w {
            let row = &mut self.mpe_input[k * in_dim..(k + 1) * in_dim];
            row[..xd].copy_from_slice(&measured[k * xd..(k + 1) * xd]);
            row[xd..xd + MOTION_DIM].copy_from_slice(&self.y[k * MOTION_DIM..(k + 1) * MOTION_DIM]);
            let f = &self.spc_ring[(oldest + k) % w];
            row[xd + MOTION_DIM..in_dim - 1].copy_from_slice(&f.feature);
            row[in_dim - 1] = if f.has_depth { 1.0 } else { 0.0 };
        }
        mpe.forward_last(&self.mpe_input, &self.y, ms, &mut self.z);
        [t2 - t1, t3 - t2, clock() - t3]
    }

    /// From the networks' outputs to the posed body: the smoothed MPE residual on the
    /// synthesis pose, per-joint evidence from the point labels, output smoothing, world pose
    /// under the observed head (averaged with the mirrored twin's `twin` pose, when there is
    /// one), wrists pinned to the controllers.
    fn finish(&mut self, frame: &PreparedFrame, twin: Option<&[Quat; NUM_JOINTS]>) -> FrameOutput {
        let mut evidence = [0.0f32; NUM_JOINTS];
        if self.has_depth_networks() {
            let residual = self.z.iter().zip(&self.last).map(|(z, y)| z - y);
            smooth_towards(
                &mut self.residual,
                residual,
                self.residual_smoothing,
                self.residual_valid,
            );
            self.residual_valid = true;
            for (l, r) in self.last.iter_mut().zip(&self.residual) {
                *l += r;
            }
        }
        if self.labels_valid {
            let p = self.nets.spc.as_ref().map_or(0, |s| s.config.points);
            for row in self.labels[..p * NUM_CLASSES].chunks_exact(NUM_CLASSES) {
                for j in 0..NUM_JOINTS {
                    evidence[j] += row[j];
                }
            }
            // Support of 10 % of the points (twice the SPC-loss threshold) counts as seen.
            evidence
                .iter_mut()
                .for_each(|e| *e = (*e / (0.1 * p as f32)).min(1.0));
        }

        let pose = self.last.iter().copied();
        smooth_towards(
            &mut self.smoothed,
            pose,
            self.output_smoothing,
            self.smoothed_valid,
        );
        self.smoothed_valid = true;
        let cur = frame.three_point;
        let heading = &frame.heading;
        let last = &self.smoothed;
        let mut local: [Quat; NUM_JOINTS] =
            std::array::from_fn(|j| quat_from_6d(&last[6 * j..6 * j + 6]));
        self.leg_lead.apply(&mut local);
        local[0] = heading.rotation_to_world(local[0]).normalize();
        if let Some(twin) = twin {
            let weight = match self.twin_runs {
                MirrorTwin::DepthNetworks => DEPTH_TWIN_WEIGHT,
                _ => 0.5,
            };
            local = mean_with_mirrored(&local, twin, weight);
        }
        let rel = self.skeleton.forward(Vec3::ZERO, &local);
        // The body hangs under the headset's position, filtered (the pose itself is not).
        let mut head = cur.head.position;
        if let Some(f) = self.one_euro {
            let d = one_euro_alpha(ONE_EURO_DERIVATIVE_CUTOFF_HZ);
            let mut p = self.placed.unwrap_or(PlacedHead {
                filtered: head,
                speed: 0.0,
                velocity: Vec3::ZERO,
            });
            p.speed += d * (MODEL_RATE_HZ * p.filtered.distance(head) - p.speed);
            let alpha = one_euro_alpha(f.min_cutoff_hz + f.beta * p.speed);
            let before = p.filtered;
            p.filtered = p.filtered.lerp(head, alpha);
            // The filtered position's velocity: as steady as the raw one's, far less noisy.
            p.velocity += d * (MODEL_RATE_HZ * (p.filtered - before) - p.velocity);
            self.placed = Some(p);
            // A low-pass trails a steady motion by (1 − α) / α frames: put that back.
            head = p.filtered + p.velocity * (f.lead * (1.0 - alpha) / (alpha * MODEL_RATE_HZ));
        }
        let root = head - rel.positions[15];
        if self.follow_seen_legs && self.has_depth_networks() {
            // Out of `self` for the call, so `labelled_points` can borrow the rest.
            let mut depth_legs = std::mem::take(&mut self.depth_legs);
            let depth = self
                .labelled_points()
                .map(|(points, sensor, _)| (points, sensor));
            let hands = [cur.left.position, cur.right.position];
            depth_legs.apply(&self.skeleton, &mut local, root, depth, hands);
            self.depth_legs = depth_legs;
            // A leg placed on its points is seen.
            for j in self.depth_legs.seen_joints() {
                evidence[j.index()] = 1.0;
            }
        }
        if self.plant_feet {
            self.feet.apply(&self.skeleton, &mut local, root, &cur);
        }
        // The hands last: on the controllers whatever the legs did.
        if self.align_hands {
            xrmbt_core::ik::reach_arms(
                &self.skeleton,
                &mut local,
                root,
                &cur.left,
                &cur.right,
                None,
            );
        }
        let rel = self.skeleton.forward(Vec3::ZERO, &local);
        let joints = rel.positions.map(|p| p + root);
        FrameOutput {
            local,
            root,
            joints,
            evidence,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MpeConfig, SpcConfig, SynthesisConfig};
    use xrmbt_core::features::RigidPose;
    use xrmbt_core::points::CENTROID_DIM;

    fn nets(depth: bool) -> Networks {
        nets_with(depth, false)
    }

    fn nets_with(depth: bool, ik_legs: bool) -> Networks {
        nets_sized(depth, ik_legs, None)
    }

    fn nets_sized(depth: bool, ik_legs: bool, reference_head_height: Option<f32>) -> Networks {
        nets_reading(depth, ik_legs, false, reference_head_height)
    }

    fn nets_reading(
        depth: bool,
        ik_legs: bool,
        label_centroids: bool,
        reference_head_height: Option<f32>,
    ) -> Networks {
        let mut rng = Rng::new(1);
        let sc = SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 10,
            diffusion_steps: 1000,
            sampling_steps: 2,
            diffusion: true,
            reference_head_height,
        };
        let spc_c = SpcConfig {
            encoder: vec![16, 32, 48],
            decoder: vec![24],
            feature: 8,
            temporal_frames: 3,
            ..Default::default()
        };
        let mpe_c = MpeConfig {
            latent: 16,
            blocks: 1,
            window: 10,
            feature: 8,
            ik_legs,
            label_centroids,
        };
        Networks::random(&sc, depth.then_some((&spc_c, &mpe_c)), &mut rng)
    }

    fn frame(t: usize) -> ThreePoint {
        let x = t as f32 * 0.01;
        ThreePoint {
            head: RigidPose::new(Vec3::new(x, 1.6, -2.0), Quat::from_rotation_y(0.3 + x)),
            left: RigidPose::new(Vec3::new(x - 0.3, 1.0, -2.1), Quat::IDENTITY),
            right: RigidPose::new(Vec3::new(x + 0.3, 1.0, -2.1), Quat::IDENTITY),
        }
    }

    /// With the whole mirror twin the pipeline is mirror-symmetric: the mirrored user (3 points
    /// and depth) gets the mirrored pose, frame by frame. Without it, networks with random
    /// weights are not.
    #[test]
    fn with_the_mirror_twin_the_mirrored_user_gets_the_mirrored_pose() {
        let skeleton = Skeleton::default();
        assert_eq!(
            skeleton.mirrored().offsets,
            skeleton.offsets,
            "a symmetric skeleton"
        );
        let run = |mirror: bool, twin: MirrorTwin| -> Vec<[Quat; NUM_JOINTS]> {
            let mut p = Pipeline::new(nets(true), skeleton.clone(), 7);
            p.estimate_size = false;
            p.plant_feet = false;
            p.align_hands = false;
            p.set_mirror_twin(twin);
            assert_eq!(p.mirror_twin(), twin);
            let points = p.nets.spc.as_ref().unwrap().config.points;
            let flip = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
            let mut rng = Rng::new(5);
            (0..25)
                .map(|t| {
                    let mut tp = frame(t);
                    let mut pts: Vec<Vec3> = (0..points)
                        .map(|_| {
                            let x = rng.range(-0.5, 0.5);
                            Vec3::new(
                                x + t as f32 * 0.01,
                                rng.range(0.2, 1.6),
                                rng.range(-2.6, -1.6),
                            )
                        })
                        .collect();
                    let mut sensor = tp.head.position;
                    if mirror {
                        tp = tp.mirrored();
                        pts.iter_mut().for_each(|q| *q = flip(*q));
                        sensor = flip(sensor);
                    }
                    let depth = (t % 2 == 0).then_some((&pts[..], sensor));
                    p.step(&FrameInput {
                        three_point: tp,
                        depth,
                    })
                    .local
                })
                .collect()
        };
        let worst = |twin: MirrorTwin| {
            let (plain, mirrored) = (run(false, twin), run(true, twin));
            plain
                .iter()
                .zip(&mirrored)
                .flat_map(|(a, b)| {
                    let back = xrmbt_core::skeleton::mirror_local_rotations(b);
                    (0..NUM_JOINTS).map(move |j| 1.0 - a[j].dot(back[j]).abs())
                })
                .fold(0.0f32, f32::max)
        };
        let all = worst(MirrorTwin::AllNetworks);
        assert!(all < 1e-5, "with the whole twin: {all}");
        assert!(worst(MirrorTwin::Off) > 1e-3, "without the twin");
    }

    /// A `DepthNetworks` twin runs no synthesis of its own: its synthesis window is the mirror
    /// of the pipeline's in every frame, where a whole twin's is its own. Without the depth
    /// networks there is nothing for it to run.
    #[test]
    fn a_depth_networks_twin_takes_the_mirrored_synthesis() {
        let synthesis_gap = |runs: MirrorTwin| {
            let mut p = Pipeline::new(nets(true), Skeleton::default(), 7);
            p.set_mirror_twin(runs);
            assert_eq!(p.mirror_twin(), runs);
            let points = p.nets.spc.as_ref().unwrap().config.points;
            let pts: Vec<Vec3> = (0..points)
                .map(|i| Vec3::new(0.01 * i as f32 - 0.3, 0.9, -2.2))
                .collect();
            let mut gap = 0.0f32;
            for t in 0..12 {
                let tp = frame(t);
                p.step(&FrameInput {
                    three_point: tp,
                    depth: (t % 2 == 0).then_some((&pts[..], tp.head.position)),
                });
                let mut own = vec![0.0; p.y.len()];
                mirror_local_6d(&p.y, &mut own);
                let twin = &p.twin.as_ref().unwrap().y;
                gap = own
                    .iter()
                    .zip(twin)
                    .fold(gap, |g, (a, b)| g.max((a - b).abs()));
            }
            gap
        };
        assert_eq!(synthesis_gap(MirrorTwin::DepthNetworks), 0.0);
        assert!(synthesis_gap(MirrorTwin::AllNetworks) > 1e-3);
        let mut p = Pipeline::new(nets(false), Skeleton::default(), 7);
        p.set_mirror_twin(MirrorTwin::DepthNetworks);
        assert_eq!(p.mirror_twin(), MirrorTwin::Off);
    }

    /// A size-invariant synthesis sees a user and the same user k times larger (their
    /// skeleton and their every position about the floor) alike; one that reads positions as
    /// measured does not.
    #[test]
    fn a_size_invariant_synthesis_sees_every_size_alike() {
        let synthesis_pose = |reference: Option<f32>, k_times: bool| -> Vec<f32> {
            let small = Skeleton::default();
            let large = Skeleton {
                offsets: small.offsets.map(|o| o * 1.2),
            };
            let k = standing_head_height(&large) / standing_head_height(&small);
            let (skeleton, k) = if k_times { (large, k) } else { (small, 1.0) };
            let mut p = Pipeline::new(nets_sized(false, false, reference), skeleton, 7);
            p.estimate_size = false;
            for t in 0..15 {
                let mut f = frame(t);
                for pose in [&mut f.head, &mut f.left, &mut f.right] {
                    pose.position *= k;
                }
                p.step(&FrameInput {
                    three_point: f,
                    depth: None,
                });
            }
            p.last.to_vec()
        };
        let largest_difference = |a: Vec<f32>, b: Vec<f32>| {
            a.iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max)
        };
        let invariant = largest_difference(
            synthesis_pose(Some(1.5), false),
            synthesis_pose(Some(1.5), true),
        );
        assert!(
            invariant < 1e-4,
            "size-invariant synthesis moved by {invariant}"
        );
        let measured = largest_difference(synthesis_pose(None, false), synthesis_pose(None, true));
        assert!(
            measured > 1e-2,
            "the as-measured synthesis moved by only {measured}"
        );
    }

    /// The headset filter: a still user's 2 mm headset noise mostly gone from the body, a
    /// walking user's body a few cm behind the headset at most, and less than half that with
    /// the lag put back.
    #[test]
    fn root_filter_removes_noise_and_keeps_up() {
        let run = |filter: Option<OneEuro>, speed: f32| -> (f32, f32) {
            let mut p = Pipeline::new(nets(false), Skeleton::default(), 7);
            p.one_euro = filter;
            let mut rng = Rng::new(3);
            let (mut steps, mut previous, mut lag) = (0.0, None::<Vec3>, 0.0f32);
            for t in 0..120 {
                let mut f = frame(0);
                let noise = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.002;
                let offset = Vec3::X * speed * t as f32 / 60.0 + noise;
                for pose in [&mut f.head, &mut f.left, &mut f.right] {
                    pose.position += offset;
                }
                let out = p.step(&FrameInput {
                    three_point: f,
                    depth: None,
                });
                if t >= 60 {
                    steps += previous.map_or(0.0, |r: Vec3| r.distance(out.root));
                    lag = lag.max((out.joints[15] - f.head.position).length());
                }
                previous = Some(out.root);
            }
            (steps / 59.0, lag)
        };
        let (raw, _) = run(None, 0.0);
        let (filtered, _) = run(Some(DEFAULT_ONE_EURO), 0.0);
        assert!(
            filtered < 0.5 * raw,
            "still: {filtered} m per frame vs {raw} unfiltered"
        );
        let (_, lag) = run(Some(DEFAULT_ONE_EURO), 1.4);
        assert!(lag < 0.06, "at 1.4 m/s the head joint trails by {lag} m");
        // The lead puts back what the low-pass holds back of a steady walk.
        let behind = OneEuro {
            lead: 0.0,
            ..DEFAULT_ONE_EURO
        };
        let (_, lag_behind) = run(Some(behind), 1.4);
        assert!(
            lag < 0.5 * lag_behind,
            "with its lead {lag} m, without {lag_behind} m"
        );
        assert!(one_euro_alpha(1.0) < one_euro_alpha(5.0) && one_euro_alpha(1e9) <= 1.0);
    }

    /// The skeleton grows to the user's standing head height from the first frame, smoothly
    /// after it; a set size wins; `forget_size` starts over.
    #[test]
    fn the_skeleton_follows_the_users_size() {
        use xrmbt_core::proportions::standing_head_height;
        let mut p = Pipeline::new(nets(false), Skeleton::default(), 7);
        let standing_at = |y: f32| {
            let mut f = frame(0);
            let lift = y - f.head.position.y;
            for pose in [&mut f.head, &mut f.left, &mut f.right] {
                pose.position.y += lift;
                pose.rotation = Quat::IDENTITY;
            }
            f
        };
        let input = |f| FrameInput {
            three_point: f,
            depth: None,
        };
        p.step(&input(standing_at(1.80)));
        assert!((standing_head_height(&p.skeleton) - 1.80).abs() < 0.01);
        for _ in 0..600 {
            p.step(&input(standing_at(1.80)));
        }
        let tall = p.posed_size().unwrap();
        assert!(tall.height > 1.9, "{tall:?}");
        p.set_body_size(Some(BodySize {
            height: 1.5,
            arm_span: 1.5,
        }));
        let out = p.step(&input(standing_at(1.80)));
        assert_eq!(p.posed_size().unwrap().height, 1.5);
        assert!(out.joints.iter().all(|j| j.is_finite()));
        p.set_body_size(None);
        p.forget_size();
        p.step(&input(standing_at(1.40)));
        assert!((standing_head_height(&p.skeleton) - 1.40).abs() < 0.01);
        assert!(p.size_estimate().confidence < 0.1);
    }

    /// An MPE that reads the IK legs gets, for every frame of its window, the legs of the IK
    /// baseline run over the session from its first frame (as training runs it over each
    /// sequence), after that frame's 3-point features.
    #[test]
    fn mpe_reads_the_ik_legs_of_the_session() {
        let mut p = Pipeline::new(nets_with(true, true), Skeleton::default(), 7);
        p.estimate_size = false; // the IK below runs on the default skeleton
        let mut ik = IkBaseline::new(Skeleton::default());
        let (w, d) = (10, FEATURE_DIM + LEG_FEATURE_DIM);
        for session in 0..2 {
            let mut legs = Vec::new();
            // 3 cm per frame: the IK feet step several times.
            for t in 0..25 {
                let f = frame(3 * t + session);
                let out = p.step(&FrameInput {
                    three_point: f,
                    depth: None,
                });
                assert!(out.joints.iter().all(|j| j.is_finite()));
                legs.push(leg_features(&ik.solve(&f).0));
            }
            let in_dim = p.nets.mpe.as_ref().unwrap().config.input_dim();
            for k in 0..w {
                let want = &legs[legs.len() - w + k];
                assert_eq!(&p.measured[k * d + FEATURE_DIM..(k + 1) * d], want);
                assert_eq!(
                    &p.measured[k * d..k * d + FEATURE_DIM],
                    &p.sparse[k * FEATURE_DIM..(k + 1) * FEATURE_DIM]
                );
                assert_eq!(
                    &p.mpe_input[k * in_dim..k * in_dim + d],
                    &p.measured[k * d..(k + 1) * d]
                );
            }
            assert_ne!(legs[0], legs[24], "the legs moved");
            p.reset();
            ik.reset();
        }
    }

    /// An MPE that reads the label centroids gets, for each frame of its window, where that
    /// frame's labels put each joint (zeros for a frame without depth), after the SPC feature.
    #[test]
    fn mpe_reads_the_label_centroids_of_each_frame() {
        let mut p = Pipeline::new(
            nets_reading(true, false, true, None),
            Skeleton::default(),
            7,
        );
        let sensor = Vec3::new(0.0, 1.6, -2.0);
        let mut centroids = Vec::new();
        for t in 0..14 {
            let points: Vec<Vec3> = (0..NUM_POINTS)
                .map(|i| Vec3::new(0.1 + 0.001 * t as f32, 0.015 * i as f32, -2.4))
                .collect();
            let depth = (t % 4 != 1).then_some((points.as_slice(), sensor));
            p.step(&FrameInput {
                three_point: frame(t),
                depth,
            });
            let mut c = vec![0.0; CENTROID_DIM];
            if depth.is_some() {
                let probs = p.point_labels().unwrap().to_vec();
                assert!(probs.iter().all(|v| (0.0..=1.0).contains(v)), "softmaxed");
                let rel = p.points_rel.clone();
                label_centroids(&probs, &rel, &mut c);
                assert!(c.iter().any(|v| v.abs() > 1e-3));
            }
            centroids.push(c);
        }
        let mpe = &p.nets.mpe.as_ref().unwrap().config;
        let (in_dim, w) = (mpe.input_dim(), mpe.window);
        let from = mpe.measured_dim() + MOTION_DIM + mpe.feature;
        for k in 0..w {
            let row = &p.mpe_input[k * in_dim..(k + 1) * in_dim];
            let want = &centroids[centroids.len() - w + k];
            for (a, b) in row[from..from + CENTROID_DIM].iter().zip(want) {
                assert!((a - b).abs() < 1e-6, "frame {k}: {a} against {b}");
            }
            let seen = want.iter().any(|v| *v != 0.0);
            assert_eq!(row[in_dim - 1], if seen { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn streams_with_and_without_depth() {
        for with_depth in [false, true] {
            let mut p = Pipeline::new(nets(with_depth), Skeleton::default(), 7);
            p.one_euro = None; // the head joint exactly on the headset
            let points: Vec<Vec3> = (0..NUM_POINTS)
                .map(|i| Vec3::new(0.1, 0.01 * i as f32, -2.3))
                .collect();
            let mut outputs = Vec::new();
            for t in 0..30 {
                let depth = (with_depth && t % 3 != 0)
                    .then_some((points.as_slice(), Vec3::new(0.0, 1.6, -2.0)));
                let out = p.step(&FrameInput {
                    three_point: frame(t),
                    depth,
                });
                assert!(
                    out.local.iter().all(|q| q.is_finite())
                        && out.joints.iter().all(|j| j.is_finite())
                );
                // The root is placed so that the head joint sits on the observed head.
                assert!((out.joints[15] - frame(t).head.position).length() < 1e-4);
                assert!(out.evidence.iter().all(|e| (0.0..=1.0).contains(e)));
                if depth.is_none() {
                    assert!(out.evidence.iter().all(|e| *e == 0.0));
                } else {
                    assert_eq!(
                        p.point_labels().map(|l| l.len()),
                        Some(NUM_POINTS * NUM_CLASSES)
                    );
                }
                outputs.push(out);
            }
            // Reset restarts the session: same inputs, same outputs (seeded sampler).
            p.reset();
            let again = p.step(&FrameInput {
                three_point: frame(0),
                depth: None,
            });
            assert_eq!(again.local, outputs[0].local);
        }
    }
}

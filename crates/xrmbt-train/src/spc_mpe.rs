//! `xrmbt train spc-mpe`: SPC and MPE trained jointly on top of the frozen synthesis network,
//! with a fresh synthesis sample per batch (its diffusion noise makes MPE robust), Adam, and the
//! paper's loss: L = L_rot + 0.01 L_pos + 0.1 L_ce + 0.01 L_spc (or, for the ablation's
//! PC-loss row, a PC-loss term in place of L_spc).

use crate::cli_data::flag;
use crate::ema::WeightAverage;
use crate::error::{self, Error, Result};
use crate::model::layers::values;
use crate::model::losses::{
    cross_entropy, forward_kinematics, lower_position_loss, mse, pc_loss, place_on_head,
    position_distance_loss, position_loss, spc_loss, RigidSurface,
};
use crate::model::mpe::MpeNet;
use crate::model::normalization::DepthNormalization;
use crate::model::spc::{label_centroids, SpcNet};
use crate::recording::Recording;
use crate::train::{
    cosine_schedule, export_network, loss_weight, normalize_flag, number, open_log, plot, run_dir,
};
use crate::train::{
    frame_offsets, initial_weights_device, observed_head, scheduled_learning_rate, spread,
    step_rng, tensor,
};
use crate::train::{Budget, Checkpoint, Pace, RunState, RunningLoss, TrainingBackend};
use crate::windows::{DepthBatch, Split, WindowSampler};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use std::io::Write;
use std::path::{Path, PathBuf};
use xrmbt_core::devices::DeviceConfig;
use xrmbt_core::features::{mirror_features, scale_positions, FEATURE_DIM};
use xrmbt_core::ik::LEG_FEATURE_DIM;
use xrmbt_core::points::{CENTROID_DIM, NUM_POINTS};
use xrmbt_core::proportions::{standing_head_height, ProportionMap};
use xrmbt_core::skeleton::{mirror_local_6d, NUM_JOINTS};
use xrmbt_core::Rng;
use xrmbt_nn::config::{MOTION_DIM, NUM_CLASSES};
use xrmbt_nn::model::ProportionsFile;
use xrmbt_nn::synthesis::Synthesis;
use xrmbt_nn::{MpeConfig, SpcConfig, SynthesisConfig, Weights};

#[derive(Module, Debug)]
pub struct SpcMpe {
    pub spc: SpcNet,
    pub mpe: MpeNet,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    pub rot: f32,
    pub pos: f32,
    pub ce: f32,
    pub spc: f32,
    /// The PC-loss baseline (0 in the recipe; runs from before it existed have none).
    #[serde(default)]
    pub pc: f32,
    /// L_pos again over the lower-body joints only (0 in the recipe).
    #[serde(default)]
    pub pos_lower: f32,
    /// L_pos as the mean joint distance instead of its square (0 in the recipe's first
    /// 1,000 steps; 1, with `pos` 0, in its 300-step continuation).
    #[serde(default)]
    pub pos_distance: f32,
}

impl LossWeights {
    /// The weights the flags give (the paper's where a flag is absent), each a number ≥ 0.
    fn from_args(args: &[&str]) -> Result<Self> {
        Ok(Self {
            rot: 1.0,
            pos: loss_weight(args, "--pos-weight", 0.01)?,
            ce: loss_weight(args, "--ce-weight", 0.1)?,
            spc: loss_weight(args, "--spc-weight", 0.01)?,
            pc: loss_weight(args, "--pc-weight", 0.0)?,
            pos_lower: loss_weight(args, "--pos-lower-weight", 0.0)?,
            pos_distance: loss_weight(args, "--pos-distance-weight", 0.0)?,
        })
    }
}

/// A training window shows the legs when its last frame has this many depth points on a lower
/// leg (as `xrmbt eval`'s legs-in-view rows count them).
pub const LEGS_IN_VIEW_MIN_POINTS: usize = 10;

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SpcMpeRun {
    pub spc: SpcConfig,
    pub mpe: MpeConfig,
    pub synthesis: PathBuf,
    pub data: PathBuf,
    pub batch: usize,
    pub iterations: usize,
    pub learning_rate: f64,
    pub seed: u64,
    pub weights: LossWeights,
    /// Decay of the exported weights' moving average (0: export the last step's weights).
    #[serde(default)]
    pub ema: f32,
    /// Anneal the learning rate to zero along half a cosine over the run (false: constant).
    #[serde(default)]
    pub cosine: bool,
    /// How training windows weight the sequences: 0 every window alike, 1 every sequence
    /// alike ([`crate::windows::WindowSampler`]).
    #[serde(default)]
    pub balance: f32,
    /// `--synthesis-noise σ`: each training window's synthesis sample is offset by a Gaussian
    /// draw of this standard deviation per motion component, the same on every frame of the
    /// window (a deterministic synthesis gives the MPE its training-set error only, which is
    /// smaller than on new people; 0: none).
    #[serde(default)]
    pub synthesis_noise: f32,
    /// `--mirrored-synthesis Q`: this share of each batch's windows is given the synthesis of
    /// the window's mirror image, mirrored back: what the SDK's mirror twin on the depth
    /// networks gives its MPE. 0: the window's own synthesis.
    #[serde(default)]
    pub mirrored_synthesis: f32,
    /// `--synthesis-folds RUN,RUN…`: synthesis runs each trained on some of the training
    /// subjects (`data build --split`); every training window gets its synthesis from a fold
    /// that did not train on the window's subject, so the MPE learns to correct the errors
    /// the synthesis makes on people it has not seen, as at runtime (the synthesis on its own
    /// training windows is better than on new people). Validation and the export keep
    /// `--synthesis`. Empty: every window's synthesis is `--synthesis`. Negative on
    /// validation with two folds (`docs/RESULTS.md`, thirty-third round).
    #[serde(default)]
    pub synthesis_folds: Vec<PathBuf>,
    /// `--out-of-fold-share Q`: with folds, this share of the training windows takes a
    /// fold's synthesis and the rest `--synthesis` (1: every window a fold's). A fold trained
    /// on fewer people errs more than the runtime's synthesis; the share sets how much of
    /// that larger error the MPE learns to correct.
    #[serde(default = "one")]
    pub out_of_fold_share: f32,
    /// `--legs-in-view-share Q`: this share of each batch's windows is drawn from those whose
    /// last frame has at least [`LEGS_IN_VIEW_MIN_POINTS`] depth points on a lower leg (4 % of
    /// the training windows: the MPE otherwise rarely learns from depth that shows the legs);
    /// 0: every window as the sampler draws it.
    #[serde(default)]
    pub legs_in_view_share: f32,
    /// `--normalize on`: standardise SPC's 3-point input and the MPE's measured part and
    /// synthesis pose ([`DepthNormalization`], folded in at export).
    #[serde(default)]
    pub normalize: bool,
    /// `--unlabeled DIR`: every `.xrmbtrec` under DIR gives unlabeled windows; each step adds
    /// `unlabeled_batch` of them, on which only `unlabeled_loss` is computed (averaged with
    /// the mocap batch's same term). `None`: mocap only.
    #[serde(default)]
    pub unlabeled: Option<PathBuf>,
    /// `--unlabeled-loss spc|pc`: the self-supervised term on the unlabeled batch, the
    /// SPC-loss (the paper's recipe) or the plain PC-loss (its Table 3 baseline).
    #[serde(default)]
    pub unlabeled_loss: UnlabeledLoss,
    #[serde(default)]
    pub unlabeled_batch: usize,
    /// `--depth-delay K`: how many frames older the scene a recording's depth frame shows is
    /// than the 3 points it was recorded with (Quest 3's depth arrives late and is repeated;
    /// the quest3 profile's frames are 3–4 frames old). The unlabeled loss pairs each depth
    /// frame with the body of that moment. 0: the same frame.
    #[serde(default)]
    pub depth_delay: usize,
    /// `--init DIR`: SPC and MPE start from the exported weights in DIR (shipped weights or a
    /// run's), their configurations taken from DIR's `spc.json` and `mpe.json`.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// `--label-balance A`: the labels' cross-entropy weights each class by its frequency in
    /// the training points to the power −A ([`label_weights`]; 0: every point alike, as the
    /// paper — the lower legs are 2 % of the points and were labelled right 10 % of the time).
    #[serde(default)]
    pub label_balance: f32,
}

/// The loss an unlabeled batch trains with (it has no ground truth, so one of the two that
/// need none).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UnlabeledLoss {
    #[default]
    Spc,
    Pc,
}

impl UnlabeledLoss {
    fn from_flag(args: &[&str]) -> Result<Self> {
        match flag(args, "--unlabeled-loss") {
            None | Some("spc") => Ok(Self::Spc),
            Some("pc") => Ok(Self::Pc),
            Some(other) => Err(format!("--unlabeled-loss {other}: expected spc or pc").into()),
        }
    }
}

/// What the loss terms need besides the model and the batch.
pub struct TermsSetup<'a> {
    pub spc: &'a SpcConfig,
    pub mpe: &'a MpeConfig,
    /// The PC-loss's body; without it the PC-loss term is zero.
    pub surface: Option<&'a RigidSurface>,
    /// The inputs' standardisation when the run has one.
    pub norm: Option<&'a DepthNormalization>,
    /// Each label class's weight in the cross-entropy (`--label-balance`); `None`: all 1.
    pub label_weights: Option<&'a [f32; NUM_CLASSES]>,
}

/// The loss terms of one batch (tensors, so the total can be back-propagated).
pub struct Terms {
    pub rot: Tensor<1>,
    pub pos: Tensor<1>,
    pub pos_lower: Tensor<1>,
    pub pos_distance: Tensor<1>,
    pub ce: Tensor<1>,
    pub spc: Tensor<1>,
    /// Zero unless a surface was given.
    pub pc: Tensor<1>,
}

/// The PC-loss looks at the newest frames of each window only (the runtime uses the newest;
/// all 31 would cost 8× the memory of the rest of the step).
pub const PC_FRAMES: usize = 4;

/// Cell of the vertex clustering that lightens the PC-loss's surface (716 vertices for the
/// average body).
pub const PC_SURFACE_CELL: f32 = 0.06;

impl Terms {
    pub fn total(&self, w: &LossWeights) -> Tensor<1> {
        self.rot.clone() * w.rot
            + self.pos.clone() * w.pos
            + self.pos_lower.clone() * w.pos_lower
            + self.pos_distance.clone() * w.pos_distance
            + self.ce.clone() * w.ce
            + self.spc.clone() * w.spc
            + self.pc.clone() * w.pc
    }
}

/// Fresh synthesis samples `[B × W × 132]` for the batch's sparse windows (scaled to the
/// network's reference size where it reads them so).
pub fn synthesis_samples(net: &Synthesis, batch: &DepthBatch, rng: &mut Rng) -> Vec<f32> {
    synthesis_samples_by(|_| net, batch, rng)
}

/// [`synthesis_samples`] with window `b`'s sample from `net(b)` (networks of one shape).
pub fn synthesis_samples_by<'a>(
    net: impl Fn(usize) -> &'a Synthesis,
    batch: &DepthBatch,
    rng: &mut Rng,
) -> Vec<f32> {
    let w = batch.base.window;
    let mut scratch = net(0).scratch();
    let mut out = vec![0.0f32; batch.base.size * w * MOTION_DIM];
    let mut sparse = vec![0.0f32; w * FEATURE_DIM];
    for b in 0..batch.base.size {
        let net = net(b);
        sparse.copy_from_slice(&batch.base.sparse[b * w * FEATURE_DIM..(b + 1) * w * FEATURE_DIM]);
        let head_height = standing_head_height(&batch.base.skeleton(b));
        scale_positions(&mut sparse, net.config.input_scale(head_height));
        net.sample(
            &sparse,
            rng,
            &mut scratch,
            &mut out[b * w * MOTION_DIM..(b + 1) * w * MOTION_DIM],
        );
    }
    out
}

/// Replace a share `share` of the windows of `y` `[B × W × 132]` by the synthesis of their
/// mirror image (the mirrored user's 3 points), mirrored back.
pub fn mirror_synthesis(
    net: &Synthesis,
    batch: &DepthBatch,
    y: &mut [f32],
    share: f32,
    rng: &mut Rng,
) {
    if share <= 0.0 {
        return;
    }
    let w = batch.base.window;
    let mut scratch = net.scratch();
    let mut sparse = vec![0.0f32; w * FEATURE_DIM];
    let mut mirrored = vec![0.0f32; w * MOTION_DIM];
    for b in 0..batch.base.size {
        if rng.uniform() >= share {
            continue;
        }
        mirror_features(
            &batch.base.sparse[b * w * FEATURE_DIM..][..w * FEATURE_DIM],
            &mut sparse,
        );
        let head_height = standing_head_height(&batch.base.skeleton(b).mirrored());
        scale_positions(&mut sparse, net.config.input_scale(head_height));
        net.sample(&sparse, rng, &mut scratch, &mut mirrored);
        mirror_local_6d(&mirrored, &mut y[b * w * MOTION_DIM..][..w * MOTION_DIM]);
    }
}

/// Add to every window of `y` `[B × W × 132]` one Gaussian offset of standard deviation
/// `sigma` per motion component, the same on each of its `w` frames.
pub fn offset_windows(y: &mut [f32], w: usize, sigma: f32, rng: &mut Rng) {
    if sigma <= 0.0 {
        return;
    }
    for window in y.chunks_exact_mut(w * MOTION_DIM) {
        let offset: Vec<f32> = (0..MOTION_DIM).map(|_| sigma * rng.normal()).collect();
        for frame in window.chunks_exact_mut(MOTION_DIM) {
            frame.iter_mut().zip(&offset).for_each(|(v, o)| *v += o);
        }
    }
}

/// The networks on one batch: the MPE pose `z` `[B, W, 132]`, its FK (relative joints and
/// global rotations) and the SPC's logits `[B·W, P, 23]`.
struct Forward {
    z: Tensor<3>,
    rel: Tensor<3>,
    rotations: Tensor<4>,
    logits: Tensor<3>,
}

fn forward(
    model: &SpcMpe,
    setup: &TermsSetup,
    batch: &DepthBatch,
    y: Tensor<3>,
    device: &Device,
) -> Forward {
    let (spc, mpe) = (setup.spc, setup.mpe);
    let (b, w, p) = (batch.base.size, batch.base.window, NUM_POINTS);
    let n = b * w;
    let points_rel = tensor(batch.points_rel.clone(), [b, w, p, 3], device);
    let measured = tensor(
        measured_rows(batch, mpe),
        [b, w, mpe.measured_dim()],
        device,
    );
    let mask3 = tensor(batch.mask.clone(), [b, w, 1], device);
    let frame_features = tensor(batch.frame_features.clone(), [b, w, FEATURE_DIM], device);
    let three_point = match setup.norm {
        Some(n) => n.three_point.apply(frame_features),
        None => frame_features,
    };
    let out = model.spc.forward(spc, points_rel.clone(), three_point);
    let mut depth = out.feature * mask3.clone();
    if mpe.label_centroids {
        let c = label_centroids(
            out.logits.clone().reshape([n, p, NUM_CLASSES]),
            points_rel.reshape([n, p, 3]),
        );
        depth = Tensor::cat(
            vec![depth, c.reshape([b, w, CENTROID_DIM]) * mask3.clone()],
            2,
        );
    }
    let input = Tensor::cat(vec![measured, y.clone(), depth, mask3], 2);
    let input = match setup.norm {
        Some(n) => n.mpe_input.apply(input),
        None => input,
    };
    let z = model.mpe.forward(input, y);
    let (rel, rotations) = forward_kinematics(
        z.clone().reshape([n, MOTION_DIM]),
        frame_offsets(&batch.base, device),
    );
    Forward {
        z,
        rel,
        rotations,
        logits: out.logits.reshape([n, p, NUM_CLASSES]),
    }
}

/// Frames `start .. start + len` of every window of a `[B·W, A, C]` tensor, as `[B·len, A, C]`.
fn window_frames(t: Tensor<3>, b: usize, w: usize, start: usize, len: usize) -> Tensor<3> {
    let [_, a, c] = t.dims();
    t.reshape([b, w, a, c])
        .narrow(1, start, len)
        .reshape([b * len, a, c])
}

/// The SPC-loss of `batch` for the networks' outputs `out`: the placed joints against the
/// centroids of the points each joint's labels claim (needs no ground truth). A depth frame
/// shows the scene `depth_delay` frames before the 3 points it arrives with, so its points
/// and labels meet the joints of that moment (each window's first `depth_delay` frames have
/// none).
fn spc_term(out: &Forward, batch: &DepthBatch, depth_delay: usize, device: &Device) -> Tensor<1> {
    let (b, w) = (batch.base.size, batch.base.window);
    let n = b * w;
    let head = observed_head(&batch.base, device);
    let joints = place_on_head(out.rel.clone(), head);
    let points = tensor(batch.points.clone(), [n, NUM_POINTS, 3], device);
    let mask = tensor(batch.mask.clone(), [n, 1, 1], device);
    delayed_spc_loss(
        softmax(out.logits.clone(), 2),
        points,
        joints,
        mask,
        [b, w],
        depth_delay,
    )
}

/// [`spc_loss`] between each window's depth frames (`probs`, `points`, `mask` `[B·W, 1, 1]`)
/// and the joints `depth_delay` frames before them.
fn delayed_spc_loss(
    probs: Tensor<3>,
    points: Tensor<3>,
    joints: Tensor<3>,
    mask: Tensor<3>,
    [b, w]: [usize; 2],
    depth_delay: usize,
) -> Tensor<1> {
    let (k, len) = (depth_delay, w - depth_delay);
    spc_loss(
        window_frames(probs, b, w, k, len),
        window_frames(points, b, w, k, len),
        window_frames(joints, b, w, 0, len),
        window_frames(mask, b, w, k, len).reshape([b * len]),
    )
}

/// The PC-loss of `batch` for the networks' outputs `out`: each point's distance to the
/// default-shape surface hung from the placed joints (needs no ground truth either). The
/// newest `PC_FRAMES` depth frames of every window only, against the body `depth_delay`
/// frames before each.
fn pc_term(
    out: Forward,
    batch: &DepthBatch,
    surface: &RigidSurface,
    depth_delay: usize,
    device: &Device,
) -> Tensor<1> {
    let (b, w, p) = (batch.base.size, batch.base.window, NUM_POINTS);
    let n = b * w;
    let k = PC_FRAMES.min(w - depth_delay);
    let (depth_from, body_from) = (w - k, w - k - depth_delay);
    let placed = place_on_head(out.rel, observed_head(&batch.base, device));
    let r = window_frames(
        out.rotations.reshape([n, NUM_JOINTS * 3, 3]),
        b,
        w,
        body_from,
        k,
    );
    let vertices = surface.place(
        window_frames(placed, b, w, body_from, k),
        r.reshape([b * k, NUM_JOINTS, 3, 3]),
    );
    let mask = tensor(batch.mask.clone(), [n, 1, 1], device);
    let mask_k = window_frames(mask, b, w, depth_from, k).reshape([b * k]);
    let points = tensor(batch.points.clone(), [n, p, 3], device);
    pc_loss(window_frames(points, b, w, depth_from, k), vertices, mask_k)
}

/// The self-supervised loss alone on an unlabeled batch (the fine-tuning's recordings): the
/// SPC-loss, or the PC-loss (zero without a surface), each depth frame against the body
/// `depth_delay` frames before it.
pub fn unlabeled_loss(
    model: &SpcMpe,
    setup: &TermsSetup,
    batch: &DepthBatch,
    y: Vec<f32>,
    loss: UnlabeledLoss,
    depth_delay: usize,
    device: &Device,
) -> Tensor<1> {
    let (b, w) = (batch.base.size, batch.base.window);
    let y = tensor(y, [b, w, MOTION_DIM], device);
    let out = forward(model, setup, batch, y, device);
    match (loss, setup.surface) {
        (UnlabeledLoss::Spc, _) => spc_term(&out, batch, depth_delay, device),
        (UnlabeledLoss::Pc, Some(surface)) => pc_term(out, batch, surface, depth_delay, device),
        (UnlabeledLoss::Pc, None) => Tensor::zeros([1], device),
    }
}

/// Forward pass and loss terms for one batch.
pub fn terms(
    model: &SpcMpe,
    setup: &TermsSetup,
    batch: &DepthBatch,
    y: Vec<f32>,
    device: &Device,
) -> Terms {
    let (b, w, p) = (batch.base.size, batch.base.window, NUM_POINTS);
    let n = b * w;
    let y = tensor(y, [b, w, MOTION_DIM], device);
    let out = forward(model, setup, batch, y, device);
    let mask = tensor(batch.mask.clone(), [n], device);
    let target = tensor(batch.base.motion.clone(), [b, w, MOTION_DIM], device);
    let rot = mse(out.z.clone(), target);
    let head = observed_head(&batch.base, device);
    let gt_pos = tensor(batch.base.positions.clone(), [n, NUM_JOINTS, 3], device);
    let pos = position_loss(out.rel.clone(), head.clone(), gt_pos.clone());
    let pos_lower = lower_position_loss(out.rel.clone(), head.clone(), gt_pos.clone());
    let pos_distance = position_distance_loss(out.rel.clone(), head.clone(), gt_pos);
    // (A class weight on the one-hot target weights each point's negative log-likelihood.)
    let one_hot = match setup.label_weights {
        Some(weights) => batch
            .one_hot
            .chunks(NUM_CLASSES)
            .flat_map(|row| row.iter().zip(weights).map(|(o, w)| o * w))
            .collect(),
        None => batch.one_hot.clone(),
    };
    let ce = cross_entropy(
        out.logits.clone(),
        tensor(one_hot, [n, p, NUM_CLASSES], device),
        mask.clone(),
    );
    let spc_term = spc_term(&out, batch, 0, device);
    let pc = match setup.surface {
        Some(surface) => pc_term(out, batch, surface, 0, device),
        None => Tensor::zeros([1], device),
    };
    Terms {
        rot,
        pos,
        pos_lower,
        pos_distance,
        ce,
        spc: spc_term,
        pc,
    }
}

/// Each label class's cross-entropy weight, its frequency among the labelled points of
/// `one_hot` (`[… × NUM_CLASSES]`) to the power −`exponent`, scaled so the points' mean
/// weight is 1 (the term keeps its size), and at most `MAX_LABEL_WEIGHT` (a class almost
/// never seen — the head, from the headset — cannot take the term over; a class absent from
/// `one_hot` counts as one point).
pub fn label_weights(one_hot: &[f32], exponent: f32) -> [f32; NUM_CLASSES] {
    let mut counts = [0.0f64; NUM_CLASSES];
    for row in one_hot.chunks(NUM_CLASSES) {
        for (c, o) in counts.iter_mut().zip(row) {
            *c += *o as f64;
        }
    }
    let counts = counts.map(|c| c.max(1.0));
    let total: f64 = counts.iter().sum();
    let raw = counts.map(|c| (c / total).powf(-exponent as f64));
    let mean: f64 = counts.iter().zip(&raw).map(|(c, w)| c * w).sum::<f64>() / total;
    raw.map(|w| ((w / mean) as f32).min(MAX_LABEL_WEIGHT))
}

pub const MAX_LABEL_WEIGHT: f32 = 10.0;

fn scalar(t: Tensor<1>) -> f32 {
    values(t)[0]
}

/// A comma-separated list of layer widths, e.g. `--spc-encoder 32,64,128`.
fn widths(args: &[&str], name: &str, default: &[usize]) -> Result<Vec<usize>> {
    flag(args, name).map_or(Ok(default.to_vec()), |v| {
        v.split(',')
            .map(|w| {
                w.trim().parse().map_err(|_| {
                    format!("{name}: `{v}` is not a list of widths like 64,128,256").into()
                })
            })
            .collect()
    })
}

/// `xrmbt train spc-mpe`: configure, open the data and the frozen synthesis, then train with
/// validation, log lines and checkpoints until the iterations or the minutes are spent.
pub fn train(args: &[&str]) -> Result<()> {
    let out = run_dir(args, "train spc-mpe")?;
    let run = configure(args, &out)?;
    let budget = Budget::from_args(args, 100)?;
    let backend = TrainingBackend::from_flag(args)?;
    let device = backend.device()?;
    let data = SpcMpeData::open(&run)?;
    let w = data.synthesis.config.window;
    let ckpt = Checkpoint::new(&out)?;
    let mut state = ckpt.state();
    let start = initial_weights_device(run.seed);
    let mut fresh = SpcMpe {
        spc: SpcNet::new(&run.spc, &start),
        mpe: MpeNet::new(&run.mpe, &start),
    };
    if let Some(dir) = &run.init {
        let read = |name: &str| -> Result<Weights> {
            let path = dir.join(format!("{name}.safetensors"));
            Weights::from_safetensors(&error::read(&path)?).map_err(|e| Error::content(&path, e))
        };
        let content = |name: &str, e| Error::content(&dir.join(format!("{name}.safetensors")), e);
        fresh
            .spc
            .import(&read("spc")?)
            .map_err(|e| content("spc", e))?;
        fresh
            .mpe
            .import(&read("mpe")?)
            .map_err(|e| content("mpe", e))?;
    }
    let fresh = backend.start(fresh, &device);
    let (mut model, mut optim) = ckpt.resume(&state, fresh, AdamConfig::new().init())?;
    let mut averages = resume_averages(&run, &ckpt, &state)?;
    let log_path = out.join("log.csv");
    let header = "step,train_loss,val_loss,val_rot,val_pos_cm,val_ce,val_spc,elapsed_s,val_pc_cm,\
                  val_lower_cm,train_pos_cm,train_lower_cm,unlabeled_spc";
    let mut log = open_log(&log_path, header, state.step == 0)?;
    let mut write_line = |step: usize, train_loss: f64, elapsed_s: f64, model: &SpcMpe| {
        let v = validate(model, &run, &data, &data.val, &data.val_starts, &device);
        let t = validate(model, &run, &data, &data.train, &data.train_starts, &device);
        let u = data.unlabeled.as_ref().map_or(f64::NAN, |u| {
            validate_unlabeled(model, &run, &data, u, &device)
        });
        let line = format!(
            "{step},{train_loss:.6},{:.6},{:.6},{:.3},{:.5},{:.5},{elapsed_s:.1},{:.3},{:.3},{:.3},{:.3},{u:.5}",
            v.total,
            v.rot,
            100.0 * v.pos.sqrt(),
            v.ce,
            v.spc,
            100.0 * v.pc,
            100.0 * v.pos_lower.sqrt(),
            100.0 * t.pos.sqrt(),
            100.0 * t.pos_lower.sqrt(),
        );
        writeln!(log, "{line}").map_err(|e| Error::io(&log_path, e))
    };
    if state.step == 0 {
        // Before the first step the MPE's residual is zero: this line is the synthesis alone,
        // the baseline the curves must go below (no training loss yet: NaN).
        write_line(0, f64::NAN, 0.0, &model)?;
    }
    let pace = Pace::start(&state, budget.minutes);
    let mut running = RunningLoss::default();
    while state.step < run.iterations {
        let mut rng = step_rng(run.seed, state.step);
        let picks: Vec<usize> = (0..run.batch)
            .map(|_| data.draw(run.legs_in_view_share, &mut rng))
            .collect();
        let batch = data.train.depth_batch(&picks, w);
        let mut y = if data.folds.is_empty() {
            synthesis_samples(&data.synthesis, &batch, &mut rng)
        } else {
            // A share of 1 draws nothing, so such runs draw what they drew before the share.
            let share = run.out_of_fold_share;
            let folded: Vec<bool> = (0..run.batch)
                .map(|_| share >= 1.0 || rng.uniform() < share)
                .collect();
            let net = |b: usize| match folded[b] {
                true => &data.folds[data.fold_of_sequence[data.train.sequence_of(picks[b])]],
                false => &data.synthesis,
            };
            synthesis_samples_by(net, &batch, &mut rng)
        };
        mirror_synthesis(
            &data.synthesis,
            &batch,
            &mut y,
            run.mirrored_synthesis,
            &mut rng,
        );
        offset_windows(&mut y, w, run.synthesis_noise, &mut rng);
        let mut loss = terms(&model, &data.setup(&run), &batch, y, &device);
        if let Some(u) = &data.unlabeled {
            // The paper's fine-tuning: the SPC-loss (or the PC-loss) on the mocap and the
            // unlabeled batch, averaged; every other term on mocap only.
            let picks: Vec<usize> = (0..run.unlabeled_batch)
                .map(|_| u.sampler.draw(&mut rng))
                .collect();
            let batch = u.split.depth_batch(&picks, w);
            let y = synthesis_samples(&data.synthesis, &batch, &mut rng);
            let kind = run.unlabeled_loss;
            let setup = data.setup(&run);
            let u = unlabeled_loss(&model, &setup, &batch, y, kind, run.depth_delay, &device);
            match kind {
                UnlabeledLoss::Spc => loss.spc = (loss.spc + u) * 0.5,
                UnlabeledLoss::Pc => loss.pc = (loss.pc + u) * 0.5,
            }
        }
        let loss = loss.total(&run.weights);
        running.add(scalar(loss.clone()));
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(run.learning_rate_at(state.step), model, grads);
        if let Some([spc, mpe]) = &mut averages {
            spc.update(&model.spc.to_weights())?;
            mpe.update(&model.mpe.to_weights())?;
        }

        let done = pace.step(&mut state, run.iterations);
        if state.step.is_multiple_of(10) || done {
            pace.print(&state, run.iterations, running.mean());
        }
        if budget.evaluate_at(state.step) || done {
            write_line(state.step, running.mean(), state.elapsed_s, &model)?;
            running = RunningLoss::default();
        }
        if budget.checkpoint_at(state.step) || done {
            ckpt.save(&model, &optim, &state)?;
            save(&out, &ckpt, &run, &data, &model, averages.as_ref())?;
            plot(&log_path, &out.join("curves.png"))?;
        }
        if done {
            break;
        }
    }
    eprintln!("done: step {}, weights in {}", state.step, out.display());
    Ok(())
}

impl SpcMpeRun {
    /// The learning rate of step `step`: constant, or annealed to zero along half a cosine.
    fn learning_rate_at(&self, step: usize) -> f64 {
        scheduled_learning_rate(self.learning_rate, step, self.iterations, self.cosine, 0.0)
    }
}

/// The body filter's radius a dataset was built with (its `split.json`; the default filter's
/// where it has none, as every dataset made before the radius was recorded).
fn dataset_body_radius(data: &Path) -> Result<f32> {
    #[derive(serde::Deserialize)]
    struct Record {
        #[serde(default)]
        body_radius: Option<f32>,
    }
    let default = xrmbt_core::points::BodyFilter::default().radius;
    let path = data.join("split.json");
    if !path.is_file() {
        return Ok(default);
    }
    let record: Record = error::read_json(&path)?;
    Ok(record.body_radius.unwrap_or(default))
}

/// The run's configuration: a resumed run's own `run.json` (only `--iters` may change it),
/// else one from the flags; checked and written back to `run.json`.
fn configure(args: &[&str], out: &Path) -> Result<SpcMpeRun> {
    let config_path = out.join("run.json");
    let weights = LossWeights::from_args(args)?;
    let run: SpcMpeRun = if config_path.is_file() {
        let mut r: SpcMpeRun = error::read_json(&config_path)?;
        r.iterations = number(args, "--iters", r.iterations)?;
        r
    } else {
        let synthesis = PathBuf::from(
            flag(args, "--synthesis").ok_or("train spc-mpe needs --synthesis SYNTHESIS_RUN")?,
        );
        let sc: SynthesisConfig = error::read_json(&synthesis.join("synthesis.json"))?;
        let init = flag(args, "--init").map(PathBuf::from);
        let data =
            PathBuf::from(flag(args, "--data").ok_or("train spc-mpe needs --data DATASET_DIR")?);
        let (spc, mpe) = match &init {
            // The networks' shapes are the given weights'; they have any standardisation folded
            // in already.
            Some(dir) => {
                if normalize_flag(args)? {
                    return Err(
                        "--init weights have their standardisation folded in: leave \
                                --normalize off"
                            .into(),
                    );
                }
                let spc: SpcConfig = error::read_json(&dir.join("spc.json"))?;
                let mpe: MpeConfig = error::read_json(&dir.join("mpe.json"))?;
                if mpe.window != sc.window {
                    return Err(format!(
                        "{}: the MPE's window is {} frames, the synthesis's {}",
                        dir.display(),
                        mpe.window,
                        sc.window
                    )
                    .into());
                }
                (spc, mpe)
            }
            None => {
                let default = SpcConfig::default();
                let spc = SpcConfig {
                    temporal_frames: number(args, "--temporal-frames", default.temporal_frames)?,
                    encoder: widths(args, "--spc-encoder", &default.encoder)?,
                    decoder: widths(args, "--spc-decoder", &default.decoder)?,
                    feature: number(args, "--spc-feature", default.feature)?,
                    body_radius: dataset_body_radius(&data)?,
                    ..default
                };
                spc.validate()?;
                let mpe = MpeConfig {
                    latent: number(args, "--mpe-latent", MpeConfig::default().latent)?,
                    blocks: number(args, "--mpe-blocks", MpeConfig::default().blocks)?,
                    window: sc.window,
                    feature: spc.feature,
                    ik_legs: args.contains(&"--ik-legs"),
                    label_centroids: args.contains(&"--label-centroids"),
                };
                (spc, mpe)
            }
        };
        let batch: usize = number(args, "--batch", 16)?;
        SpcMpeRun {
            unlabeled: flag(args, "--unlabeled").map(PathBuf::from),
            // The paper's 32 beside 128.
            unlabeled_batch: number(args, "--unlabeled-batch", batch.div_ceil(4))?,
            unlabeled_loss: UnlabeledLoss::from_flag(args)?,
            depth_delay: number(args, "--depth-delay", 0)?,
            init,
            spc,
            mpe,
            synthesis,
            data,
            batch,
            iterations: number(args, "--iters", 2000)?,
            learning_rate: number(args, "--lr", 3e-4)?,
            seed: number(args, "--seed", 1)?,
            ema: number(args, "--ema", 0.0)?,
            balance: number(args, "--balance", 0.0)?,
            synthesis_noise: number(args, "--synthesis-noise", 0.0)?,
            mirrored_synthesis: number(args, "--mirrored-synthesis", 0.0)?,
            synthesis_folds: flag(args, "--synthesis-folds")
                .map_or(Vec::new(), |v| v.split(',').map(PathBuf::from).collect()),
            out_of_fold_share: number(args, "--out-of-fold-share", 1.0)?,
            legs_in_view_share: number(args, "--legs-in-view-share", 0.0)?,
            label_balance: number(args, "--label-balance", 0.0)?,
            cosine: cosine_schedule(args)?,
            normalize: normalize_flag(args)?,
            weights,
        }
    };
    run.spc.validate()?;
    run.mpe.validate()?;
    // The SPC learns behind the body filter its data was made with; weights made behind
    // another would be trained on points the runtime never gives them.
    let radius = dataset_body_radius(&run.data)?;
    if (run.spc.body_radius - radius).abs() > 1e-4 {
        return Err(format!(
            "{}: its points were kept within {radius} m of the head, the SPC's within {} m \
             (rebuild the data with `xrmbt data build --body-radius {}`)",
            run.data.display(),
            run.spc.body_radius,
            run.spc.body_radius
        )
        .into());
    }
    if !(0.0..=2.0).contains(&run.label_balance) {
        return Err(format!(
            "--label-balance {}: expected an exponent from 0 to 2",
            run.label_balance
        )
        .into());
    }
    if run.batch == 0 || run.learning_rate.is_nan() || run.learning_rate <= 0.0 {
        return Err("--batch must be ≥ 1 and --lr positive".into());
    }
    WindowSampler::check_balance(run.balance)?;
    if !(0.0..=1.0).contains(&run.legs_in_view_share) {
        return Err(format!(
            "--legs-in-view-share {}: expected a share from 0 to 1",
            run.legs_in_view_share
        )
        .into());
    }
    if !run.synthesis_folds.is_empty() && run.mirrored_synthesis > 0.0 {
        return Err("--synthesis-folds with --mirrored-synthesis: choose one".into());
    }
    if !(0.0..=1.0).contains(&run.out_of_fold_share) {
        return Err(format!(
            "--out-of-fold-share {}: expected a share from 0 to 1",
            run.out_of_fold_share
        )
        .into());
    }
    if run.unlabeled.is_some() && run.unlabeled_batch == 0 {
        return Err("--unlabeled-batch must be ≥ 1".into());
    }
    let window = run.mpe.window;
    if run.depth_delay >= window {
        return Err(format!(
            "--depth-delay {}: expected fewer frames than the window's {window}",
            run.depth_delay
        )
        .into());
    }
    if run.unlabeled_loss == UnlabeledLoss::Pc && run.weights.pc <= 0.0 {
        return Err("--unlabeled-loss pc needs --pc-weight above 0".into());
    }
    error::write_json(&config_path, &run)?;
    Ok(run)
}

/// What an SPC + MPE run trains on: the frozen synthesis, the dataset's splits, the window
/// sampler, the validation windows and (for the PC-loss) the body surface.
struct SpcMpeData {
    synthesis: Synthesis,
    /// `--synthesis-folds`: the fold syntheses, and for every training sequence the fold
    /// that gives its windows their synthesis (empty without folds).
    folds: Vec<Synthesis>,
    fold_of_sequence: Vec<usize>,
    train: Split,
    val: Split,
    sampler: WindowSampler,
    /// The training windows whose last frame shows the legs (`--legs-in-view-share`).
    legs_in_view: Vec<usize>,
    /// Up to 64 validation windows spread over the split.
    val_starts: Vec<usize>,
    /// 64 training windows spread over the split, scored like the validation ones (the
    /// learning curve's training side).
    train_starts: Vec<usize>,
    surface: Option<RigidSurface>,
    /// The inputs' standardisation, when the run has one (from 512 training windows).
    norm: Option<DepthNormalization>,
    /// The labels' class weights, when the run balances them (from the same windows).
    label_weights: Option<[f32; NUM_CLASSES]>,
    unlabeled: Option<Unlabeled>,
}

/// The unlabeled recordings' windows, their sampler (every recording alike) and up to 64
/// fixed windows for the log's `unlabeled_spc` column.
struct Unlabeled {
    split: Split,
    sampler: WindowSampler,
    starts: Vec<usize>,
}

/// Every `.xrmbtrec` under `dir` (sorted), each checked; a bad one is an error naming its file
/// and frame. Recordings with fewer than `min_frames` frames of P body points are skipped and
/// counted.
pub fn unlabeled_recordings(dir: &Path, min_frames: usize) -> Result<(Vec<Recording>, usize)> {
    let mut paths = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))? {
            let path = entry.map_err(|e| Error::io(&d, e))?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "xrmbtrec") {
                paths.push(path);
            }
        }
    }
    paths.sort();
    if paths.is_empty() {
        return Err(format!(
            "--unlabeled {}: no .xrmbtrec recordings there",
            dir.display()
        )
        .into());
    }
    let (mut kept, mut skipped) = (Vec::new(), 0);
    for path in &paths {
        let r = Recording::parse(&error::read(path)?).map_err(|e| Error::content(path, e))?;
        let with_points = r
            .frames
            .iter()
            .filter(|f| f.points.len() == NUM_POINTS)
            .count();
        if with_points < min_frames {
            skipped += 1;
        } else {
            kept.push(r);
        }
    }
    if kept.is_empty() {
        return Err(format!(
            "--unlabeled {}: none of its {} recordings has {min_frames} frames of {NUM_POINTS} body points",
            dir.display(),
            paths.len()
        )
        .into());
    }
    Ok((kept, skipped))
}

/// The body proportions in `dir`'s `proportions.json` (the canonical skeleton scaled by
/// height where there is none), for the unlabeled recordings' estimated skeletons.
fn proportions_in(dir: Option<&Path>) -> Result<ProportionMap> {
    let Some(path) = dir
        .map(|d| d.join("proportions.json"))
        .filter(|p| p.is_file())
    else {
        return Ok(ProportionMap::uniform());
    };
    let file: ProportionsFile = error::read_json(&path)?;
    file.to_map().map_err(|e| Error::content(&path, e))
}

fn one() -> f32 {
    1.0
}

/// `--synthesis-folds`: each fold run's exported synthesis (the main one's shape) and the
/// subjects it trained on (its data's `split.json`); for every training sequence, the first
/// fold that did not train on its subject. A subject every fold trained on is an error.
fn synthesis_folds(
    dirs: &[PathBuf],
    main: &SynthesisConfig,
    train: &Split,
) -> Result<(Vec<Synthesis>, Vec<usize>)> {
    if dirs.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let mut folds = Vec::new();
    let mut trained_on: Vec<Vec<String>> = Vec::new();
    for dir in dirs {
        let run: crate::train::RunConfig = error::read_json(&dir.join("run.json"))
            .map_err(|e| format!("--synthesis-folds needs synthesis run directories: {e}"))?;
        let sc: SynthesisConfig = error::read_json(&dir.join("synthesis.json"))?;
        if sc != *main {
            return Err(format!("{}: not the shape of --synthesis", dir.display()).into());
        }
        let path = dir.join("synthesis.safetensors");
        let weights = Weights::from_safetensors(&error::read(&path)?)
            .map_err(|e| Error::content(&path, e))?;
        folds.push(Synthesis::load(&sc, &weights).map_err(|e| Error::content(&path, e))?);
        #[derive(serde::Deserialize)]
        struct Record {
            train: Vec<String>,
        }
        let record: Record = error::read_json(&run.data.join("split.json"))?;
        trained_on.push(record.train);
    }
    Ok((folds, out_of_fold(train.subjects(), &trained_on)?))
}

/// For every sequence's subject, the first fold whose training subjects do not include it.
fn out_of_fold(subjects: &[String], trained_on: &[Vec<String>]) -> Result<Vec<usize>> {
    subjects
        .iter()
        .map(|subject| {
            trained_on
                .iter()
                .position(|t| !t.contains(subject))
                .ok_or_else(|| format!("--synthesis-folds: every fold trained on {subject}").into())
        })
        .collect()
}

impl SpcMpeData {
    fn open(run: &SpcMpeRun) -> Result<Self> {
        let sc: SynthesisConfig = error::read_json(&run.synthesis.join("synthesis.json"))?;
        let weights_path = run.synthesis.join("synthesis.safetensors");
        let weights = Weights::from_safetensors(&error::read(&weights_path)?)
            .map_err(|e| Error::content(&weights_path, e))?;
        let synthesis =
            Synthesis::load(&sc, &weights).map_err(|e| Error::content(&weights_path, e))?;
        let w = sc.window;
        let train = Split::open(&run.data.join("train.bin"))?;
        let val = Split::open(&run.data.join("val.bin"))?;
        let (folds, fold_of_sequence) = synthesis_folds(&run.synthesis_folds, &sc, &train)?;
        let sampler = train
            .sampler(w, run.balance)
            .map_err(|e| Error::content(&run.data, e))?;
        let val_starts = spread(&val.window_starts(w), 64);
        let train_windows = train.window_starts(w);
        let legs_in_view = if run.legs_in_view_share > 0.0 {
            let v = train.legs_in_view(&train_windows, w, LEGS_IN_VIEW_MIN_POINTS);
            eprintln!(
                "{} of {} training windows show the legs (≥ {LEGS_IN_VIEW_MIN_POINTS} points); {:.0} % \
                 of each batch is drawn from them",
                v.len(),
                train_windows.len(),
                100.0 * run.legs_in_view_share
            );
            if v.is_empty() {
                return Err("--legs-in-view-share: no training window shows the legs".into());
            }
            v
        } else {
            Vec::new()
        };
        let train_starts = spread(&train_windows, 64);
        if val_starts.is_empty() {
            let data = run.data.display();
            return Err(format!("no windows of {w} frames in {data}").into());
        }
        let unlabeled = match &run.unlabeled {
            Some(dir) => {
                let (recordings, skipped) = unlabeled_recordings(dir, w)?;
                let proportions = proportions_in(run.init.as_deref())?;
                let split =
                    Split::from_recordings(&recordings, &DeviceConfig::default(), &proportions);
                // Every recording alike: a long one does not take the fine-tuning over.
                let sampler = split.sampler(w, 1.0).map_err(|e| Error::content(dir, e))?;
                let starts = spread(&split.window_starts(w), 64);
                eprintln!(
                    "unlabeled: {} recordings ({skipped} skipped: fewer than {w} frames with \
                     {NUM_POINTS} body points), {} windows",
                    recordings.len(),
                    split.window_starts(w).len()
                );
                Some(Unlabeled {
                    split,
                    sampler,
                    starts,
                })
            }
            None => None,
        };
        let fitted = (run.normalize || run.label_balance != 0.0)
            .then(|| train.depth_batch(&spread(&train_windows, 512), w));
        let norm = fitted.as_ref().filter(|_| run.normalize).map(|batch| {
            let y = synthesis_samples(&synthesis, batch, &mut Rng::new(999));
            let measured = measured_rows(batch, &run.mpe);
            DepthNormalization::fit(&batch.frame_features, &measured, &y, &run.mpe)
        });
        let label_weights = fitted
            .as_ref()
            .filter(|_| run.label_balance != 0.0)
            .map(|batch| label_weights(&batch.one_hot, run.label_balance));
        if let Some(weights) = &label_weights {
            eprintln!(
                "label weights (--label-balance {}): {weights:.2?}",
                run.label_balance
            );
        }
        Ok(Self {
            synthesis,
            folds,
            fold_of_sequence,
            train,
            val,
            sampler,
            legs_in_view,
            val_starts,
            train_starts,
            surface: pc_surface(run)?,
            norm,
            label_weights,
            unlabeled,
        })
    }

    /// One training window: with probability `legs_share` one that shows the legs, else the
    /// sampler's (a share of 0 draws nothing more, so older runs draw what they drew).
    fn draw(&self, legs_share: f32, rng: &mut Rng) -> usize {
        if legs_share > 0.0 && rng.range(0.0, 1.0) < legs_share {
            self.legs_in_view[rng.below(self.legs_in_view.len())]
        } else {
            self.sampler.draw(rng)
        }
    }

    fn setup<'a>(&'a self, run: &'a SpcMpeRun) -> TermsSetup<'a> {
        TermsSetup {
            spc: &run.spc,
            mpe: &run.mpe,
            surface: self.surface.as_ref(),
            norm: self.norm.as_ref(),
            label_weights: self.label_weights.as_ref(),
        }
    }
}

/// The MPE's measured part of every frame of `batch`, `[B·W × measured_dim]`: the 3-point
/// features, then the IK legs if it reads them.
fn measured_rows(batch: &DepthBatch, c: &MpeConfig) -> Vec<f32> {
    if !c.ik_legs {
        return batch.base.sparse.clone();
    }
    let legs = batch.ik_legs.chunks_exact(LEG_FEATURE_DIM);
    batch
        .base
        .sparse
        .chunks_exact(FEATURE_DIM)
        .zip(legs)
        .flat_map(|(f, l)| f.iter().chain(l).copied())
        .collect()
}

/// The PC-loss's body when the run has one: MakeHuman's average shape (the paper: "a default
/// shape").
fn pc_surface(run: &SpcMpeRun) -> Result<Option<RigidSurface>> {
    if run.weights.pc <= 0.0 {
        return Ok(None);
    }
    let wheel = xrmbt_sim::anny::find_wheel()
        .ok_or("--pc-weight needs the Anny wheel: run scripts/fetch-anny.sh")?;
    let mut model = xrmbt_sim::body::BodyModel::load(&wheel)?;
    let body = model
        .body(&xrmbt_sim::body::BodyShape::AVERAGE)?
        .decimated(PC_SURFACE_CELL);
    eprintln!("PC-loss surface: {} vertices", body.vertices.len());
    Ok(Some(RigidSurface::of(&body)))
}

/// The moving averages of SPC and MPE when the run keeps them (checkpointed as their
/// uncorrected sums).
fn resume_averages(
    run: &SpcMpeRun,
    ckpt: &Checkpoint,
    state: &RunState,
) -> Result<Option<[WeightAverage; 2]>> {
    if run.ema <= 0.0 {
        return Ok(None);
    }
    let sum = |name: &str| -> Result<Weights> {
        if state.step == 0 {
            return Ok(Weights::default());
        }
        let path = ckpt.path(&format!("ema-{name}.safetensors"));
        Weights::from_safetensors(&error::read(&path)?).map_err(|e| Error::content(&path, e))
    };
    Ok(Some([
        WeightAverage::new(run.ema, sum("spc")?, state.step)?,
        WeightAverage::new(run.ema, sum("mpe")?, state.step)?,
    ]))
}

/// Fixed windows' mean loss terms (rot, pos, pos_lower and pc are squared metres / radians).
struct Validation {
    total: f64,
    rot: f64,
    pos: f64,
    pos_lower: f64,
    ce: f64,
    spc: f64,
    pc: f64,
}

/// The loss terms on `split`'s windows at `starts`, with a fixed synthesis-noise stream.
fn validate(
    model: &SpcMpe,
    run: &SpcMpeRun,
    data: &SpcMpeData,
    split: &Split,
    starts: &[usize],
    device: &Device,
) -> Validation {
    let w = data.synthesis.config.window;
    let mut rng = Rng::new(777);
    let mut sums = [0.0f64; 7];
    let chunks: Vec<&[usize]> = starts.chunks(run.batch).collect();
    for chunk in &chunks {
        let batch = split.depth_batch(chunk, w);
        let y = synthesis_samples(&data.synthesis, &batch, &mut rng);
        let t = terms(model, &data.setup(run), &batch, y, device);
        let parts = [
            scalar(t.total(&run.weights)),
            scalar(t.rot),
            scalar(t.pos),
            scalar(t.pos_lower),
            scalar(t.ce),
            scalar(t.spc),
            scalar(t.pc),
        ];
        for (s, v) in sums.iter_mut().zip(parts) {
            *s += v as f64 / chunks.len() as f64;
        }
    }
    let [total, rot, pos, pos_lower, ce, spc, pc] = sums;
    Validation {
        total,
        rot,
        pos,
        pos_lower,
        ce,
        spc,
        pc,
    }
}

/// The SPC-loss on the unlabeled recordings' fixed windows, with a fixed synthesis-noise
/// stream (the only loss they have).
fn validate_unlabeled(
    model: &SpcMpe,
    run: &SpcMpeRun,
    data: &SpcMpeData,
    u: &Unlabeled,
    device: &Device,
) -> f64 {
    let w = data.synthesis.config.window;
    let mut rng = Rng::new(778);
    let chunks: Vec<&[usize]> = u.starts.chunks(run.batch).collect();
    let mut sum = 0.0;
    for chunk in &chunks {
        let batch = u.split.depth_batch(chunk, w);
        let y = synthesis_samples(&data.synthesis, &batch, &mut rng);
        let spc = unlabeled_loss(
            model,
            &data.setup(run),
            &batch,
            y,
            UnlabeledLoss::Spc,
            run.depth_delay,
            device,
        );
        sum += scalar(spc) as f64;
    }
    sum / chunks.len().max(1) as f64
}

/// Export SPC and MPE into `dir` as the runtime loads them: the standardisation folded in.
fn export(
    dir: &Path,
    run: &SpcMpeRun,
    data: &SpcMpeData,
    spc: Weights,
    mpe: Weights,
) -> Result<()> {
    let (spc, mpe) = match &data.norm {
        Some(n) => {
            let fold = |e| format!("cannot fold the standardisation in: {e}");
            (
                n.fold_spc(spc, &run.spc).map_err(fold)?,
                n.fold_mpe(mpe, &run.mpe).map_err(fold)?,
            )
        }
        None => (spc, mpe),
    };
    export_network(dir, "spc", &spc, &run.spc)?;
    export_network(dir, "mpe", &mpe, &run.mpe)
}

/// The weights the runtime loads: the moving averages when the run keeps them (then the last
/// step's weights go to `last/` beside them, and the averages' sums to the checkpoint), else
/// the last step's.
fn save(
    out: &Path,
    ckpt: &Checkpoint,
    run: &SpcMpeRun,
    data: &SpcMpeData,
    model: &SpcMpe,
    averages: Option<&[WeightAverage; 2]>,
) -> Result<()> {
    let (spc, mpe) = match averages {
        Some([spc, mpe]) => {
            for (name, avg) in [("spc", spc), ("mpe", mpe)] {
                let path = ckpt.path(&format!("ema-{name}.safetensors"));
                let bytes = avg
                    .sum()
                    .to_safetensors()
                    .map_err(|e| Error::content(&path, e))?;
                error::write(&path, bytes)?;
            }
            let last = out.join("last");
            error::create_dir_all(&last)?;
            let (s, m) = (model.spc.to_weights(), model.mpe.to_weights());
            export(&last, run, data, s, m)?;
            (spc.average(), mpe.average())
        }
        None => (model.spc.to_weights(), model.mpe.to_weights()),
    };
    export(out, run, data, spc, mpe)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::windows::Batch;

    /// Each sequence is given a fold that did not train on its subject; a subject every fold
    /// trained on is an error naming it.
    #[test]
    fn every_window_is_synthesised_by_a_fold_that_never_saw_its_subject() {
        let names = |v: &[&str]| -> Vec<String> { v.iter().map(|s| s.to_string()).collect() };
        let folds = [names(&["a", "b"]), names(&["c"])];
        let picked = out_of_fold(&names(&["a", "c", "b", "d"]), &folds).unwrap();
        assert_eq!(picked, [1, 0, 1, 0]);
        let err = out_of_fold(&names(&["a"]), &[names(&["a"]), names(&["a", "c"])]);
        assert!(err
            .unwrap_err()
            .to_string()
            .contains("every fold trained on a"));
    }

    /// The synthesis noise moves each window by one offset on all its frames, windows apart.
    #[test]
    fn synthesis_noise_is_one_offset_per_window() {
        let (b, w) = (3, 4);
        let mut y = vec![0.5f32; b * w * MOTION_DIM];
        offset_windows(&mut y, w, 0.1, &mut Rng::new(2));
        let frame = |b: usize, k: usize| &y[(b * w + k) * MOTION_DIM..(b * w + k + 1) * MOTION_DIM];
        for b in 0..3 {
            assert!((1..w).all(|k| frame(b, k) == frame(b, 0)));
        }
        assert_ne!(frame(0, 0), frame(1, 0));
        let spread = frame(0, 0).iter().map(|v| (v - 0.5).powi(2)).sum::<f32>() / MOTION_DIM as f32;
        assert!((0.004..0.02).contains(&spread), "variance {spread}");
        let mut untouched = vec![0.5f32; w * MOTION_DIM];
        offset_windows(&mut untouched, w, 0.0, &mut Rng::new(2));
        assert!(untouched.iter().all(|v| *v == 0.5));
    }

    /// Given a walk, a mirrored-synthesis window is the synthesis of the mirrored walker (its
    /// features made from the mirrored poses), mirrored back; share 0 leaves the windows alone.
    #[test]
    fn a_mirrored_synthesis_window_is_the_mirrored_walkers_synthesis_mirrored_back() {
        use xrmbt_core::features::{three_point_features, RigidPose, ThreePoint};
        use xrmbt_core::glam::{Quat, Vec3};
        use xrmbt_core::heading::HeadingFrame;
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
        let nets = xrmbt_nn::model::load_networks_dir(&dir, false).unwrap();
        let (net, w) = (&nets.synthesis, nets.synthesis.config.window);
        let walk: Vec<ThreePoint> = (0..=w)
            .map(|t| {
                let (t, z) = (t as f32, -0.02 * t as f32);
                let swing = 0.15 * (t / 6.0).sin();
                ThreePoint {
                    head: RigidPose::new(Vec3::new(0.05, 1.6, z), Quat::from_rotation_y(0.2)),
                    left: RigidPose::new(Vec3::new(-0.25, 0.95, z + swing), Quat::IDENTITY),
                    right: RigidPose::new(
                        Vec3::new(0.3, 1.0, z - swing),
                        Quat::from_rotation_x(0.3),
                    ),
                }
            })
            .collect();
        let batch_of = |poses: &[ThreePoint]| {
            let last = poses[w].head;
            let heading = HeadingFrame::from_head(last.position, last.rotation);
            let sparse = (0..w)
                .flat_map(|k| three_point_features(&poses[k], &poses[k + 1], &heading))
                .collect();
            let offsets = xrmbt_core::Skeleton::default().offsets;
            DepthBatch {
                base: Batch {
                    size: 1,
                    window: w,
                    sparse,
                    motion: Vec::new(),
                    positions: Vec::new(),
                    offsets: offsets.iter().flat_map(|o| o.to_array()).collect(),
                    head: Vec::new(),
                },
                points_rel: Vec::new(),
                frame_features: Vec::new(),
                points: Vec::new(),
                one_hot: Vec::new(),
                mask: Vec::new(),
                ik_legs: Vec::new(),
            }
        };
        let mirrored_walk: Vec<ThreePoint> = walk.iter().map(|tp| tp.mirrored()).collect();
        let (walker, mirrored) = (batch_of(&walk), batch_of(&mirrored_walk));
        let mut y = synthesis_samples(net, &walker, &mut Rng::new(1));
        let plain = y.clone();
        mirror_synthesis(net, &walker, &mut y, 0.0, &mut Rng::new(1));
        assert_eq!(y, plain);
        mirror_synthesis(net, &walker, &mut y, 1.0, &mut Rng::new(1));
        let mut expected = vec![0.0; y.len()];
        mirror_local_6d(
            &synthesis_samples(net, &mirrored, &mut Rng::new(1)),
            &mut expected,
        );
        let gap = y
            .iter()
            .zip(&expected)
            .fold(0.0f32, |g, (a, b)| g.max((a - b).abs()));
        assert!(gap < 1e-4, "{gap}");
        let moved = y
            .iter()
            .zip(&plain)
            .fold(0.0f32, |g, (a, b)| g.max((a - b).abs()));
        assert!(
            moved > 1e-3,
            "the synthesis is not mirror-symmetric: {moved}"
        );
    }

    /// Balanced by frequency, each class weighs the same in all; the points' mean weight is 1.
    #[test]
    fn label_weights_balance_the_classes_and_keep_the_mean() {
        let point = |class: usize| {
            let mut row = [0.0f32; NUM_CLASSES];
            row[class] = 1.0;
            row
        };
        // 90 torso points, 10 foot points, and a frame without depth (all zeros).
        let mut one_hot: Vec<f32> = (0..90).flat_map(|_| point(0)).collect();
        one_hot.extend((0..10).flat_map(|_| point(10)));
        one_hot.extend([0.0; NUM_CLASSES]);
        let w = label_weights(&one_hot, 1.0);
        assert!((90.0 * w[0] - 10.0 * w[10]).abs() < 1e-3, "{w:?}");
        let mean = (90.0 * w[0] + 10.0 * w[10] + 21.0 * w[5]) / 121.0;
        assert!((mean - 1.0).abs() < 1e-4, "mean {mean}");
        // Half-way: the rare class up, less than in proportion.
        let half = label_weights(&one_hot, 0.5);
        assert!(
            half[10] > half[0] && half[10] / half[0] < w[10] / w[0],
            "{half:?}"
        );
        assert!(label_weights(&one_hot, 0.0)
            .iter()
            .all(|w| (w - 1.0).abs() < 1e-6));
        // A class seen once in 10,000 points is held at the cap.
        let mut rare: Vec<f32> = (0..9999).flat_map(|_| point(0)).collect();
        rare.extend(point(15));
        assert_eq!(label_weights(&rare, 1.0)[15], MAX_LABEL_WEIGHT);
    }

    /// An SPC and an MPE small enough for a test step, over windows of 4 frames.
    fn tiny_networks(ik_legs: bool) -> (SpcConfig, MpeConfig) {
        let spc = SpcConfig {
            points: NUM_POINTS,
            encoder: vec![8, 16, 24],
            decoder: vec![16],
            feature: 8,
            temporal_frames: 2,
            ..Default::default()
        };
        let mpe = MpeConfig {
            latent: 16,
            blocks: 1,
            window: 4,
            feature: 8,
            ik_legs,
            label_centroids: ik_legs,
        };
        (spc, mpe)
    }

    /// Frames without depth contribute nothing to L_ce, L_spc and the PC-loss; the pose terms
    /// stay finite.
    #[test]
    fn frames_without_depth_only_train_the_pose() {
        let device = Device::flex();
        // With the IK legs, so the batch's legs reach the MPE here too.
        let (spc, mpe) = tiny_networks(true);
        let model = SpcMpe {
            spc: SpcNet::new(&spc, &device),
            mpe: MpeNet::new(&mpe, &device),
        };
        let (b, w) = (2, 4);
        let mut rng = Rng::new(1);
        let mut noise = |n: usize| (0..n).map(|_| rng.normal()).collect::<Vec<f32>>();
        let batch = DepthBatch {
            base: Batch {
                size: b,
                window: w,
                sparse: noise(b * w * FEATURE_DIM),
                motion: noise(b * w * MOTION_DIM),
                positions: noise(b * w * NUM_JOINTS * 3),
                offsets: xrmbt_core::Skeleton::default()
                    .offsets
                    .iter()
                    .flat_map(|o| o.to_array())
                    .cycle()
                    .take(b * 66)
                    .collect(),
                head: noise(b * w * 3),
            },
            points_rel: noise(b * w * NUM_POINTS * 3),
            frame_features: noise(b * w * FEATURE_DIM),
            points: noise(b * w * NUM_POINTS * 3),
            one_hot: vec![0.0; b * w * NUM_POINTS * NUM_CLASSES],
            mask: vec![0.0; b * w],
            ik_legs: noise(b * w * LEG_FEATURE_DIM),
        };
        let surface = RigidSurface {
            joint: vec![0, 4, 15],
            local: vec![[0.1, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.1, 0.0]],
        };
        let y = noise(b * w * MOTION_DIM);
        let setup = TermsSetup {
            spc: &spc,
            mpe: &mpe,
            surface: Some(&surface),
            norm: None,
            label_weights: None,
        };
        let t = terms(&model, &setup, &batch, y.clone(), &device);
        assert_eq!(scalar(t.ce), 0.0);
        assert_eq!(scalar(t.spc), 0.0);
        assert_eq!(scalar(t.pc), 0.0);
        let pos = scalar(t.pos);
        assert!(scalar(t.rot).is_finite() && pos.is_finite() && pos > 0.0);
        // With depth in every frame the PC-loss is a positive distance.
        let seen = DepthBatch {
            mask: vec![1.0; b * w],
            ..batch
        };
        let pc = scalar(terms(&model, &setup, &seen, y, &device).pc);
        assert!(pc.is_finite() && pc > 0.0, "{pc}");
    }

    /// A short synthetic headset recording at `rate` Hz: the user walks forward with the
    /// controllers at the hips; every frame but the first few has P body points in a column
    /// under the head.
    fn walking_recording(rate: f64, frames: usize) -> Recording {
        use crate::recording::{RecordedFrame, RecordedPose};
        use xrmbt_core::glam::{Quat, Vec3};
        let mut rng = Rng::new(3);
        let frames = (0..frames)
            .map(|k| {
                let t = k as f64 / rate;
                let head = Vec3::new(0.0, 1.65, -0.8 * t as f32);
                let grip = |side: f32| RecordedPose {
                    position: head + Vec3::new(0.25 * side, -0.7, -0.1),
                    orientation: Quat::IDENTITY,
                };
                let points = if k < 3 {
                    Vec::new()
                } else {
                    (0..NUM_POINTS)
                        .map(|_| {
                            head + Vec3::new(
                                0.15 * rng.normal(),
                                -0.3 - 1.2 * rng.uniform(),
                                0.1 * rng.normal(),
                            )
                        })
                        .collect()
                };
                RecordedFrame {
                    time: t,
                    head: RecordedPose {
                        position: head,
                        orientation: Quat::IDENTITY,
                    },
                    // The left grip is lost for a moment.
                    left: (!(10..14).contains(&k)).then(|| grip(-1.0)),
                    right: Some(grip(1.0)),
                    points,
                }
            })
            .collect();
        Recording { frames }
    }

    #[test]
    fn recordings_become_unlabeled_windows_at_the_model_rate() {
        let r = walking_recording(90.0, 91); // 1 s at 90 Hz
        let split =
            Split::from_recordings(&[r], &DeviceConfig::default(), &ProportionMap::uniform());
        let w = 8;
        // 61 model frames (0 … 1 s at 60 Hz): 54 windows of 8.
        assert_eq!(split.window_starts(w).len(), 61 + 1 - w);
        let batch = split.depth_batch(&[0], w);
        // The first recorded frames had no points: no depth there, depth after.
        assert_eq!(&batch.mask[..3], &[0.0, 0.0, 1.0]);
        assert!(batch.points.iter().all(|v| v.is_finite()));
        assert!(batch.base.sparse.iter().all(|v| v.is_finite()));
    }

    /// Three windows of a short walking recording and the rest pose as the synthesis's guess
    /// for each of their frames.
    fn recording_batch(mpe: &MpeConfig) -> (DepthBatch, Vec<f32>) {
        let split = Split::from_recordings(
            &[walking_recording(60.0, 40)],
            &DeviceConfig::default(),
            &ProportionMap::uniform(),
        );
        let batch = split.depth_batch(&[10, 20, 30], mpe.window);
        let rest = (0..3 * mpe.window)
            .flat_map(|_| {
                (0..NUM_JOINTS).flat_map(|_| xrmbt_core::rotation::quat_to_6d(Default::default()))
            })
            .collect();
        (batch, rest)
    }

    /// `--backend wgpu` trains as flex does: the same start, five Adam steps of every loss
    /// term on both, the losses and the exported weights compared (lavapipe stands in for a
    /// GPU in the tests).
    #[cfg(feature = "wgpu")]
    #[test]
    fn flex_and_wgpu_train_alike() {
        let (spc, mpe) = tiny_networks(false);
        let (batch, rest) = recording_batch(&mpe);
        let surface = RigidSurface {
            joint: (0..NUM_JOINTS).collect(),
            local: vec![[0.0, 0.05, 0.0]; NUM_JOINTS],
        };
        let setup = TermsSetup {
            spc: &spc,
            mpe: &mpe,
            surface: Some(&surface),
            norm: None,
            label_weights: None,
        };
        let weights = LossWeights {
            rot: 1.0,
            pos: 10.0,
            ce: 0.1,
            spc: 1.0,
            pc: 1.0,
            pos_lower: 1.0,
            pos_distance: 1.0,
        };
        let flex = Device::flex().autodiff();
        flex.seed(2);
        let start = (
            SpcNet::new(&spc, &flex).to_weights(),
            MpeNet::new(&mpe, &flex).to_weights(),
        );
        let train_on = |device: Device| {
            let mut model = SpcMpe {
                spc: SpcNet::new(&spc, &device),
                mpe: MpeNet::new(&mpe, &device),
            };
            model.spc.import(&start.0).unwrap();
            model.mpe.import(&start.1).unwrap();
            let mut optim = AdamConfig::new().init();
            let mut losses = Vec::new();
            for _ in 0..5 {
                let loss = terms(&model, &setup, &batch, rest.clone(), &device).total(&weights);
                losses.push(scalar(loss.clone()));
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(1e-3, model, grads);
            }
            (losses, model.mpe.to_weights())
        };
        let (flex_losses, flex_mpe) = train_on(Device::flex().autodiff());
        let wgpu = crate::train::TrainingBackend::Wgpu.device().unwrap();
        let (wgpu_losses, wgpu_mpe) = train_on(wgpu);
        eprintln!("losses: flex {flex_losses:?}, wgpu {wgpu_losses:?}");
        for (a, b) in flex_losses.iter().zip(&wgpu_losses) {
            assert!((a - b).abs() <= 1e-4 * a.abs(), "flex {a}, wgpu {b}");
        }
        let largest_difference = |x: &Weights, y: &Weights| {
            let mut largest = 0.0f32;
            for (name, (_, a)) in &x.tensors {
                for (u, v) in a.iter().zip(&y.tensors[name].1) {
                    largest = largest.max((u - v).abs());
                }
            }
            largest
        };
        // Five Adam steps of lr 1e-3 move a weight up to 5e-3; the backends agree on far less.
        let moved = largest_difference(&flex_mpe, &start.1);
        let apart = largest_difference(&flex_mpe, &wgpu_mpe);
        eprintln!("MPE weights: moved {moved}, flex against wgpu {apart}");
        assert!(moved > 1e-3, "the steps did not train: moved {moved}");
        assert!(apart < 1e-4, "exported MPE weights differ by {apart}");
    }

    #[test]
    fn the_delayed_spc_loss_meets_each_depth_frame_with_the_body_of_its_moment() {
        // Five joints walk 0.2 m a frame (twice the SPC-loss's 0.1 m dead zone); every depth
        // frame shows them where they were two frames before (frames 0 and 1: at frame 0).
        let (w, delay, seen) = (6, 2, 5);
        let p = 2 * seen;
        let at = |t: usize, j: usize| [0.3 * j as f32, 1.0, 0.2 * t as f32];
        let joints: Vec<f32> = (0..w)
            .flat_map(|t| (0..NUM_JOINTS).flat_map(move |j| at(t, j)))
            .collect();
        let points: Vec<f32> = (0..w)
            .flat_map(|t| (0..p).flat_map(move |i| at(t.saturating_sub(delay), i / 2)))
            .collect();
        let probs: Vec<f32> = (0..w * p)
            .flat_map(|k| (0..NUM_CLASSES).map(move |c| f32::from(c == k % p / 2)))
            .collect();
        let device = Device::flex();
        let loss = |d: usize| {
            scalar(delayed_spc_loss(
                tensor(probs.clone(), [w, p, NUM_CLASSES], &device),
                tensor(points.clone(), [w, p, 3], &device),
                tensor(joints.clone(), [w, NUM_JOINTS, 3], &device),
                tensor(vec![1.0; w], [w, 1, 1], &device),
                [1, w],
                d,
            ))
        };
        let (aligned, one_off, now) = (loss(delay), loss(1), loss(0));
        assert!(aligned < 1e-6, "paired with their own moment: {aligned} m");
        assert!(
            one_off > 0.05 && now > one_off + 0.05,
            "{one_off} m, {now} m"
        );
    }

    #[test]
    fn the_spc_learns_behind_its_datasets_body_filter_and_init_weights_must_match_it() {
        let dir = std::env::temp_dir().join(format!("xrmbt-radius-{}", std::process::id()));
        let data = dir.join("data");
        std::fs::create_dir_all(&data).unwrap();
        std::fs::write(data.join("split.json"), r#"{"body_radius": 1.2}"#).unwrap();
        let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../../pkg/models/default");
        let data_arg = data.to_str().unwrap();
        let args = ["--data", data_arg, "--synthesis", shipped];
        std::fs::create_dir_all(dir.join("fresh")).unwrap();
        let fresh = configure(&args, &dir.join("fresh")).unwrap();
        assert_eq!(fresh.spc.body_radius, 1.2);
        // The shipped SPC was trained behind the default 0.8 m filter.
        let init = [&args[..], &["--init", shipped]].concat();
        std::fs::create_dir_all(dir.join("init")).unwrap();
        let err = configure(&init, &dir.join("init")).unwrap_err().to_string();
        assert!(
            err.contains("within 1.2 m") && err.contains("0.8 m"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_fine_tuning_step_lowers_either_unlabeled_loss_on_a_recording() {
        // The PC-loss's body: one vertex on every joint (enough for the gradient to exist).
        let surface = RigidSurface {
            joint: (0..NUM_JOINTS).collect(),
            local: vec![[0.0; 3]; NUM_JOINTS],
        };
        for kind in [UnlabeledLoss::Spc, UnlabeledLoss::Pc] {
            let device = Device::flex().autodiff();
            device.seed(2);
            let (spc, mpe) = tiny_networks(false);
            let mut model = SpcMpe {
                spc: SpcNet::new(&spc, &device),
                mpe: MpeNet::new(&mpe, &device),
            };
            let (batch, rest) = recording_batch(&mpe);
            let setup = TermsSetup {
                spc: &spc,
                mpe: &mpe,
                surface: Some(&surface),
                norm: None,
                label_weights: None,
            };
            let loss =
                |m: &SpcMpe| unlabeled_loss(m, &setup, &batch, rest.clone(), kind, 0, &device);
            let before = scalar(loss(&model));
            assert!(before > 0.0, "{kind:?} {before}");
            // Plain gradient steps: Adam scales every gradient to about ±1, the rounding noise
            // of parameters the loss hardly touches too, so its first steps are not
            // reproducible.
            let mut optim = burn::optim::SgdConfig::new().init();
            for _ in 0..3 {
                let l = loss(&model);
                let grads = GradientsParams::from_grads(l.backward(), &model);
                model = optim.step(1e-2, model, grads);
            }
            let after = scalar(loss(&model));
            assert!(after < before, "{kind:?}: {before} → {after}");
        }
    }
}

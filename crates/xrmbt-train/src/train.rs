//! `xrmbt train synthesis`: pre-training AGRoL's DiffMLP on the simulated dataset, with
//! checkpoints (model + Adam state, resumed automatically), a progress line with loss and ETA,
//! a CSV log, a PNG of the curves and the exported weights for the runtime.

use crate::cli_data::flag;
use crate::error::{self, Error, Result};
use crate::fit_probe::FitProbe;
use crate::model::losses::{forward_kinematics, mse, place_on_head, position_distance_loss};
use crate::model::normalization::Normalization;
use crate::model::synthesis::SynthesisNet;
use crate::plot::{line_chart, Series};
use crate::render::Image;
use crate::windows::{Batch, Split, WindowSampler};
use burn::module::Module;
use burn::optim::{AdamConfig, AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::metrics::SequenceMetrics;
use xrmbt_core::proportions::standing_head_height;
use xrmbt_core::skeleton::{Skeleton, HANDS, NUM_JOINTS};
use xrmbt_core::Rng;
use xrmbt_core::MODEL_RATE_HZ;
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::synthesis::{cosine_alphas_cumprod, Synthesis};
use xrmbt_nn::{SynthesisConfig, Weights};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RunConfig {
    pub model: SynthesisConfig,
    pub batch: usize,
    pub iterations: usize,
    pub learning_rate: f64,
    pub seed: u64,
    pub data: PathBuf,
    /// The position terms beside the 6D MSE (all 0 in runs made before they existed).
    #[serde(default)]
    pub loss: SynthesisLoss,
    /// `--normalize`: standardise the input (and a regression network's output) with the
    /// training windows' statistics, folded into the exported weights.
    #[serde(default)]
    pub normalize: bool,
    /// `--lr-schedule cosine`: the learning rate falls along a half cosine to a tenth of
    /// `--lr` at `--iters` (constant by default, and in older runs).
    #[serde(default)]
    pub cosine_lr: bool,
    /// `--balance`: how training windows weight the sequences, 0 every window alike (as
    /// before the option), 1 every sequence alike ([`WindowSampler`]).
    #[serde(default)]
    pub balance: f32,
    /// `--weight-decay`: AdamW's decoupled weight decay (each step every weight shrinks by
    /// learning rate × this); 0, plain Adam, as in older runs.
    #[serde(default)]
    pub weight_decay: f32,
    /// `--dropout`: the probability with which the MLP blocks' residual branches are zeroed
    /// while training (the probe and the export see the whole network); 0 in older runs.
    #[serde(default)]
    pub dropout: f64,
    /// `--init DIR`: the run starts from the synthesis exported in DIR (its shape and any
    /// standardisation folded into it are DIR's) instead of from random weights.
    #[serde(default)]
    pub init: Option<PathBuf>,
}

impl RunConfig {
    /// The learning rate of step `step`.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        scheduled_learning_rate(
            self.learning_rate,
            step,
            self.iterations,
            self.cosine_lr,
            0.1,
        )
    }
}

/// `--lr-schedule constant|cosine` (default constant): whether the run anneals along a cosine.
pub fn cosine_schedule(args: &[&str]) -> Result<bool> {
    match flag(args, "--lr-schedule").unwrap_or("constant") {
        "constant" => Ok(false),
        "cosine" => Ok(true),
        other => Err(format!("--lr-schedule: `{other}` is not constant or cosine").into()),
    }
}

/// Where a trainer computes (`--backend flex|wgpu`, default flex). flex is burn's pure-Rust
/// CPU backend, which every build has; wgpu is burn's GPU backend (Vulkan, Metal or DX12),
/// only in an xrmbt built with `--features wgpu`. Same networks, losses and exports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainingBackend {
    Flex,
    Wgpu,
}

impl TrainingBackend {
    pub fn from_flag(args: &[&str]) -> Result<Self> {
        match flag(args, "--backend").unwrap_or("flex") {
            "flex" => Ok(Self::Flex),
            "wgpu" => Ok(Self::Wgpu),
            other => Err(format!("--backend: `{other}` is not flex or wgpu").into()),
        }
    }

    /// The backend's device with autodiff. wgpu is probed with one small computation, so a
    /// machine without an adapter is an error here, not a panic mid-run.
    pub fn device(self) -> Result<Device> {
        match self {
            Self::Flex => Ok(Device::flex().autodiff()),
            Self::Wgpu => wgpu_device(),
        }
    }

    /// `model`, made on [`initial_weights_device`], ready to train on `device`. burn draws a
    /// parameter lazily, on first use; flex keeps that (the shipped weights' runs drew so),
    /// wgpu draws every parameter now, in the module's order, and takes the copies.
    pub fn start<M: Module>(self, model: M, device: &Device) -> M {
        struct Draw;
        impl burn::module::ModuleVisitor for Draw {
            fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
                param.val();
            }
        }
        match self {
            Self::Flex => model,
            Self::Wgpu => {
                model.visit(&mut Draw);
                // `fork`, not `to_device`: the copies are leaves of the new device's graph.
                model.fork(device)
            }
        }
    }
}

/// The device a run's initial weights are drawn on: flex, seeded (burn draws them from its own
/// generator: seed it, or no two runs match). Each backend has its own generator, so the
/// weights are drawn here for every backend and moved by [`TrainingBackend::start`].
pub fn initial_weights_device(seed: u64) -> Device {
    let device = Device::flex().autodiff();
    device.seed(seed);
    device
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    let probe = std::panic::catch_unwind(|| {
        let device = Device::wgpu(burn::tensor::DeviceKind::DefaultDevice).autodiff();
        let t = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &device);
        (crate::model::layers::values(t.sum()) == [3.0]).then_some(device)
    });
    match probe {
        Ok(Some(device)) => Ok(device),
        _ => Err(
            "--backend wgpu: no usable wgpu adapter (a GPU with Vulkan, Metal or DX12; \
                  lavapipe for a CPU stand-in)"
                .into(),
        ),
    }
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device> {
    Err("--backend wgpu: this xrmbt was built without it \
         (cargo build --release -p xrmbt-train --features wgpu)"
        .into())
}

/// `--normalize on|off` (default off): whether the run standardises its networks' inputs.
pub fn normalize_flag(args: &[&str]) -> Result<bool> {
    match flag(args, "--normalize").unwrap_or("off") {
        "on" => Ok(true),
        "off" => Ok(false),
        other => Err(format!("--normalize: `{other}` is not on or off").into()),
    }
}

/// The learning rate of step `step` of `iterations`: `base`, or with `cosine` annealed along
/// half a cosine from `base` to `floor × base` (both trainers' `--lr-schedule cosine`).
pub fn scheduled_learning_rate(
    base: f64,
    step: usize,
    iterations: usize,
    cosine: bool,
    floor: f64,
) -> f64 {
    if !cosine {
        return base;
    }
    let done = (step as f64 / iterations.max(1) as f64).min(1.0);
    base * (floor + (1.0 - floor) * 0.5 * (1.0 + (std::f64::consts::PI * done).cos()))
}

/// Weights of the synthesis loss's position terms, each against the 6D rotation MSE
/// (`--pos-weight`, `--pos-distance-weight`, `--hand-weight`, `--velocity-weight`). The
/// rotations alone leave the hands 12–15 cm from the controllers that are the network's
/// input: an error at the shoulder costs the same as one at the wrist, and nothing says where
/// the chain ends up.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SynthesisLoss {
    /// L_pos: every joint's position (m²) through FK on the window's body, hung from the
    /// observed head as the runtime hangs it.
    pub pos: f64,
    /// L_pos as the metric measures it: the joints' mean distance (m), softened
    /// ([`position_distance_loss`]); 0 in runs made before it existed.
    #[serde(default)]
    pub pos_distance: f64,
    /// The two wrists' positions again (m²).
    pub hand: f64,
    /// Joint velocities (m/s, squared) against the ground truth's: the regression variant's
    /// output jumps between frames without it.
    pub velocity: f64,
}

impl SynthesisLoss {
    fn from_args(args: &[&str]) -> Result<Self> {
        Ok(Self {
            pos: loss_weight(args, "--pos-weight", 0.0)?,
            pos_distance: loss_weight(args, "--pos-distance-weight", 0.0)?,
            hand: loss_weight(args, "--hand-weight", 0.0)?,
            velocity: loss_weight(args, "--velocity-weight", 0.0)?,
        })
    }

    fn uses_positions(&self) -> bool {
        self.pos > 0.0 || self.pos_distance > 0.0 || self.hand > 0.0 || self.velocity > 0.0
    }

    /// The whole loss of predicted clean motion `pred` `[B, W, 132]` on `batch`.
    pub fn of(&self, pred: Tensor<3>, target: Tensor<3>, batch: &Batch) -> Tensor<1> {
        let rot = mse(pred.clone(), target);
        if !self.uses_positions() {
            return rot;
        }
        let device = pred.device();
        let (b, w) = (batch.size, batch.window);
        let n = b * w;
        let offsets = frame_offsets(batch, &device);
        let (rel, _) = forward_kinematics(pred.reshape([n, MOTION_DIM]), offsets);
        let head = observed_head(batch, &device);
        let placed = place_on_head(rel.clone(), head.clone());
        let truth = tensor(batch.positions.clone(), [n, NUM_JOINTS, 3], &device);
        let mut loss = rot;
        if self.pos > 0.0 {
            loss = loss + mse(placed.clone(), truth.clone()) * self.pos as f32;
        }
        if self.pos_distance > 0.0 {
            let distance = position_distance_loss(rel, head, truth.clone());
            loss = loss + distance * self.pos_distance as f32;
        }
        if self.hand > 0.0 {
            let hands = |t: Tensor<3>| t.narrow(1, HANDS[0], HANDS.len());
            loss = loss + mse(hands(placed.clone()), hands(truth.clone())) * self.hand as f32;
        }
        if self.velocity > 0.0 && w > 1 {
            let velocity = |t: Tensor<3>| {
                let t = t.reshape([b, w, NUM_JOINTS * 3]);
                (t.clone().narrow(1, 1, w - 1) - t.narrow(1, 0, w - 1)) * MODEL_RATE_HZ
            };
            loss = loss + mse(velocity(placed), velocity(truth)) * self.velocity as f32;
        }
        loss
    }
}

/// Progress of a run, saved with its checkpoint.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RunState {
    pub step: usize,
    pub elapsed_s: f64,
}

/// A run's checkpoint: model, Adam state and progress, saved and resumed together.
pub struct Checkpoint {
    dir: PathBuf,
}

impl Checkpoint {
    pub fn new(run: &Path) -> Result<Self> {
        let dir = run.join("checkpoint");
        error::create_dir_all(&dir)?;
        Ok(Self { dir })
    }

    /// A file beside the checkpoint's own.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Where the run stopped (step 0 for a new run).
    pub fn state(&self) -> RunState {
        std::fs::read_to_string(self.dir.join("state.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or_default()
    }

    /// The saved model and optimizer when the run has progress, else the fresh ones given.
    pub fn resume<M: Module>(
        &self,
        state: &RunState,
        model: M,
        optim: ModuleOptimizer,
    ) -> Result<(M, ModuleOptimizer)> {
        if state.step == 0 {
            return Ok((model, optim));
        }
        let (model_path, optim_path) = (self.dir.join("model.bpk"), self.dir.join("optim.bpk"));
        let model = model
            .try_load_file(&model_path)
            .map_err(|e| Error::content(&model_path, format!("cannot resume from it: {e}")))?;
        let optim = optim
            .load(&optim_path)
            .map_err(|e| Error::content(&optim_path, format!("cannot resume from it: {e}")))?;
        eprintln!("resumed at step {}", state.step);
        Ok((model, optim))
    }

    pub fn save<M: Module>(
        &self,
        model: &M,
        optim: &ModuleOptimizer,
        state: &RunState,
    ) -> Result<()> {
        let (model_path, optim_path) = (self.dir.join("model.bpk"), self.dir.join("optim.bpk"));
        model
            .clone()
            .save_file(&model_path)
            .map_err(|e| Error::content(&model_path, format!("cannot save the model: {e}")))?;
        optim
            .save(&optim_path)
            .map_err(|e| Error::content(&optim_path, format!("cannot save Adam's state: {e}")))?;
        let path = self.dir.join("state.json");
        let json = serde_json::to_string(state).map_err(|e| Error::content(&path, e))?;
        error::write(&path, json)
    }
}

/// Adam, or AdamW where the run decays its weights (plain Adam keeps older runs' steps).
fn optimizer(weight_decay: f32) -> ModuleOptimizer {
    if weight_decay > 0.0 {
        AdamWConfig::new().with_weight_decay(weight_decay).init()
    } else {
        AdamConfig::new().init()
    }
}

fn preset(name: &str) -> Result<SynthesisConfig> {
    match name {
        "paper" => Ok(SynthesisConfig::paper()),
        "regression" => Ok(SynthesisConfig::regression()),
        "realtime" => Ok(SynthesisConfig {
            latent: 256,
            blocks: 6,
            window: 41,
            sampling_steps: 2,
            ..SynthesisConfig::paper()
        }),
        other => Err(format!("unknown preset `{other}` (paper, regression, realtime)").into()),
    }
}

pub fn number<T: std::str::FromStr>(args: &[&str], name: &str, default: T) -> Result<T> {
    flag(args, name).map_or(Ok(default), |v| {
        v.parse()
            .map_err(|_| format!("{name}: `{v}` is not a valid number").into())
    })
}

/// A loss term's weight `name` (`default` where the flag is absent): a number ≥ 0, else a
/// clear error rather than a run trained on it.
pub fn loss_weight<T>(args: &[&str], name: &str, default: T) -> Result<T>
where
    T: std::str::FromStr + Copy + Into<f64> + std::fmt::Display,
{
    let w = number(args, name, default)?;
    let v: f64 = w.into();
    if !(v.is_finite() && v >= 0.0) {
        return Err(format!("{name} must be a number ≥ 0, got {w}").into());
    }
    Ok(w)
}

pub fn tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// Every frame's bone offsets `[B·W, 22, 3]`: each window's body, repeated over its frames.
pub fn frame_offsets(batch: &Batch, device: &Device) -> Tensor<3> {
    let (b, w) = (batch.size, batch.window);
    tensor(batch.offsets.clone(), [b, 1, NUM_JOINTS, 3], device)
        .repeat_dim(1, w)
        .reshape([b * w, NUM_JOINTS, 3])
}

/// The observed head of every frame `[B·W, 3]` (where the losses hang the predicted body).
pub fn observed_head(batch: &Batch, device: &Device) -> Tensor<2> {
    tensor(batch.head.clone(), [batch.size * batch.window, 3], device)
}

/// Noisy inputs, targets and timestep embeddings for one batch.
fn diffusion_inputs(
    batch: &Batch,
    c: &SynthesisConfig,
    alphas: &[f64],
    rng: &mut Rng,
    device: &Device,
) -> (Tensor<3>, Tensor<3>, Tensor<3>, Tensor<2>) {
    let (b, w) = (batch.size, batch.window);
    let per = w * MOTION_DIM;
    let mut x_t = vec![0.0f32; b * per];
    let mut steps = vec![0usize; b];
    if c.diffusion {
        for i in 0..b {
            let t = rng.below(c.diffusion_steps);
            steps[i] = t;
            let (sa, sb) = (alphas[t].sqrt() as f32, (1.0 - alphas[t]).sqrt() as f32);
            for k in 0..per {
                x_t[i * per + k] = sa * batch.motion[i * per + k] + sb * rng.normal();
            }
        }
    }
    (
        tensor(x_t, [b, w, MOTION_DIM], device),
        tensor(batch.sparse.clone(), [b, w, FEATURE_DIM], device),
        tensor(batch.motion.clone(), [b, w, MOTION_DIM], device),
        SynthesisNet::embed_timesteps(&steps, c.latent, device),
    )
}

fn scalar(t: Tensor<1>) -> f32 {
    crate::model::layers::values(t)[0]
}

/// The run directory of `--out`, made if new.
pub fn run_dir(args: &[&str], command: &str) -> Result<PathBuf> {
    let out = PathBuf::from(flag(args, "--out").ok_or(format!("{command} needs --out RUN_DIR"))?);
    error::create_dir_all(&out)?;
    Ok(out)
}

/// How long a run may go and how often it evaluates and checkpoints.
pub struct Budget {
    /// `--minutes`: wall-clock minutes of this invocation (unbounded by default).
    pub minutes: f64,
    pub eval_every: usize,
    pub checkpoint_every: usize,
}

impl Budget {
    pub fn from_args(args: &[&str], checkpoint_every: usize) -> Result<Self> {
        let budget = Self {
            minutes: number(args, "--minutes", f64::INFINITY)?,
            eval_every: number(args, "--eval-every", 100)?,
            checkpoint_every: number(args, "--checkpoint-every", checkpoint_every)?,
        };
        if budget.eval_every == 0 || budget.checkpoint_every == 0 {
            return Err("--eval-every and --checkpoint-every must be at least 1".into());
        }
        Ok(budget)
    }

    /// Whether step `step` (just taken) is one to evaluate / checkpoint at.
    pub fn evaluate_at(&self, step: usize) -> bool {
        step.is_multiple_of(self.eval_every)
    }

    pub fn checkpoint_at(&self, step: usize) -> bool {
        step.is_multiple_of(self.checkpoint_every)
    }
}

/// A run's clock: when this invocation started, from which step, and its time budget.
pub struct Pace {
    started: Instant,
    first_step: usize,
    base_elapsed: f64,
    minutes: f64,
}

impl Pace {
    pub fn start(state: &RunState, minutes: f64) -> Self {
        Self {
            started: Instant::now(),
            first_step: state.step,
            base_elapsed: state.elapsed_s,
            minutes,
        }
    }

    /// Count a step taken; true when the run is done (all iterations, or the minutes spent).
    pub fn step(&self, state: &mut RunState, iterations: usize) -> bool {
        state.step += 1;
        let elapsed = self.started.elapsed().as_secs_f64();
        state.elapsed_s = self.base_elapsed + elapsed;
        state.step >= iterations || elapsed > self.minutes * 60.0
    }

    /// One progress line: step, mean loss since the last line, pace and the time left
    /// (bounded by the run's `--minutes` budget).
    pub fn print(&self, state: &RunState, total: usize, loss: f64) {
        let elapsed = self.started.elapsed().as_secs_f64();
        let per = elapsed / (state.step - self.first_step).max(1) as f64;
        let left = (self.minutes * 60.0 - elapsed).max(0.0);
        eprintln!(
            "step {:>6}/{}  loss {:.5}  {:.2} s/step  elapsed {:>6.0} s  ETA {:>6.0} s",
            state.step,
            total,
            loss,
            per,
            state.elapsed_s,
            (per * (total - state.step) as f64).min(left)
        );
    }
}

/// The mean training loss since the last log line.
#[derive(Default)]
pub struct RunningLoss {
    sum: f64,
    steps: usize,
}

impl RunningLoss {
    pub fn add(&mut self, loss: f32) {
        self.sum += loss as f64;
        self.steps += 1;
    }

    pub fn mean(&self) -> f64 {
        self.sum / self.steps.max(1) as f64
    }
}

/// `xrmbt train synthesis`: configure, open the data, then train with validation, log lines
/// and checkpoints until the iterations or the minutes are spent.
pub fn synthesis(args: &[&str]) -> Result<()> {
    let out = run_dir(args, "train synthesis")?;
    let config = configure_synthesis(args, &out)?;
    let budget = Budget::from_args(args, 200)?;
    if config.batch == 0 {
        return Err("--batch must be at least 1".into());
    }
    let backend = TrainingBackend::from_flag(args)?;
    let device = backend.device()?;
    let data = SynthesisData::open(&config)?;
    let c = &config.model;
    eprintln!(
        "synthesis {}×{} W{} ({} parameters): {} train windows, {} val windows",
        c.blocks,
        c.latent,
        c.window,
        c.num_parameters(),
        data.starts.len(),
        data.val_starts.len()
    );

    let ckpt = Checkpoint::new(&out)?;
    let mut state = ckpt.state();
    let mut start = SynthesisNet::new(c, config.dropout, &initial_weights_device(config.seed));
    if let Some(dir) = &config.init {
        let path = dir.join("synthesis.safetensors");
        let weights = Weights::from_safetensors(&error::read(&path)?)
            .map_err(|e| Error::content(&path, e))?;
        start
            .import(&weights)
            .map_err(|e| Error::content(&path, e))?;
    }
    let fresh = backend.start(start, &device);
    let (mut model, mut optim) = ckpt.resume(&state, fresh, optimizer(config.weight_decay))?;
    let alphas = cosine_alphas_cumprod(c.diffusion_steps);
    let log_path = out.join("log.csv");
    let header = "step,train_loss,val_loss,elapsed_s,train_mpjre_deg,train_hand_cm,\
                  train_lower_cm,train_mpjpe_cm,val_mpjre_deg,val_hand_cm,val_lower_cm,val_mpjpe_cm";
    let mut log = open_log(&log_path, header, state.step == 0)?;
    let pace = Pace::start(&state, budget.minutes);
    let mut running = RunningLoss::default();
    while state.step < config.iterations {
        // Each step draws from its own stream, so a resumed run sees the batches it would have.
        let mut rng = step_rng(config.seed, state.step);
        let picks: Vec<usize> = (0..config.batch)
            .map(|_| data.sampler.draw(&mut rng))
            .collect();
        let batch = data.train.batch(&picks, c.window);
        let (x_t, sparse, target, emb) = diffusion_inputs(&batch, c, &alphas, &mut rng, &device);
        let pred = predict(&model, data.norm.as_ref(), x_t, sparse, emb);
        let loss = config.loss.of(pred, target, &batch);
        running.add(scalar(loss.clone()));
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(config.learning_rate_at(state.step), model, grads);

        let done = pace.step(&mut state, config.iterations);
        if state.step.is_multiple_of(10) || done {
            pace.print(&state, config.iterations, running.mean());
        }
        let (evaluate, checkpoint) = (
            budget.evaluate_at(state.step) || done,
            budget.checkpoint_at(state.step) || done,
        );
        // The runtime's weights, folded once for the probe and the export alike.
        let weights = (evaluate || checkpoint)
            .then(|| exported(&model, &data, c))
            .transpose()?;
        if let (true, Some(weights)) = (evaluate, &weights) {
            // Frozen: no dropout, as the probe and the runtime see it.
            let whole = model.clone().freeze();
            let val_loss = synthesis_validation_loss(&whole, &config, &data, &alphas, &device);
            let net = Synthesis::load(c, weights)
                .map_err(|e| format!("the trained network does not load: {e}"))?;
            let (train_fit, val_fit) = data.probe.measure(&net);
            let fit = |m: &SequenceMetrics| {
                format!(
                    "{:.2},{:.2},{:.2},{:.2}",
                    m.mpjre_deg, m.hand_pe_cm, m.lower_pe_cm, m.mpjpe_cm
                )
            };
            let line = format!(
                "{},{:.6},{:.6},{:.1},{},{}",
                state.step,
                running.mean(),
                val_loss,
                state.elapsed_s,
                fit(&train_fit),
                fit(&val_fit)
            );
            eprintln!(
                "  MPJRE °, hand / lower body / MPJPE cm: train {}, val {}",
                fit(&train_fit),
                fit(&val_fit)
            );
            writeln!(log, "{line}").map_err(|e| Error::io(&log_path, e))?;
            running = RunningLoss::default();
        }
        if let (true, Some(weights)) = (checkpoint, &weights) {
            ckpt.save(&model, &optim, &state)?;
            export_network(&out, "synthesis", weights, c)?;
            plot(&log_path, &out.join("curves.png"))?;
        }
        if done {
            break;
        }
    }
    eprintln!(
        "done: step {}, weights in {}",
        state.step,
        out.join("synthesis.safetensors").display()
    );
    Ok(())
}

/// The clean motion the network predicts, through the run's standardisation if it has one.
fn predict(
    model: &SynthesisNet,
    norm: Option<&Normalization>,
    x_t: Tensor<3>,
    sparse: Tensor<3>,
    emb: Tensor<2>,
) -> Tensor<3> {
    match norm {
        Some(n) => n.motion(model.forward(x_t, n.sparse(sparse), emb)),
        None => model.forward(x_t, sparse, emb),
    }
}

/// The weights the runtime loads: the standardisation folded in.
fn exported(model: &SynthesisNet, data: &SynthesisData, c: &SynthesisConfig) -> Result<Weights> {
    let weights = model.to_weights();
    match &data.norm {
        Some(n) => n
            .fold(weights, c.latent)
            .map_err(|e| format!("cannot fold the standardisation in: {e}").into()),
        None => Ok(weights),
    }
}

/// A training step's own random stream (so a resumed run draws the batches it would have).
pub fn step_rng(seed: u64, step: usize) -> Rng {
    Rng::new(seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The run's configuration: a resumed run's own `run.json` (only `--iters` may change it),
/// else one from the flags; written back to `run.json`.
fn configure_synthesis(args: &[&str], out: &Path) -> Result<RunConfig> {
    let config_path = out.join("run.json");
    let config = if config_path.is_file() && flag(args, "--preset").is_none() {
        let mut c: RunConfig = error::read_json(&config_path)?;
        c.iterations = number(args, "--iters", c.iterations)?;
        c
    } else {
        let init = flag(args, "--init").map(PathBuf::from);
        let model = match &init {
            Some(dir) => init_config(args, dir)?,
            None => config_from_flags(args)?,
        };
        model.validate()?;
        RunConfig {
            model,
            batch: number(args, "--batch", 64)?,
            iterations: number(args, "--iters", 2000)?,
            learning_rate: number(args, "--lr", 3e-4)?,
            seed: number(args, "--seed", 1)?,
            data: PathBuf::from(
                flag(args, "--data").ok_or("train synthesis needs --data DATASET_DIR")?,
            ),
            loss: SynthesisLoss::from_args(args)?,
            normalize: normalize_flag(args)?,
            cosine_lr: cosine_schedule(args)?,
            balance: number(args, "--balance", 0.0)?,
            weight_decay: number(args, "--weight-decay", 0.0)?,
            dropout: number(args, "--dropout", 0.0)?,
            init,
        }
    };
    WindowSampler::check_balance(config.balance)?;
    if !(config.weight_decay >= 0.0 && config.weight_decay.is_finite()) {
        return Err(format!("--weight-decay must be ≥ 0, got {}", config.weight_decay).into());
    }
    if !(0.0..1.0).contains(&config.dropout) {
        return Err(format!("--dropout must be in [0, 1), got {}", config.dropout).into());
    }
    let lr = config.learning_rate;
    if lr.is_nan() || lr <= 0.0 || lr.is_infinite() {
        return Err(format!("--lr must be a positive number, got {lr}").into());
    }
    error::write_json(&config_path, &config)?;
    Ok(config)
}

/// A new network's shape: `--preset` and the flags that change it.
fn config_from_flags(args: &[&str]) -> Result<SynthesisConfig> {
    let mut model = preset(flag(args, "--preset").unwrap_or("realtime"))?;
    model.latent = number(args, "--latent", model.latent)?;
    model.blocks = number(args, "--blocks", model.blocks)?;
    model.window = number(args, "--window", model.window)?;
    model.sampling_steps = number(args, "--sampling-steps", model.sampling_steps)?;
    model.reference_head_height = match flag(args, "--size-invariant").unwrap_or("off") {
        "on" => Some(standing_head_height(&Skeleton::default())),
        "off" => None,
        other => return Err(format!("--size-invariant: `{other}` is not on or off").into()),
    };
    Ok(model)
}

/// `--init DIR`'s network: DIR's own shape. Its standardisation is folded into its weights,
/// so the shape flags and `--normalize on` beside it are errors, not silently ignored.
fn init_config(args: &[&str], dir: &Path) -> Result<SynthesisConfig> {
    let shape_flags = [
        "--preset",
        "--latent",
        "--blocks",
        "--window",
        "--sampling-steps",
        "--size-invariant",
    ];
    if let Some(name) = shape_flags.iter().find(|f| flag(args, f).is_some()) {
        let dir = dir.display();
        return Err(
            format!("--init takes the shape of the synthesis in {dir}: leave {name} out").into(),
        );
    }
    if normalize_flag(args)? {
        return Err(
            "--init weights have their standardisation folded in: leave --normalize off".into(),
        );
    }
    error::read_json(&dir.join("synthesis.json"))
}

/// The dataset's splits and the windows a synthesis run draws from and validates on.
struct SynthesisData {
    train: Split,
    val: Split,
    starts: Vec<usize>,
    /// Draws the training windows by `--balance`.
    sampler: WindowSampler,
    /// Up to 256 validation windows spread over the split.
    val_starts: Vec<usize>,
    /// 256 windows of each split, measured in cm at every evaluation.
    probe: FitProbe,
    /// The standardisation trained with, when the run has one (from 512 training windows).
    norm: Option<Normalization>,
}

impl SynthesisData {
    fn open(config: &RunConfig) -> Result<Self> {
        let window = config.model.window;
        let mut train = Split::open(&config.data.join("train.bin"))?;
        let mut val = Split::open(&config.data.join("val.bin"))?;
        train.scale_positions_to(config.model.reference_head_height);
        val.scale_positions_to(config.model.reference_head_height);
        let starts = train.window_starts(window);
        let val_starts = spread(&val.window_starts(window), 256);
        if starts.is_empty() || val_starts.is_empty() {
            let data = config.data.display();
            return Err(format!("no windows of {window} frames in {data}").into());
        }
        let sampler = train.sampler(window, config.balance)?;
        let probe = FitProbe::new(&train, &spread(&starts, 256), &val, &val_starts, window);
        let norm = config.normalize.then(|| {
            let sample = train.batch(&spread(&starts, 512), window);
            Normalization::fit(&sample.sparse, &sample.motion, !config.model.diffusion)
        });
        Ok(Self {
            train,
            val,
            starts,
            sampler,
            val_starts,
            probe,
            norm,
        })
    }
}

/// At most `n` of `all`, evenly spread.
pub fn spread(all: &[usize], n: usize) -> Vec<usize> {
    let n = all.len().min(n);
    (0..n).map(|i| all[i * all.len() / n.max(1)]).collect()
}

/// The training loss on the validation windows, with a fixed noise stream.
fn synthesis_validation_loss(
    model: &SynthesisNet,
    config: &RunConfig,
    data: &SynthesisData,
    alphas: &[f64],
    device: &Device,
) -> f64 {
    let c = &config.model;
    let mut rng = Rng::new(12345);
    let mut total = 0.0f64;
    for chunk in data.val_starts.chunks(config.batch) {
        let batch = data.val.batch(chunk, c.window);
        let (x_t, sparse, target, emb) = diffusion_inputs(&batch, c, alphas, &mut rng, device);
        let pred = predict(model, data.norm.as_ref(), x_t, sparse, emb);
        let loss = config.loss.of(pred, target, &batch);
        total += scalar(loss) as f64 * chunk.len() as f64;
    }
    total / data.val_starts.len() as f64
}

/// The run's CSV log, opened for appending; a new run (`fresh`) gets the header first.
pub fn open_log(path: &Path, header: &str, fresh: bool) -> Result<std::fs::File> {
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    if fresh {
        writeln!(log, "{header}").map_err(|e| Error::io(path, e))?;
    }
    Ok(log)
}

/// `NAME.safetensors` + `NAME.json` (its config), what the runtime loads.
pub fn export_network(
    out: &Path,
    name: &str,
    weights: &Weights,
    config: &impl serde::Serialize,
) -> Result<()> {
    let path = out.join(format!("{name}.safetensors"));
    let bytes = weights
        .to_safetensors()
        .map_err(|e| Error::content(&path, e))?;
    error::write(&path, bytes)?;
    error::write_json(&out.join(format!("{name}.json")), config)
}

/// The run's curves from its CSV log: training and validation loss against step (log scale)
/// and, where the log has them, the fit probe's hand and lower-body errors on the training
/// and validation windows (cm), side by side on one PNG.
pub fn plot(log: &Path, png: &Path) -> Result<()> {
    let text = error::read_to_string(log)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .filter(|r: &Vec<f64>| r.len() == header.len())
        .collect();
    let series = |column: &str, name: &str, color: [u8; 3]| {
        header.iter().position(|h| *h == column).map(|i| Series {
            name: name.to_string(),
            color,
            points: rows.iter().map(|r| (r[0], r[i])).collect(),
        })
    };
    let (blue, red) = ([30, 90, 230], [230, 60, 30]);
    let (light_blue, light_red) = ([120, 170, 250], [250, 150, 120]);
    let losses: Vec<Series> = [
        series("train_loss", "training loss", blue),
        series("val_loss", "validation loss", red),
    ]
    .into_iter()
    .flatten()
    .collect();
    let left = line_chart(
        600,
        420,
        ["Loss", "Adam step", "loss (log scale)"],
        true,
        &losses,
    );
    let errors: Vec<Series> = [
        series("train_lower_cm", "train lower body", blue),
        series("val_lower_cm", "validation lower body", red),
        series("train_hand_cm", "train hands", light_blue),
        series("val_hand_cm", "validation hands", light_red),
        // The SPC + MPE trainer's log: all joints' position error (RMS per axis).
        series("train_pos_cm", "train joints", light_blue),
        series("val_pos_cm", "validation joints", light_red),
    ]
    .into_iter()
    .flatten()
    .collect();
    if errors.is_empty() {
        return left.save_png(png);
    }
    let right = line_chart(
        600,
        420,
        ["Position error", "Adam step", "error (cm)"],
        false,
        &errors,
    );
    let mut img = Image::new(1200, 420, [255, 255, 255]);
    img.blit(&left, 0, 0);
    img.blit(&right, 600, 0);
    img.save_png(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--backend wgpu` trains the synthesis as flex does: one seeded start, five Adam steps
    /// of the regression recipe's loss (rotations, positions, hands, velocities) on both.
    #[cfg(feature = "wgpu")]
    #[test]
    fn flex_and_wgpu_train_the_synthesis_alike() {
        let c = SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 8,
            diffusion: false,
            sampling_steps: 1,
            ..SynthesisConfig::paper()
        };
        let mut rng = Rng::new(3);
        let (b, w) = (4, c.window);
        let normal = |n: usize, s: f32, rng: &mut Rng| -> Vec<f32> {
            (0..n).map(|_| rng.normal() * s).collect()
        };
        let skeleton = xrmbt_core::skeleton::Skeleton::default();
        let offsets: Vec<f32> = (0..b)
            .flat_map(|_| skeleton.offsets.iter().flat_map(|o| o.to_array()))
            .collect();
        let batch = Batch {
            size: b,
            window: w,
            sparse: normal(b * w * FEATURE_DIM, 1.0, &mut rng),
            motion: normal(b * w * MOTION_DIM, 0.5, &mut rng),
            positions: normal(b * w * 66, 0.5, &mut rng),
            offsets,
            head: normal(b * w * 3, 0.1, &mut rng),
        };
        let loss_of = SynthesisLoss {
            pos: 10.0,
            hand: 10.0,
            velocity: 1.0,
        };
        let alphas = cosine_alphas_cumprod(c.diffusion_steps);
        let train_on = |device: Device| {
            let start = SynthesisNet::new(&c, 0.0, &initial_weights_device(1));
            let mut model = TrainingBackend::Wgpu.start(start, &device);
            let mut optim = AdamConfig::new().init();
            let mut losses = Vec::new();
            for step in 0..5 {
                let mut r = Rng::new(step);
                let (x_t, s, target, emb) = diffusion_inputs(&batch, &c, &alphas, &mut r, &device);
                let loss = loss_of.of(model.forward(x_t, s, emb), target, &batch);
                losses.push(scalar(loss.clone()));
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(1e-3, model, grads);
            }
            losses
        };
        let flex = train_on(Device::flex().autodiff());
        let wgpu = train_on(TrainingBackend::Wgpu.device().unwrap());
        eprintln!("synthesis losses: flex {flex:?}, wgpu {wgpu:?}");
        for (a, b) in flex.iter().zip(&wgpu) {
            assert!((a - b).abs() <= 1e-4 * a.abs(), "flex {a}, wgpu {b}");
        }
    }

    /// A tiny run on a learnable mapping: the loss must go down.
    #[test]
    fn tiny_training_run_reduces_the_loss() {
        let device = Device::flex().autodiff();
        let c = SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 8,
            diffusion_steps: 1000,
            sampling_steps: 1,
            diffusion: true,
            reference_head_height: None,
        };
        let mut rng = Rng::new(3);
        let (b, w) = (8, c.window);
        let sparse: Vec<f32> = (0..b * w * FEATURE_DIM).map(|_| rng.normal()).collect();
        // Target motion: a fixed linear function of the sparse input.
        let mix: Vec<f32> = (0..FEATURE_DIM * MOTION_DIM)
            .map(|_| rng.normal() * 0.1)
            .collect();
        let mut motion = vec![0.0f32; b * w * MOTION_DIM];
        for r in 0..b * w {
            for o in 0..MOTION_DIM {
                motion[r * MOTION_DIM + o] = (0..FEATURE_DIM)
                    .map(|i| sparse[r * FEATURE_DIM + i] * mix[i * MOTION_DIM + o])
                    .sum();
            }
        }
        let batch = Batch {
            size: b,
            window: w,
            sparse,
            motion,
            positions: vec![0.0; b * w * 66],
            offsets: vec![0.0; b * 66],
            head: vec![0.0; b * w * 3],
        };
        let alphas = cosine_alphas_cumprod(c.diffusion_steps);
        let mut model = SynthesisNet::new(&c, 0.0, &device);
        let mut optim = AdamConfig::new().init();
        let mut losses = Vec::new();
        for step in 0..200 {
            let mut r = Rng::new(step);
            let (x_t, s, target, emb) = diffusion_inputs(&batch, &c, &alphas, &mut r, &device);
            let loss = mse(model.forward(x_t, s, emb), target);
            losses.push(scalar(loss.clone()));
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(1e-3, model, grads);
        }
        let first: f32 = losses[..5].iter().sum::<f32>() / 5.0;
        let last: f32 = losses[losses.len() - 5..].iter().sum::<f32>() / 5.0;
        assert!(last < 0.5 * first, "loss went from {first} to {last}");
    }
}

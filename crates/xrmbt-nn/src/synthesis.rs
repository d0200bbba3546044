//! AGRoL's DiffMLP (Du et al., CVPR 2023) and its DDIM sampler: from a window of 3-point
//! features, 22 local 6D rotations per frame.

use crate::config::{SynthesisConfig, MOTION_DIM};
use crate::cpu;
use crate::layers::{Linear, MlpBlock};
use crate::weights::{Weights, WeightsError};
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::Rng;

/// The cosine noise schedule (Nichol & Dhariwal 2021): ᾱ for every step.
pub fn cosine_alphas_cumprod(steps: usize) -> Vec<f64> {
    let f = |t: f64| {
        ((t / steps as f64 + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
            .cos()
            .powi(2)
    };
    let mut out = Vec::with_capacity(steps);
    let mut acc = 1.0f64;
    for i in 0..steps {
        let beta = (1.0 - f(i as f64 + 1.0) / f(i as f64)).min(0.999);
        acc *= 1.0 - beta;
        out.push(acc);
    }
    out
}

/// The timesteps kept by AGRoL's `ddimK` respacing: every (T / K)-th step from 0.
pub fn respaced_steps(steps: usize, keep: usize) -> Vec<usize> {
    let stride = (steps / keep.max(1)).max(1);
    (0..steps).step_by(stride).take(keep).collect()
}

/// MDM's sinusoidal timestep encoding of width `dim`.
pub fn timestep_embedding(t: usize, dim: usize, out: &mut [f32]) {
    for i in 0..dim / 2 {
        let freq = (-(10000f64.ln()) * (2 * i) as f64 / dim as f64).exp();
        out[2 * i] = (t as f64 * freq).sin() as f32;
        out[2 * i + 1] = (t as f64 * freq).cos() as f32;
    }
}

/// AGRoL projects the noisy motion and the sparse features separately, concatenates them and
/// applies one linear layer. All three are linear, so at load they are folded into two:
/// `h = x_t · (I · C_motion) + sparse · (S · C_sparse) + b`, whose sparse half does not depend
/// on the diffusion step and runs once per sample (same maths, about a fifth fewer FLOPs).
#[derive(Clone)]
pub struct Synthesis {
    pub config: SynthesisConfig,
    /// Noisy motion → latent: the input layer folded with the concat layer's motion rows.
    pub(crate) motion_in: Linear,
    /// Sparse features → latent: the sparse layer folded with the concat layer's sparse rows
    /// (it carries the three biases).
    pub(crate) sparse_in: Linear,
    pub(crate) blocks: Vec<MlpBlock>,
    pub(crate) output: Linear,
    pub(crate) alphas_cumprod: Vec<f64>,
    pub(crate) steps: Vec<usize>,
    /// Per respaced step, every block's projected timestep embedding `[blocks × latent]`.
    pub(crate) step_embeddings: Vec<Vec<f32>>,
}

/// Reusable buffers for one window.
pub struct SynthesisScratch {
    h: Vec<f32>,
    sparse_h: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    embeddings: Vec<f32>,
    x: Vec<f32>,
    xt: Vec<f32>,
    x0: Vec<f32>,
}

/// `y = (x · A + a) · C + c` as one layer: `x · (A·C) + (a·C + c)`.
fn compose(first: &Linear, c: &[f32], c_bias: &[f32], out: usize) -> Linear {
    let mut w = vec![0.0; first.inp * out];
    cpu::linear(
        &first.w,
        first.inp,
        c,
        &vec![0.0; out],
        first.out,
        out,
        &mut w,
    );
    let mut b = vec![0.0; out];
    cpu::linear(&first.b, 1, c, c_bias, first.out, out, &mut b);
    Linear {
        w,
        b,
        inp: first.inp,
        out,
    }
}

impl Synthesis {
    pub fn parameter_shapes(c: &SynthesisConfig) -> Vec<(String, Vec<usize>)> {
        let d = c.latent;
        let mut s = Linear::shapes("input", MOTION_DIM, d);
        s.extend(Linear::shapes("sparse", FEATURE_DIM, d));
        s.extend(Linear::shapes("concat", 2 * d, d));
        for i in 0..c.blocks {
            s.extend(MlpBlock::shapes(&format!("blocks.{i}"), d, c.window, true));
        }
        s.extend(Linear::shapes("output", d, MOTION_DIM));
        s
    }

    /// The network of `config` from its weights: the input and concat layers folded into one
    /// motion and one sparse projection, and every block's step embedding computed ahead for
    /// the sampler's respaced steps. An error names a missing or misshapen tensor.
    pub fn load(config: &SynthesisConfig, w: &Weights) -> Result<Self, WeightsError> {
        config.validate().map_err(WeightsError::Format)?;
        let d = config.latent;
        let input = Linear::load(w, "input", MOTION_DIM, d)?;
        let sparse = Linear::load(w, "sparse", FEATURE_DIM, d)?;
        let concat = Linear::load(w, "concat", 2 * d, d)?;
        // The concat layer's rows: [sparse ‖ motion], as AGRoL concatenates them.
        let (c_sparse, c_motion) = concat.w.split_at(d * d);
        let blocks: Vec<MlpBlock> = (0..config.blocks)
            .map(|i| MlpBlock::load(w, &format!("blocks.{i}"), d, config.window, true))
            .collect::<Result<_, _>>()?;
        // The regression variant is one pass at t = 0.
        let steps = if config.diffusion {
            respaced_steps(config.diffusion_steps, config.sampling_steps)
        } else {
            vec![0]
        };
        let step_embeddings = steps
            .iter()
            .map(|&t| {
                let mut e = Vec::new();
                Self::block_embeddings(&blocks, t, d, &mut e);
                e
            })
            .collect();
        Ok(Self {
            motion_in: compose(&input, c_motion, &vec![0.0; d], d),
            sparse_in: compose(&sparse, c_sparse, &concat.b, d),
            blocks,
            output: Linear::load(w, "output", d, MOTION_DIM)?,
            alphas_cumprod: cosine_alphas_cumprod(config.diffusion_steps),
            steps,
            step_embeddings,
            config: config.clone(),
        })
    }

    /// Every block's projection of SiLU(embedding(t)), `[blocks × d]`.
    fn block_embeddings(blocks: &[MlpBlock], t: usize, d: usize, out: &mut Vec<f32>) {
        let mut emb = vec![0.0; d];
        timestep_embedding(t, d, &mut emb);
        cpu::silu_inplace(&mut emb);
        out.resize(blocks.len() * d, 0.0);
        for (block, e) in blocks.iter().zip(out.chunks_mut(d)) {
            block.embedding(&emb, e);
        }
    }

    /// Working memory for [`Synthesis::sample`], made once per session so a frame allocates
    /// nothing.
    pub fn scratch(&self) -> SynthesisScratch {
        let (w, d) = (self.config.window, self.config.latent);
        SynthesisScratch {
            h: vec![0.0; w * d],
            sparse_h: vec![0.0; w * d],
            a: vec![0.0; w * d],
            b: vec![0.0; w * d],
            embeddings: vec![0.0; self.config.blocks * d],
            x: vec![0.0; w * MOTION_DIM],
            xt: vec![0.0; w * MOTION_DIM],
            x0: vec![0.0; w * MOTION_DIM],
        }
    }

    /// One network evaluation: predicted clean motion `[W × 132]` from the noisy motion
    /// `x_t` `[W × 132]`, the sparse features `[W × 54]` and the timestep.
    pub fn denoise(
        &self,
        x_t: &[f32],
        sparse: &[f32],
        t: usize,
        s: &mut SynthesisScratch,
        out: &mut [f32],
    ) {
        self.sparse_in
            .forward(sparse, self.config.window, &mut s.sparse_h);
        let mut embeddings = std::mem::take(&mut s.embeddings);
        Self::block_embeddings(&self.blocks, t, self.config.latent, &mut embeddings);
        self.evaluate(x_t, &embeddings, s, out);
        s.embeddings = embeddings;
    }

    /// The network on `x_t` with `s.sparse_h` already projected and the blocks' embeddings.
    fn evaluate(&self, x_t: &[f32], embeddings: &[f32], s: &mut SynthesisScratch, out: &mut [f32]) {
        let (w, d) = (self.config.window, self.config.latent);
        self.motion_in.forward(x_t, w, &mut s.h);
        cpu::add_inplace(&mut s.h, &s.sparse_h);
        for (block, e) in self.blocks.iter().zip(embeddings.chunks(d)) {
            block.forward_embedded(&mut s.h, Some(e), &mut s.a, &mut s.b);
        }
        self.output.forward(&s.h, w, out);
    }

    /// Sample a window of motion for `sparse` `[W × 54]` into `out` `[W × 132]` from fresh
    /// Gaussian noise (training draws a new sample per batch this way).
    pub fn sample(&self, sparse: &[f32], rng: &mut Rng, s: &mut SynthesisScratch, out: &mut [f32]) {
        let mut noise = std::mem::take(&mut s.x);
        noise.iter_mut().for_each(|v| *v = rng.normal());
        self.sample_from(sparse, &noise, s, out);
        s.x = noise;
    }

    /// DDIM (η = 0) over the respaced steps from the initial noise `noise` `[W × 132]`, or one
    /// pass for the regression variant. With the same noise every frame, a streaming session
    /// gets a deterministic, smooth function of its input instead of a fresh random draw.
    pub fn sample_from(
        &self,
        sparse: &[f32],
        noise: &[f32],
        s: &mut SynthesisScratch,
        out: &mut [f32],
    ) {
        let mut x0 = std::mem::take(&mut s.x0);
        let mut x = std::mem::take(&mut s.xt);
        self.sparse_in
            .forward(sparse, self.config.window, &mut s.sparse_h);
        if !self.config.diffusion {
            x.fill(0.0);
            self.evaluate(&x, &self.step_embeddings[0], s, out);
        } else {
            x.copy_from_slice(noise);
            for i in (0..self.steps.len()).rev() {
                let t = self.steps[i];
                self.evaluate(&x, &self.step_embeddings[i], s, &mut x0);
                if i == 0 {
                    out.copy_from_slice(&x0);
                    break;
                }
                let (ab, ab_prev) = (
                    self.alphas_cumprod[t],
                    self.alphas_cumprod[self.steps[i - 1]],
                );
                let (sa, sb) = (ab.sqrt() as f32, (1.0 - ab).sqrt() as f32);
                let (pa, pb) = (ab_prev.sqrt() as f32, (1.0 - ab_prev).sqrt() as f32);
                for (xv, &x0v) in x.iter_mut().zip(&x0) {
                    let eps = (*xv - sa * x0v) / sb;
                    *xv = pa * x0v + pb * eps;
                }
            }
        }
        s.x0 = x0;
        s.xt = x;
    }

    /// Multiply-adds of one [`sample_from`] (for the FLOP tables): the sparse projection once,
    /// then per step the motion projection, the blocks and the output.
    /// In u64: the paper configuration's 4.4 G multiply-adds overflow a wasm32 `usize`.
    pub fn macs_per_sample(&self) -> u64 {
        let (w, d) = (self.config.window as u64, self.config.latent as u64);
        let (motion, feature) = (MOTION_DIM as u64, FEATURE_DIM as u64);
        let per_step =
            w * (motion * d + d * motion) + self.config.blocks as u64 * (w * w * d + w * d * d);
        w * feature * d + per_step * self.steps.len() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SynthesisConfig {
        SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 8,
            diffusion_steps: 1000,
            sampling_steps: 5,
            diffusion: true,
            reference_head_height: None,
        }
    }

    #[test]
    fn schedule_and_respacing_follow_agrol() {
        let ac = cosine_alphas_cumprod(1000);
        assert!(ac[0] > 0.9999 && ac[999] < 1e-3);
        assert!(ac.windows(2).all(|w| w[1] < w[0]));
        assert_eq!(respaced_steps(1000, 5), vec![0, 200, 400, 600, 800]);
        let mut e = vec![0.0; 4];
        timestep_embedding(0, 4, &mut e);
        assert_eq!(e, vec![0.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn shapes_sampling_and_determinism() {
        let c = small();
        let shapes = Synthesis::parameter_shapes(&c);
        let total: usize = shapes
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        assert_eq!(total, c.num_parameters());
        let w = Weights::random(&shapes, &mut Rng::new(1));
        let net = Synthesis::load(&c, &w).unwrap();
        let sparse: Vec<f32> = (0..c.window * FEATURE_DIM)
            .map(|i| (i as f32 * 0.01).sin())
            .collect();
        let mut s = net.scratch();
        let (mut a, mut b) = (
            vec![0.0; c.window * MOTION_DIM],
            vec![0.0; c.window * MOTION_DIM],
        );
        net.sample(&sparse, &mut Rng::new(3), &mut s, &mut a);
        net.sample(&sparse, &mut Rng::new(3), &mut s, &mut b);
        assert_eq!(a, b, "same seed, same sample");
        assert!(a.iter().all(|v| v.is_finite()));
        net.sample(&sparse, &mut Rng::new(4), &mut s, &mut b);
        assert_ne!(a, b, "diffusion noise changes the sample");
        // Missing or mis-shaped tensors are errors, not panics.
        let mut broken = w.clone();
        broken.tensors.remove("blocks.1.fc.weight");
        assert!(matches!(
            Synthesis::load(&c, &broken),
            Err(WeightsError::Missing(_))
        ));
        assert!(Synthesis::load(&SynthesisConfig { latent: 16, ..c }, &w).is_err());
    }
}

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

pub struct Synthesis {
    pub config: SynthesisConfig,
    input: Linear,
    sparse: Linear,
    concat: Linear,
    blocks: Vec<MlpBlock>,
    output: Linear,
    alphas_cumprod: Vec<f64>,
    steps: Vec<usize>,
}

/// Reusable buffers for one window.
pub struct SynthesisScratch {
    h: Vec<f32>,
    cat: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    e: Vec<f32>,
    emb: Vec<f32>,
    x: Vec<f32>,
    xt: Vec<f32>,
    x0: Vec<f32>,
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

    pub fn load(config: &SynthesisConfig, w: &Weights) -> Result<Self, WeightsError> {
        config.validate().map_err(WeightsError::Format)?;
        let d = config.latent;
        Ok(Self {
            input: Linear::load(w, "input", MOTION_DIM, d)?,
            sparse: Linear::load(w, "sparse", FEATURE_DIM, d)?,
            concat: Linear::load(w, "concat", 2 * d, d)?,
            blocks: (0..config.blocks)
                .map(|i| MlpBlock::load(w, &format!("blocks.{i}"), d, config.window, true))
                .collect::<Result<_, _>>()?,
            output: Linear::load(w, "output", d, MOTION_DIM)?,
            alphas_cumprod: cosine_alphas_cumprod(config.diffusion_steps),
            steps: respaced_steps(config.diffusion_steps, config.sampling_steps),
            config: config.clone(),
        })
    }

    pub fn scratch(&self) -> SynthesisScratch {
        let (w, d) = (self.config.window, self.config.latent);
        SynthesisScratch {
            h: vec![0.0; w * d],
            cat: vec![0.0; w * 2 * d],
            a: vec![0.0; w * d],
            b: vec![0.0; w * d],
            e: vec![0.0; d],
            emb: vec![0.0; d],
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
        let (w, d) = (self.config.window, self.config.latent);
        // [sparse ‖ motion] per frame, as AGRoL concatenates them.
        self.sparse.forward(sparse, w, &mut s.a);
        self.input.forward(x_t, w, &mut s.b);
        for f in 0..w {
            s.cat[f * 2 * d..f * 2 * d + d].copy_from_slice(&s.a[f * d..(f + 1) * d]);
            s.cat[f * 2 * d + d..(f + 1) * 2 * d].copy_from_slice(&s.b[f * d..(f + 1) * d]);
        }
        self.concat.forward(&s.cat, w, &mut s.h);
        timestep_embedding(t, d, &mut s.emb);
        cpu::silu_inplace(&mut s.emb);
        for block in &self.blocks {
            block.forward(&mut s.h, Some(&s.emb), &mut s.a, &mut s.b, &mut s.e);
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
        if !self.config.diffusion {
            x.fill(0.0);
            self.denoise(&x, sparse, 0, s, out);
        } else {
            x.copy_from_slice(noise);
            for i in (0..self.steps.len()).rev() {
                let t = self.steps[i];
                self.denoise(&x, sparse, t, s, &mut x0);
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

    /// Multiply-adds of one network evaluation (for the FLOP tables).
    pub fn macs_per_evaluation(&self) -> usize {
        let (w, d) = (self.config.window, self.config.latent);
        w * (MOTION_DIM * d + FEATURE_DIM * d + 2 * d * d + d * MOTION_DIM)
            + self.config.blocks * (d * d + w * w * d + w * d * d)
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

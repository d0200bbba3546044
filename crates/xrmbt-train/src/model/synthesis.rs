//! AGRoL's DiffMLP in burn (the inference twin is `xrmbt_nn::synthesis`).

use super::layers::{export_linear, import_linear, MlpBlock};
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::silu;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::synthesis::timestep_embedding;
use xrmbt_nn::{SynthesisConfig, Weights};

#[derive(Module, Debug)]
pub struct SynthesisNet {
    pub input: Linear,
    pub sparse: Linear,
    pub concat: Linear,
    pub blocks: Vec<MlpBlock>,
    pub output: Linear,
}

impl SynthesisNet {
    /// `dropout`: the blocks' residual dropout while training (`--dropout`; 0 in older runs).
    pub fn new(c: &SynthesisConfig, dropout: f64, device: &Device) -> Self {
        let d = c.latent;
        Self {
            input: LinearConfig::new(MOTION_DIM, d).init(device),
            sparse: LinearConfig::new(FEATURE_DIM, d).init(device),
            concat: LinearConfig::new(2 * d, d).init(device),
            blocks: (0..c.blocks)
                .map(|_| MlpBlock::new(d, c.window, true, dropout, device))
                .collect(),
            output: LinearConfig::new(d, MOTION_DIM).init(device),
        }
    }

    /// Sinusoidal embeddings `[B, D]` of the timesteps.
    pub fn embed_timesteps(t: &[usize], dim: usize, device: &Device) -> Tensor<2> {
        let mut v = vec![0.0f32; t.len() * dim];
        for (i, &ti) in t.iter().enumerate() {
            timestep_embedding(ti, dim, &mut v[i * dim..(i + 1) * dim]);
        }
        Tensor::from_data(TensorData::new(v, [t.len(), dim]), device)
    }

    /// Predicted clean motion `[B, W, 132]` from noisy motion `[B, W, 132]`, sparse features
    /// `[B, W, 54]` and timestep embeddings `[B, D]`.
    pub fn forward(&self, x_t: Tensor<3>, sparse: Tensor<3>, t_emb: Tensor<2>) -> Tensor<3> {
        let s = self.sparse.forward(sparse);
        let x = self.input.forward(x_t);
        let mut h = self.concat.forward(Tensor::cat(vec![s, x], 2));
        let e = silu(t_emb);
        for block in &self.blocks {
            h = block.forward(h, Some(e.clone()));
        }
        self.output.forward(h)
    }

    /// Take the exported weights `w` (as [`Self::to_weights`] writes them) of a network of
    /// this configuration.
    pub fn import(&mut self, w: &Weights) -> Result<(), xrmbt_nn::weights::WeightsError> {
        import_linear(&mut self.input, w, "input")?;
        import_linear(&mut self.sparse, w, "sparse")?;
        import_linear(&mut self.concat, w, "concat")?;
        for (i, b) in self.blocks.iter_mut().enumerate() {
            b.import(w, &format!("blocks.{i}"))?;
        }
        import_linear(&mut self.output, w, "output")
    }

    /// The weights in `xrmbt-nn`'s names and layouts.
    pub fn to_weights(&self) -> Weights {
        let mut w = Weights::default();
        export_linear(&mut w, "input", &self.input);
        export_linear(&mut w, "sparse", &self.sparse);
        export_linear(&mut w, "concat", &self.concat);
        for (i, b) in self.blocks.iter().enumerate() {
            b.export(&mut w, &format!("blocks.{i}"));
        }
        export_linear(&mut w, "output", &self.output);
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xrmbt_core::Rng;
    use xrmbt_nn::synthesis::Synthesis;

    /// Dropout acts only while training: two training passes differ, the frozen network's
    /// pass is the whole network's, which is what the export and the probe see.
    #[test]
    fn dropout_acts_while_training_and_not_once_frozen() {
        let device = Device::flex().autodiff();
        let c = SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 8,
            diffusion_steps: 1000,
            sampling_steps: 1,
            diffusion: false,
            reference_head_height: None,
        };
        let net = SynthesisNet::new(&c, 0.3, &device);
        let mut rng = Rng::new(2);
        let mut input = |dim: usize| {
            let v: Vec<f32> = (0..c.window * dim).map(|_| rng.normal()).collect();
            Tensor::<3>::from_data(TensorData::new(v, [1, c.window, dim]), &device)
        };
        let (x, sp) = (input(MOTION_DIM), input(FEATURE_DIM));
        let emb = SynthesisNet::embed_timesteps(&[0], c.latent, &device);
        let pass = |n: &SynthesisNet| {
            super::super::layers::values(n.forward(x.clone(), sp.clone(), emb.clone()))
        };
        let max_diff = |a: &[f32], b: &[f32]| {
            a.iter()
                .zip(b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f32::max)
        };
        assert!(
            max_diff(&pass(&net), &pass(&net)) > 1e-3,
            "dropout changed nothing"
        );
        let frozen = net.clone().freeze();
        let whole = Synthesis::load(&c, &net.to_weights()).unwrap();
        let mut out = vec![0.0; c.window * MOTION_DIM];
        let x_cpu = super::super::layers::values(x.clone());
        let sp_cpu = super::super::layers::values(sp.clone());
        whole.denoise(&x_cpu, &sp_cpu, 0, &mut whole.scratch(), &mut out);
        assert!(max_diff(&pass(&frozen), &out) < 1e-4);
    }

    #[test]
    fn imported_weights_are_the_exported_ones() {
        let device = Device::flex();
        let c = SynthesisConfig {
            latent: 16,
            blocks: 2,
            window: 4,
            ..SynthesisConfig::regression()
        };
        let shipped = SynthesisNet::new(&c, 0.0, &device).to_weights();
        let mut fresh = SynthesisNet::new(&c, 0.0, &device);
        assert_ne!(
            fresh.to_weights().to_safetensors().unwrap(),
            shipped.to_safetensors().unwrap()
        );
        fresh.import(&shipped).unwrap();
        assert_eq!(
            fresh.to_weights().to_safetensors().unwrap(),
            shipped.to_safetensors().unwrap()
        );
        // Another configuration's weights are an error, not a silent partial load.
        let mut deeper = SynthesisNet::new(&SynthesisConfig { blocks: 3, ..c }, 0.0, &device);
        assert!(deeper.import(&shipped).is_err());
    }

    /// The CPU inference code reproduces burn's forward pass on the exported weights.
    #[test]
    fn cpu_inference_matches_the_training_forward() {
        let device = Device::flex();
        let c = SynthesisConfig {
            latent: 64,
            blocks: 3,
            window: 12,
            diffusion_steps: 1000,
            sampling_steps: 5,
            diffusion: true,
            reference_head_height: None,
        };
        let net = SynthesisNet::new(&c, 0.0, &device);
        let w = net.to_weights();
        assert_eq!(w.tensors.len(), Synthesis::parameter_shapes(&c).len());
        let cpu = Synthesis::load(&c, &w).unwrap();
        let mut rng = Rng::new(1);
        let x: Vec<f32> = (0..c.window * MOTION_DIM).map(|_| rng.normal()).collect();
        let sp: Vec<f32> = (0..c.window * FEATURE_DIM).map(|_| rng.normal()).collect();
        let t = 417;
        let burn_out = net.forward(
            Tensor::from_data(
                TensorData::new(x.clone(), [1, c.window, MOTION_DIM]),
                &device,
            ),
            Tensor::from_data(
                TensorData::new(sp.clone(), [1, c.window, FEATURE_DIM]),
                &device,
            ),
            SynthesisNet::embed_timesteps(&[t], c.latent, &device),
        );
        let burn_out = super::super::layers::values(burn_out);
        let mut out = vec![0.0; c.window * MOTION_DIM];
        cpu.denoise(&x, &sp, t, &mut cpu.scratch(), &mut out);
        let max = burn_out
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(max < 1e-4, "max difference {max}");
    }
}

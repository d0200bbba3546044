//! Per-feature standardisation of the synthesis's input (and, for the regression variant, of
//! its output), trained with and folded into the first and last linear layers at export, so
//! the runtime's network and its weight layout do not change.
//!
//! Why: the 3-point features mix scales. Head height is about 1.6 m, a frame's position step
//! about 1 cm, and a frame's rotation step is a 6D vector within a few hundredths of the
//! identity's. Unscaled, the velocities are nearly invisible to the first layer.

use burn::prelude::*;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::{Weights, WeightsError};

/// The smallest standard deviation divided by: a feature that hardly varies in training (a
/// 6D component of the rotation step, for one) is scaled by at most 100, so sensor noise on
/// it cannot swamp the rest.
pub const MIN_STD: f32 = 0.01;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    pub sparse_mean: Vec<f32>,
    pub sparse_std: Vec<f32>,
    /// Empty when the output is not standardised (diffusion: its noise is defined on the raw
    /// motion, and the sampler works there).
    pub motion_mean: Vec<f32>,
    pub motion_std: Vec<f32>,
}

/// Mean and standard deviation (floored at [`MIN_STD`]) of each column of `rows` `[N × dim]`.
fn column_stats(rows: &[f32], dim: usize) -> (Vec<f32>, Vec<f32>) {
    let n = (rows.len() / dim).max(1) as f64;
    let mut mean = vec![0.0f64; dim];
    for row in rows.chunks_exact(dim) {
        row.iter().zip(&mut mean).for_each(|(v, m)| *m += *v as f64);
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0f64; dim];
    for row in rows.chunks_exact(dim) {
        for ((v, m), s) in row.iter().zip(&mean).zip(&mut var) {
            *s += (*v as f64 - m).powi(2);
        }
    }
    let std = var
        .iter()
        .map(|s| ((s / n).sqrt() as f32).max(MIN_STD))
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), std)
}

impl Normalization {
    /// The statistics of the training windows' features `[N × 54]` and motion `[N × 132]`;
    /// the output is standardised only when `motion_too`.
    pub fn fit(sparse: &[f32], motion: &[f32], motion_too: bool) -> Self {
        let (sparse_mean, sparse_std) = column_stats(sparse, FEATURE_DIM);
        let (motion_mean, motion_std) = if motion_too {
            column_stats(motion, MOTION_DIM)
        } else {
            (Vec::new(), Vec::new())
        };
        Self {
            sparse_mean,
            sparse_std,
            motion_mean,
            motion_std,
        }
    }

    fn row<const D: usize>(v: &[f32], device: &Device) -> Tensor<D> {
        let mut shape = [1; D];
        shape[D - 1] = v.len();
        Tensor::from_data(TensorData::new(v.to_vec(), shape), device)
    }

    /// Standardised features `[B, W, 54]`.
    pub fn sparse(&self, sparse: Tensor<3>) -> Tensor<3> {
        let device = sparse.device();
        (sparse - Self::row(&self.sparse_mean, &device)) / Self::row(&self.sparse_std, &device)
    }

    /// The network's output `[B, W, 132]` back in motion units.
    pub fn motion(&self, out: Tensor<3>) -> Tensor<3> {
        if self.motion_mean.is_empty() {
            return out;
        }
        let device = out.device();
        out * Self::row(&self.motion_std, &device) + Self::row(&self.motion_mean, &device)
    }

    /// `weights` (trained on standardised data) with the standardisation folded into the
    /// `sparse` and `output` layers: `((x − μ)/σ)·W + b = x·(W/σ) + (b − (μ/σ)·W)` and
    /// `(h·W + b)·σ + μ = h·(W·σ) + (b·σ + μ)`.
    pub fn fold(&self, mut weights: Weights, latent: usize) -> Result<Weights, WeightsError> {
        let mut w = weights.get("sparse.weight", &[FEATURE_DIM, latent])?;
        let mut b = weights.get("sparse.bias", &[latent])?;
        for i in 0..FEATURE_DIM {
            let (m, s) = (self.sparse_mean[i], self.sparse_std[i]);
            for o in 0..latent {
                w[i * latent + o] /= s;
                b[o] -= m * w[i * latent + o];
            }
        }
        weights.insert("sparse.weight", vec![FEATURE_DIM, latent], w);
        weights.insert("sparse.bias", vec![latent], b);
        if !self.motion_mean.is_empty() {
            let mut w = weights.get("output.weight", &[latent, MOTION_DIM])?;
            let mut b = weights.get("output.bias", &[MOTION_DIM])?;
            for o in 0..MOTION_DIM {
                let (m, s) = (self.motion_mean[o], self.motion_std[o]);
                (0..latent).for_each(|i| w[i * MOTION_DIM + o] *= s);
                b[o] = b[o] * s + m;
            }
            weights.insert("output.weight", vec![latent, MOTION_DIM], w);
            weights.insert("output.bias", vec![MOTION_DIM], b);
        }
        Ok(weights)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layers::values;
    use crate::model::synthesis::SynthesisNet;
    use xrmbt_core::Rng;
    use xrmbt_nn::synthesis::Synthesis;
    use xrmbt_nn::SynthesisConfig;

    /// The runtime's network on the folded weights computes what training computed: the
    /// network on standardised input, its output mapped back to motion units.
    #[test]
    fn folded_weights_reproduce_the_standardised_network() {
        let device = Device::flex();
        let c = SynthesisConfig {
            latent: 32,
            blocks: 2,
            window: 6,
            ..SynthesisConfig::regression()
        };
        let net = SynthesisNet::new(&c, &device);
        let mut rng = Rng::new(4);
        let mut draw = |n: usize, scale: f32| -> Vec<f32> {
            (0..n).map(|_| rng.normal() * scale + 0.3).collect()
        };
        let sparse = draw(50 * FEATURE_DIM, 0.2);
        let motion = draw(50 * MOTION_DIM, 0.5);
        let norm = Normalization::fit(&sparse, &motion, true);
        assert!(norm.sparse_std.iter().all(|&s| s >= MIN_STD));
        let window = &sparse[..c.window * FEATURE_DIM];
        let x = Tensor::<3>::from_data(
            TensorData::new(window.to_vec(), [1, c.window, FEATURE_DIM]),
            &device,
        );
        let zeros = Tensor::<3>::zeros([1, c.window, MOTION_DIM], &device);
        let emb = SynthesisNet::embed_timesteps(&[0], c.latent, &device);
        let trained = values(norm.motion(net.forward(zeros, norm.sparse(x), emb)));
        let cpu = Synthesis::load(&c, &norm.fold(net.to_weights(), c.latent).unwrap()).unwrap();
        let mut out = vec![0.0; c.window * MOTION_DIM];
        let noise = vec![0.0; c.window * MOTION_DIM];
        cpu.sample_from(window, &noise, &mut cpu.scratch(), &mut out);
        let max = trained
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(max < 1e-4, "max difference {max}");
        // Unfolded, the same weights compute something else: the fold is not a no-op.
        let plain = Synthesis::load(&c, &net.to_weights()).unwrap();
        plain.sample_from(window, &noise, &mut plain.scratch(), &mut out);
        let moved = trained.iter().zip(&out).any(|(a, b)| (a - b).abs() > 1e-2);
        assert!(moved);
    }
}

//! Per-feature standardisation of a network's input (and, for the regression synthesis, of its
//! output), trained with and folded into the first and last linear layers at export, so the
//! runtime's networks and their weight layout do not change.
//!
//! Why: the 3-point features mix scales. Head height is about 1.6 m, a frame's position step
//! about 1 cm, and a frame's rotation step is a 6D vector within a few hundredths of the
//! identity's. Unscaled, the velocities are nearly invisible to the first layer. The MPE's
//! input (those features, the IK legs, the synthesis pose) and SPC's 3-point input have the
//! same spread of scales.

use burn::prelude::*;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::{MpeConfig, SpcConfig, Weights, WeightsError};

/// The smallest standard deviation divided by: a feature that hardly varies in training (a
/// 6D component of the rotation step, for one) is scaled by at most 100, so sensor noise on
/// it cannot swamp the rest.
pub const MIN_STD: f32 = 0.01;

/// `(x − mean) / std` per column.
#[derive(Clone, Debug, PartialEq)]
pub struct Standardization {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Standardization {
    /// The mean and standard deviation (floored at [`MIN_STD`]) of each column of `rows`
    /// `[N × dim]`.
    pub fn fit(rows: &[f32], dim: usize) -> Self {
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
        Self {
            mean: mean.iter().map(|&m| m as f32).collect(),
            std: var
                .iter()
                .map(|s| ((s / n).sqrt() as f32).max(MIN_STD))
                .collect(),
        }
    }

    /// `dim` columns left as they are (a learned feature, a 0/1 flag).
    pub fn identity(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }

    /// These columns followed by `next`'s, for an input that concatenates both.
    pub fn then(mut self, next: Self) -> Self {
        self.mean.extend(next.mean);
        self.std.extend(next.std);
        self
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    fn row<const D: usize>(v: &[f32], device: &Device) -> Tensor<D> {
        let mut shape = [1; D];
        shape[D - 1] = v.len();
        Tensor::from_data(TensorData::new(v.to_vec(), shape), device)
    }

    /// `x` `[…, dim]` standardised.
    pub fn apply<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let device = x.device();
        (x - Self::row(&self.mean, &device)) / Self::row(&self.std, &device)
    }

    /// Standardised `x` `[…, dim]` back in its units.
    pub fn restore<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let device = x.device();
        x * Self::row(&self.std, &device) + Self::row(&self.mean, &device)
    }

    /// Fold into layer `name` (`[inputs, outputs]`) whose inputs `from..from + dim` were
    /// standardised in training: `((x − μ)/σ)·W + b = x·(W/σ) + (b − (μ/σ)·W)`.
    pub fn fold_into_input(
        &self,
        weights: &mut Weights,
        name: &str,
        [inputs, outputs]: [usize; 2],
        from: usize,
    ) -> Result<(), WeightsError> {
        let w_name = format!("{name}.weight");
        let b_name = format!("{name}.bias");
        let mut w = weights.get(&w_name, &[inputs, outputs])?;
        let mut b = weights.get(&b_name, &[outputs])?;
        for (k, (m, s)) in self.mean.iter().zip(&self.std).enumerate() {
            let row = &mut w[(from + k) * outputs..(from + k + 1) * outputs];
            for (wo, bo) in row.iter_mut().zip(&mut b) {
                *wo /= s;
                *bo -= m * *wo;
            }
        }
        weights.insert(&w_name, vec![inputs, outputs], w);
        weights.insert(&b_name, vec![outputs], b);
        Ok(())
    }

    /// Fold into layer `name` (`[inputs, dim]`) whose output was standardised in training:
    /// `(h·W + b)·σ + μ = h·(W·σ) + (b·σ + μ)`.
    pub fn fold_into_output(
        &self,
        weights: &mut Weights,
        name: &str,
        inputs: usize,
    ) -> Result<(), WeightsError> {
        let (w_name, b_name) = (format!("{name}.weight"), format!("{name}.bias"));
        let d = self.dim();
        let mut w = weights.get(&w_name, &[inputs, d])?;
        let mut b = weights.get(&b_name, &[d])?;
        for row in w.chunks_exact_mut(d) {
            row.iter_mut().zip(&self.std).for_each(|(v, s)| *v *= s);
        }
        for ((v, s), m) in b.iter_mut().zip(&self.std).zip(&self.mean) {
            *v = *v * s + m;
        }
        weights.insert(&w_name, vec![inputs, d], w);
        weights.insert(&b_name, vec![d], b);
        Ok(())
    }
}

/// The synthesis's standardisation.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalization {
    pub sparse: Standardization,
    /// None when the output is not standardised (diffusion: its noise is defined on the raw
    /// motion, and the sampler works there).
    pub motion: Option<Standardization>,
}

impl Normalization {
    /// The statistics of the training windows' features `[N × 54]` and motion `[N × 132]`;
    /// the output is standardised only when `motion_too`.
    pub fn fit(sparse: &[f32], motion: &[f32], motion_too: bool) -> Self {
        Self {
            sparse: Standardization::fit(sparse, FEATURE_DIM),
            motion: motion_too.then(|| Standardization::fit(motion, MOTION_DIM)),
        }
    }

    /// Standardised features `[B, W, 54]`.
    pub fn sparse(&self, sparse: Tensor<3>) -> Tensor<3> {
        self.sparse.apply(sparse)
    }

    /// The network's output `[B, W, 132]` back in motion units.
    pub fn motion(&self, out: Tensor<3>) -> Tensor<3> {
        match &self.motion {
            Some(m) => m.restore(out),
            None => out,
        }
    }

    /// `weights` (trained on standardised data) with the standardisation folded into the
    /// `sparse` and `output` layers.
    pub fn fold(&self, mut weights: Weights, latent: usize) -> Result<Weights, WeightsError> {
        self.sparse
            .fold_into_input(&mut weights, "sparse", [FEATURE_DIM, latent], 0)?;
        if let Some(m) = &self.motion {
            m.fold_into_output(&mut weights, "output", latent)?;
        }
        Ok(weights)
    }
}

/// The SPC + MPE run's standardisation: SPC's 3-point input, and the MPE's measured part
/// (3-point features, IK legs) and synthesis pose. The MPE's SPC feature is learned, its label
/// centroids are gated metres and its depth flag is 0 or 1: they stay as they are.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthNormalization {
    pub three_point: Standardization,
    pub mpe_input: Standardization,
}

impl DepthNormalization {
    /// From training windows' per-frame features `[N × 54]`, MPE measured parts
    /// `[N × measured_dim]` and synthesis poses `[N × 132]`.
    pub fn fit(
        frame_features: &[f32],
        measured: &[f32],
        synthesis: &[f32],
        mpe: &MpeConfig,
    ) -> Self {
        Self {
            three_point: Standardization::fit(frame_features, FEATURE_DIM),
            mpe_input: Standardization::fit(measured, mpe.measured_dim())
                .then(Standardization::fit(synthesis, MOTION_DIM))
                .then(Standardization::identity(mpe.depth_dim() + 1)),
        }
    }

    /// SPC's `weights` with the 3-point standardisation folded into the decoder's first layer,
    /// whose inputs are the point's local feature, the recent global mean, then the 3-point
    /// features (a valid config has a decoder).
    pub fn fold_spc(&self, mut weights: Weights, c: &SpcConfig) -> Result<Weights, WeightsError> {
        let from = c.local_dim() + c.global_dim();
        let shape = [from + FEATURE_DIM, c.decoder[0]];
        self.three_point
            .fold_into_input(&mut weights, "decoder.0", shape, from)?;
        Ok(weights)
    }

    /// The MPE's `weights` with its input standardisation folded into the `input` layer.
    pub fn fold_mpe(&self, mut weights: Weights, c: &MpeConfig) -> Result<Weights, WeightsError> {
        self.mpe_input
            .fold_into_input(&mut weights, "input", [c.input_dim(), c.latent], 0)?;
        Ok(weights)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layers::values;
    use crate::model::mpe::MpeNet;
    use crate::model::spc::{small_config, SpcNet};
    use crate::model::synthesis::SynthesisNet;
    use burn::nn::LinearConfig;
    use xrmbt_core::Rng;
    use xrmbt_nn::config::NUM_CLASSES;
    use xrmbt_nn::mpe::Mpe;
    use xrmbt_nn::spc::Spc;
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
        let net = SynthesisNet::new(&c, 0.0, &device);
        let mut rng = Rng::new(4);
        let mut draw = |n: usize, scale: f32| -> Vec<f32> {
            (0..n).map(|_| rng.normal() * scale + 0.3).collect()
        };
        let sparse = draw(50 * FEATURE_DIM, 0.2);
        let motion = draw(50 * MOTION_DIM, 0.5);
        let norm = Normalization::fit(&sparse, &motion, true);
        assert!(norm.sparse.std.iter().all(|&s| s >= MIN_STD));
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

    /// The runtime's SPC and MPE on folded weights compute what training computed on the
    /// standardised inputs.
    #[test]
    fn folded_depth_weights_reproduce_the_standardised_networks() {
        let device = Device::flex();
        let spc_c = small_config();
        let mpe_c = MpeConfig {
            latent: 32,
            blocks: 2,
            window: 5,
            feature: 8,
            ik_legs: true,
            label_centroids: true,
        };
        let spc = SpcNet::new(&spc_c, &device);
        let mut mpe = MpeNet::new(&mpe_c, &device);
        // The output starts at zero; random weights make the residual depend on the input.
        mpe.output = LinearConfig::new(mpe_c.latent, MOTION_DIM).init(&device);
        let mut rng = Rng::new(8);
        let mut draw = |n: usize, scale: f32| -> Vec<f32> {
            (0..n).map(|_| rng.normal() * scale + 0.3).collect()
        };
        let rows = 40;
        let norm = DepthNormalization::fit(
            &draw(rows * FEATURE_DIM, 0.3),
            &draw(rows * mpe_c.measured_dim(), 0.2),
            &draw(rows * MOTION_DIM, 0.5),
            &mpe_c,
        );
        assert_eq!(norm.mpe_input.dim(), mpe_c.input_dim());
        let max_diff = |a: &[f32], b: &[f32]| {
            a.iter()
                .zip(b)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max)
        };

        let w = mpe_c.window;
        let input = draw(w * mpe_c.input_dim(), 1.0);
        let y = draw(w * MOTION_DIM, 0.5);
        let tensor = |v: &[f32], d: usize| {
            Tensor::<3>::from_data(TensorData::new(v.to_vec(), [1, v.len() / d, d]), &device)
        };
        let trained = values(mpe.forward(
            norm.mpe_input.apply(tensor(&input, mpe_c.input_dim())),
            tensor(&y, MOTION_DIM),
        ));
        let cpu = Mpe::load(&mpe_c, &norm.fold_mpe(mpe.to_weights(), &mpe_c).unwrap()).unwrap();
        let mut z = vec![0.0; w * MOTION_DIM];
        cpu.forward(&input, &y, &mut cpu.scratch(), &mut z);
        assert!(max_diff(&trained, &z) < 1e-4, "MPE");
        let plain = Mpe::load(&mpe_c, &mpe.to_weights()).unwrap();
        plain.forward(&input, &y, &mut plain.scratch(), &mut z);
        assert!(max_diff(&trained, &z) > 1e-2, "the MPE fold is a no-op");

        let p = spc_c.points;
        let points = draw(p * 3, 1.0);
        let three_point = draw(FEATURE_DIM, 1.0);
        let out = spc.forward(
            &spc_c,
            Tensor::from_data(TensorData::new(points.clone(), [1, 1, p, 3]), &device),
            norm.three_point.apply(tensor(&three_point, FEATURE_DIM)),
        );
        let trained = values(out.logits);
        let folded = norm.fold_spc(spc.to_weights(), &spc_c).unwrap();
        let cpu = Spc::load(&spc_c, &folded).unwrap();
        let mut s = cpu.scratch();
        let global = cpu.encode(&points, &mut s).to_vec();
        let mut logits = vec![0.0; p * NUM_CLASSES];
        cpu.decode(&global, &three_point, &mut s, &mut logits);
        assert!(max_diff(&trained, &logits) < 1e-4, "SPC");
    }
}

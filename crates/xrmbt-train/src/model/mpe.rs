//! MPE in burn (inference twin: `xrmbt_nn::mpe`): z = y + M(x, y, f).

use super::layers::{export_linear, import_linear, MlpBlock};
use burn::module::Module;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::{MpeConfig, Weights};

#[derive(Module, Debug)]
pub struct MpeNet {
    pub input: Linear,
    pub blocks: Vec<MlpBlock>,
    pub output: Linear,
}

impl MpeNet {
    pub fn new(c: &MpeConfig, device: &Device) -> Self {
        Self {
            input: LinearConfig::new(c.input_dim(), c.latent).init(device),
            blocks: (0..c.blocks)
                .map(|_| MlpBlock::new(c.latent, c.window, false, 0.0, device))
                .collect(),
            // Zero output: the residual starts as the identity, so an untrained MPE returns the
            // synthesis pose instead of adding noise to it.
            output: LinearConfig::new(c.latent, MOTION_DIM)
                .with_initializer(Initializer::Zeros)
                .init(device),
        }
    }

    /// `input` `[B, W, input_dim]` (x ‖ y ‖ f ‖ depth flag), `y` `[B, W, 132]` → z.
    pub fn forward(&self, input: Tensor<3>, y: Tensor<3>) -> Tensor<3> {
        let mut h = self.input.forward(input);
        for block in &self.blocks {
            h = block.forward(h, None);
        }
        y + self.output.forward(h)
    }

    /// Take the exported weights `w` (as [`Self::to_weights`] writes them) of a network of
    /// this configuration.
    pub fn import(&mut self, w: &Weights) -> Result<(), xrmbt_nn::weights::WeightsError> {
        import_linear(&mut self.input, w, "input")?;
        for (i, b) in self.blocks.iter_mut().enumerate() {
            b.import(w, &format!("blocks.{i}"))?;
        }
        import_linear(&mut self.output, w, "output")
    }

    pub fn to_weights(&self) -> Weights {
        let mut w = Weights::default();
        export_linear(&mut w, "input", &self.input);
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
    use crate::model::layers::values;
    use xrmbt_core::Rng;
    use xrmbt_nn::mpe::Mpe;

    #[test]
    fn cpu_inference_matches_the_training_forward() {
        let device = Device::flex();
        let c = MpeConfig {
            latent: 32,
            blocks: 2,
            window: 6,
            feature: 8,
            ik_legs: true,
            label_centroids: true,
        };
        let mut net = MpeNet::new(&c, &device);
        // The output starts at zero; give it random weights so the parity covers it.
        net.output = LinearConfig::new(c.latent, MOTION_DIM).init(&device);
        let cpu = Mpe::load(&c, &net.to_weights()).unwrap();
        let mut rng = Rng::new(5);
        let input: Vec<f32> = (0..c.window * c.input_dim())
            .map(|_| rng.normal())
            .collect();
        let y: Vec<f32> = (0..c.window * MOTION_DIM).map(|_| rng.normal()).collect();
        let z = values(net.forward(
            Tensor::from_data(
                TensorData::new(input.clone(), [1, c.window, c.input_dim()]),
                &device,
            ),
            Tensor::from_data(
                TensorData::new(y.clone(), [1, c.window, MOTION_DIM]),
                &device,
            ),
        ));
        let mut out = vec![0.0; y.len()];
        cpu.forward(&input, &y, &mut cpu.scratch(), &mut out);
        let max = z
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(max < 1e-4, "max difference {max}");
    }

    #[test]
    fn imported_weights_are_the_exported_ones() {
        let device = Device::flex();
        let c = MpeConfig {
            latent: 16,
            blocks: 2,
            window: 4,
            feature: 8,
            ik_legs: false,
            label_centroids: false,
        };
        let mut trained = MpeNet::new(&c, &device);
        trained.output = LinearConfig::new(c.latent, MOTION_DIM).init(&device);
        let shipped = trained.to_weights();
        let mut fresh = MpeNet::new(&c, &device);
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
        let mut wider = MpeNet::new(&MpeConfig { latent: 32, ..c }, &device);
        assert!(wider.import(&shipped).is_err());
    }
}

//! Multi-modal pose estimation: z = y + M(x, y, f) over the window, with the block structure of
//! AGRoL's MLP (time mixing lets it smooth; a per-frame MLP jitters more, as the paper notes).

use crate::config::{MpeConfig, MOTION_DIM};
use crate::cpu;
use crate::layers::{Linear, MlpBlock};
use crate::weights::{Weights, WeightsError};

#[derive(Clone)]
pub struct Mpe {
    pub config: MpeConfig,
    pub(crate) input: Linear,
    pub(crate) blocks: Vec<MlpBlock>,
    pub(crate) output: Linear,
}

pub struct MpeScratch {
    h: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    e: Vec<f32>,
}

impl Mpe {
    pub fn parameter_shapes(c: &MpeConfig) -> Vec<(String, Vec<usize>)> {
        let mut s = Linear::shapes("input", c.input_dim(), c.latent);
        for i in 0..c.blocks {
            s.extend(MlpBlock::shapes(
                &format!("blocks.{i}"),
                c.latent,
                c.window,
                false,
            ));
        }
        s.extend(Linear::shapes("output", c.latent, MOTION_DIM));
        s
    }

    pub fn load(config: &MpeConfig, w: &Weights) -> Result<Self, WeightsError> {
        config.validate().map_err(WeightsError::Format)?;
        Ok(Self {
            input: Linear::load(w, "input", config.input_dim(), config.latent)?,
            blocks: (0..config.blocks)
                .map(|i| {
                    MlpBlock::load(
                        w,
                        &format!("blocks.{i}"),
                        config.latent,
                        config.window,
                        false,
                    )
                })
                .collect::<Result<_, _>>()?,
            output: Linear::load(w, "output", config.latent, MOTION_DIM)?,
            config: config.clone(),
        })
    }

    pub fn scratch(&self) -> MpeScratch {
        let n = self.config.window * self.config.latent;
        MpeScratch {
            h: vec![0.0; n],
            a: vec![0.0; n],
            b: vec![0.0; n],
            e: vec![0.0; self.config.latent],
        }
    }

    /// `input` `[W × input_dim]` (x [‖ IK legs] ‖ y ‖ f ‖ depth flag per frame), `y` `[W × 132]`;
    /// writes z `[W × 132]`.
    pub fn forward(&self, input: &[f32], y: &[f32], s: &mut MpeScratch, z: &mut [f32]) {
        let w = self.config.window;
        self.input.forward(input, w, &mut s.h);
        for block in &self.blocks {
            block.forward(&mut s.h, None, &mut s.a, &mut s.b, &mut s.e);
        }
        self.output.forward(&s.h, w, z);
        cpu::add_inplace(z, &y[..w * MOTION_DIM]);
    }

    /// [`forward`] for the newest frame only (what the streaming pipeline uses): z `[132]` of
    /// the window's last frame. Same maths; the last block and the output run on one row.
    pub fn forward_last(&self, input: &[f32], y: &[f32], s: &mut MpeScratch, z: &mut [f32]) {
        let (w, d) = (self.config.window, self.config.latent);
        self.input.forward(input, w, &mut s.h);
        let (last, rest) = self.blocks.split_last().expect("validated: blocks ≥ 1");
        for block in rest {
            block.forward_embedded(&mut s.h, None, &mut s.a, &mut s.b);
        }
        last.forward_last_frame(&mut s.h, None, &mut s.a, &mut s.b);
        self.output.forward(&s.h[(w - 1) * d..w * d], 1, z);
        cpu::add_inplace(z, &y[(w - 1) * MOTION_DIM..w * MOTION_DIM]);
    }

    pub fn num_parameters(&self) -> usize {
        Self::parameter_shapes(&self.config)
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }

    /// Multiply-adds of [`forward_last`].
    pub fn macs_per_frame(&self) -> u64 {
        let (w, d) = (self.config.window as u64, self.config.latent as u64);
        let full_block = w * w * d + w * d * d;
        w * self.config.input_dim() as u64 * d
            + (self.config.blocks as u64 - 1) * full_block
            + (w * d + d * d)
            + d * MOTION_DIM as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xrmbt_core::Rng;

    #[test]
    fn residual_output_and_default_size() {
        let c = MpeConfig {
            latent: 16,
            blocks: 2,
            window: 5,
            feature: 8,
            ik_legs: false,
            label_centroids: false,
        };
        let mut w = Weights::random(&Mpe::parameter_shapes(&c), &mut Rng::new(1));
        // With a zero output layer, z = y exactly: the network is a residual on the synthesis.
        let (ws, _) = w.tensors.get_mut("output.weight").unwrap();
        let n: usize = ws.iter().product();
        w.insert("output.weight", vec![16, MOTION_DIM], vec![0.0; n]);
        w.insert("output.bias", vec![MOTION_DIM], vec![0.0; MOTION_DIM]);
        let net = Mpe::load(&c, &w).unwrap();
        let mut rng = Rng::new(2);
        let input: Vec<f32> = (0..c.window * c.input_dim())
            .map(|_| rng.normal())
            .collect();
        let y: Vec<f32> = (0..c.window * MOTION_DIM).map(|_| rng.normal()).collect();
        let mut z = vec![0.0; y.len()];
        net.forward(&input, &y, &mut net.scratch(), &mut z);
        assert_eq!(z, y);
        let default = Mpe::parameter_shapes(&MpeConfig::default());
        let total: usize = default
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        assert!(
            (1_500_000..2_500_000).contains(&total),
            "MPE has {total} parameters"
        );
    }

    #[test]
    fn newest_frame_path_equals_the_last_row_of_the_window() {
        let c = MpeConfig {
            latent: 24,
            blocks: 3,
            window: 7,
            feature: 8,
            ik_legs: false,
            label_centroids: false,
        };
        let net = Mpe::load(
            &c,
            &Weights::random(&Mpe::parameter_shapes(&c), &mut Rng::new(4)),
        )
        .unwrap();
        let mut rng = Rng::new(9);
        let input: Vec<f32> = (0..c.window * c.input_dim())
            .map(|_| rng.normal())
            .collect();
        let y: Vec<f32> = (0..c.window * MOTION_DIM).map(|_| rng.normal()).collect();
        let mut full = vec![0.0; y.len()];
        net.forward(&input, &y, &mut net.scratch(), &mut full);
        let mut last = vec![0.0; MOTION_DIM];
        net.forward_last(&input, &y, &mut net.scratch(), &mut last);
        let newest = &full[(c.window - 1) * MOTION_DIM..];
        let max = newest
            .iter()
            .zip(&last)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(max < 1e-5, "max difference {max}");
        assert_ne!(newest, &y[(c.window - 1) * MOTION_DIM..]);
    }
}

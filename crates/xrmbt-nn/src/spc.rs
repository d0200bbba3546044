//! The semantic point cloud network: a PointNet encoder (shared per-point MLP, max-pool) and a
//! per-point decoder over [local feature ‖ mean global feature of recent frames ‖ 3-point
//! features] giving 23 logits per point (22 joints + background), plus the feature f_t for MPE.
//!
//! The decoder's first layer is one `[local + global + 54, d0]` matrix; its global and 3-point
//! rows are applied once per frame, not once per point (same maths, ≈ 2.5× fewer FLOPs).

use crate::config::{SpcConfig, NUM_CLASSES};
use crate::cpu;
use crate::layers::Linear;
use crate::weights::{Weights, WeightsError};
use xrmbt_core::features::FEATURE_DIM;

#[derive(Clone)]
pub struct Spc {
    pub config: SpcConfig,
    pub(crate) encoder: Vec<Linear>,
    pub(crate) decoder: Vec<Linear>,
    pub(crate) logits: Linear,
    pub(crate) feature: Linear,
}

pub struct SpcScratch {
    a: Vec<f32>,
    b: Vec<f32>,
    local: Vec<f32>,
    frame_bias: Vec<f32>,
    frame_tmp: Vec<f32>,
    zeros: Vec<f32>,
    /// Global feature of the last encoded frame.
    pub global: Vec<f32>,
}

impl Spc {
    pub fn parameter_shapes(c: &SpcConfig) -> Vec<(String, Vec<usize>)> {
        let mut s = Vec::new();
        let mut inp = 3;
        for (i, &w) in c.encoder.iter().enumerate() {
            s.extend(Linear::shapes(&format!("encoder.{i}"), inp, w));
            inp = w;
        }
        let mut inp = c.local_dim() + c.global_dim() + FEATURE_DIM;
        for (i, &w) in c.decoder.iter().enumerate() {
            s.extend(Linear::shapes(&format!("decoder.{i}"), inp, w));
            inp = w;
        }
        s.extend(Linear::shapes("logits", inp, NUM_CLASSES));
        s.extend(Linear::shapes("feature", c.global_dim(), c.feature));
        s
    }

    pub fn load(config: &SpcConfig, w: &Weights) -> Result<Self, WeightsError> {
        config.validate().map_err(WeightsError::Format)?;
        let mut encoder = Vec::new();
        let mut inp = 3;
        for (i, &d) in config.encoder.iter().enumerate() {
            encoder.push(Linear::load(w, &format!("encoder.{i}"), inp, d)?);
            inp = d;
        }
        let mut decoder = Vec::new();
        let mut inp = config.local_dim() + config.global_dim() + FEATURE_DIM;
        for (i, &d) in config.decoder.iter().enumerate() {
            decoder.push(Linear::load(w, &format!("decoder.{i}"), inp, d)?);
            inp = d;
        }
        Ok(Self {
            logits: Linear::load(w, "logits", inp, NUM_CLASSES)?,
            feature: Linear::load(w, "feature", config.global_dim(), config.feature)?,
            encoder,
            decoder,
            config: config.clone(),
        })
    }

    pub fn scratch(&self) -> SpcScratch {
        let p = self.config.points;
        let widest = self
            .config
            .encoder
            .iter()
            .chain(&self.config.decoder)
            .copied()
            .max()
            .unwrap_or(1)
            .max(NUM_CLASSES);
        SpcScratch {
            a: vec![0.0; p * widest],
            b: vec![0.0; p * widest],
            local: vec![0.0; p * self.config.local_dim()],
            frame_bias: vec![0.0; self.config.decoder[0]],
            frame_tmp: vec![0.0; self.config.decoder[0]],
            zeros: vec![0.0; self.config.decoder[0]],
            global: vec![0.0; self.config.global_dim()],
        }
    }

    /// Encode `[P × 3]` points: keeps the per-point local features and returns the global
    /// feature (also in `s.global`).
    pub fn encode<'s>(&self, points: &[f32], s: &'s mut SpcScratch) -> &'s [f32] {
        let p = self.config.points;
        let n = self.encoder.len();
        s.a[..p * 3].copy_from_slice(&points[..p * 3]);
        for (i, layer) in self.encoder.iter().enumerate() {
            layer.forward(&s.a, p, &mut s.b);
            cpu::relu_inplace(&mut s.b[..p * layer.out]);
            if i == n - 2 {
                s.local.copy_from_slice(&s.b[..p * layer.out]);
            }
            std::mem::swap(&mut s.a, &mut s.b);
        }
        let g = self.config.global_dim();
        s.global.fill(f32::MIN);
        for k in 0..p {
            for (j, v) in s.global.iter_mut().enumerate() {
                *v = v.max(s.a[k * g + j]);
            }
        }
        &s.global
    }

    /// Per-point logits `[P × 23]` from the last encoded frame's local features, the mean global
    /// feature of the recent frames and the frame's 3-point features.
    pub fn decode(
        &self,
        global_mean: &[f32],
        three_point: &[f32],
        s: &mut SpcScratch,
        logits: &mut [f32],
    ) {
        let p = self.config.points;
        let (l, g) = (self.config.local_dim(), self.config.global_dim());
        let first = &self.decoder[0];
        let d0 = first.out;
        // Per-frame part of the first layer: b + g·W_g + x·W_x.
        s.frame_bias.copy_from_slice(&first.b);
        cpu::linear(
            global_mean,
            1,
            &first.w[l * d0..(l + g) * d0],
            &s.zeros,
            g,
            d0,
            &mut s.frame_tmp,
        );
        cpu::add_inplace(&mut s.frame_bias, &s.frame_tmp);
        cpu::linear(
            three_point,
            1,
            &first.w[(l + g) * d0..],
            &s.zeros,
            FEATURE_DIM,
            d0,
            &mut s.frame_tmp,
        );
        cpu::add_inplace(&mut s.frame_bias, &s.frame_tmp);
        cpu::linear(
            &s.local,
            p,
            &first.w[..l * d0],
            &s.frame_bias,
            l,
            d0,
            &mut s.a,
        );
        cpu::relu_inplace(&mut s.a[..p * d0]);
        for layer in &self.decoder[1..] {
            layer.forward(&s.a, p, &mut s.b);
            cpu::relu_inplace(&mut s.b[..p * layer.out]);
            std::mem::swap(&mut s.a, &mut s.b);
        }
        self.logits.forward(&s.a, p, logits);
    }

    /// f_t for MPE from a global feature.
    pub fn feature(&self, global: &[f32], out: &mut [f32]) {
        self.feature.forward(global, 1, out);
    }

    pub fn macs_per_frame(&self) -> u64 {
        let c = &self.config;
        let p = c.points;
        let mut macs = 0;
        let mut inp = 3;
        for &w in &c.encoder {
            macs += p * inp * w;
            inp = w;
        }
        let d0 = c.decoder[0];
        macs += p * c.local_dim() * d0 + (c.global_dim() + FEATURE_DIM) * d0;
        let mut inp = d0;
        for &w in &c.decoder[1..] {
            macs += p * inp * w;
            inp = w;
        }
        (macs + p * inp * NUM_CLASSES + c.global_dim() * c.feature) as u64
    }
}

/// Softmax of each row of `[rows × NUM_CLASSES]` logits, in place.
pub fn softmax_rows(logits: &mut [f32]) {
    for row in logits.chunks_exact_mut(NUM_CLASSES) {
        let m = row.iter().copied().fold(f32::MIN, f32::max);
        let mut sum = 0.0;
        for v in row.iter_mut() {
            *v = (*v - m).exp();
            sum += *v;
        }
        row.iter_mut().for_each(|v| *v /= sum);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xrmbt_core::Rng;

    #[test]
    fn split_first_layer_equals_the_plain_concatenation() {
        let c = SpcConfig {
            points: 7,
            encoder: vec![8, 16, 32],
            decoder: vec![12, 10],
            feature: 5,
            temporal_frames: 4,
            ..Default::default()
        };
        let w = Weights::random(&Spc::parameter_shapes(&c), &mut Rng::new(2));
        let net = Spc::load(&c, &w).unwrap();
        let mut s = net.scratch();
        let mut rng = Rng::new(3);
        let points: Vec<f32> = (0..c.points * 3).map(|_| rng.normal()).collect();
        let x: Vec<f32> = (0..FEATURE_DIM).map(|_| rng.normal()).collect();
        let global = net.encode(&points, &mut s).to_vec();
        let gmean: Vec<f32> = global.iter().map(|v| v * 0.5).collect();
        let mut logits = vec![0.0; c.points * NUM_CLASSES];
        net.decode(&gmean, &x, &mut s, &mut logits);
        // Reference: concatenate per point and run the first layer as one matrix.
        let (l, d0) = (c.local_dim(), c.decoder[0]);
        let first = Linear::load(&w, "decoder.0", l + c.global_dim() + FEATURE_DIM, d0).unwrap();
        let mut cat = Vec::new();
        for k in 0..c.points {
            cat.extend_from_slice(&s.local[k * l..(k + 1) * l]);
            cat.extend_from_slice(&gmean);
            cat.extend_from_slice(&x);
        }
        let mut h = vec![0.0; c.points * d0];
        first.forward(&cat, c.points, &mut h);
        cpu::relu_inplace(&mut h);
        let second = Linear::load(&w, "decoder.1", d0, 10).unwrap();
        let mut h2 = vec![0.0; c.points * 10];
        second.forward(&h, c.points, &mut h2);
        cpu::relu_inplace(&mut h2);
        let head = Linear::load(&w, "logits", 10, NUM_CLASSES).unwrap();
        let mut expect = vec![0.0; c.points * NUM_CLASSES];
        head.forward(&h2, c.points, &mut expect);
        for (a, b) in logits.iter().zip(&expect) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        softmax_rows(&mut logits);
        for row in logits.chunks_exact(NUM_CLASSES) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        // Max-pool makes the global feature independent of point order.
        let mut reversed = Vec::new();
        for k in (0..c.points).rev() {
            reversed.extend_from_slice(&points[k * 3..k * 3 + 3]);
        }
        assert_eq!(net.encode(&reversed, &mut s), global.as_slice());
        let mut f = vec![0.0; 5];
        net.feature(&global, &mut f);
        assert!(f.iter().all(|v| v.is_finite()));
    }
}

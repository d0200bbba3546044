//! The SPC PointNet in burn (inference twin: `xrmbt_nn::spc`), over windows of frames.

use super::layers::{export_linear, import_linear};
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, softmax};
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::points::CENTROID_DIM;
use xrmbt_core::skeleton::NUM_JOINTS;
use xrmbt_nn::config::NUM_CLASSES;
use xrmbt_nn::{SpcConfig, Weights};

#[derive(Module, Debug)]
pub struct SpcNet {
    pub encoder: Vec<Linear>,
    pub decoder: Vec<Linear>,
    pub logits: Linear,
    pub feature: Linear,
}

/// What SPC gives for a window: per-point logits `[B, W, P, 23]` and f_t `[B, W, F]`.
pub struct SpcOutput {
    pub logits: Tensor<4>,
    pub feature: Tensor<3>,
}

impl SpcNet {
    pub fn new(c: &SpcConfig, device: &Device) -> Self {
        let mut inp = 3;
        let encoder = c
            .encoder
            .iter()
            .map(|&w| {
                let l = LinearConfig::new(inp, w).init(device);
                inp = w;
                l
            })
            .collect();
        let mut inp = c.local_dim() + c.global_dim() + FEATURE_DIM;
        let decoder = c
            .decoder
            .iter()
            .map(|&w| {
                let l = LinearConfig::new(inp, w).init(device);
                inp = w;
                l
            })
            .collect();
        Self {
            encoder,
            decoder,
            logits: LinearConfig::new(inp, NUM_CLASSES).init(device),
            feature: LinearConfig::new(c.global_dim(), c.feature).init(device),
        }
    }

    /// `points` `[B, W, P, 3]` (sensor-relative, heading frame), `three_point` `[B, W, 54]`.
    /// The decoder sees the mean global feature of the last `temporal_frames` frames.
    pub fn forward(&self, c: &SpcConfig, points: Tensor<4>, three_point: Tensor<3>) -> SpcOutput {
        let [b, w, p, _] = points.dims();
        let device = points.device();
        let mut h = points.reshape([b * w, p, 3]);
        let mut local = h.clone();
        let n = self.encoder.len();
        for (i, layer) in self.encoder.iter().enumerate() {
            h = relu(layer.forward(h));
            if i == n - 2 {
                local = h.clone();
            }
        }
        let g = c.global_dim();
        let global = h.max_dim(1).reshape([b, w, g]);
        // Causal running mean over the window: row t averages frames t − T + 1 … t.
        let mut avg = vec![0.0f32; w * w];
        for t in 0..w {
            let from = (t + 1).saturating_sub(c.temporal_frames);
            for s in from..=t {
                avg[t * w + s] = 1.0 / (t + 1 - from) as f32;
            }
        }
        let avg: Tensor<2> = Tensor::from_data(TensorData::new(avg, [w, w]), &device);
        let mean = avg
            .unsqueeze_dim::<3>(0)
            .repeat_dim(0, b)
            .matmul(global.clone());
        let l = c.local_dim();
        let per_frame = Tensor::cat(vec![mean, three_point], 2)
            .reshape([b * w, 1, g + FEATURE_DIM])
            .repeat_dim(1, p);
        let mut d = Tensor::cat(vec![local.reshape([b * w, p, l]), per_frame], 2);
        for layer in &self.decoder {
            d = relu(layer.forward(d));
        }
        let logits = self.logits.forward(d).reshape([b, w, p, NUM_CLASSES]);
        SpcOutput {
            logits,
            feature: self.feature.forward(global),
        }
    }

    /// Take the exported weights `w` (as [`Self::to_weights`] writes them) of a network of
    /// this configuration.
    pub fn import(&mut self, w: &Weights) -> Result<(), xrmbt_nn::weights::WeightsError> {
        for (i, l) in self.encoder.iter_mut().enumerate() {
            import_linear(l, w, &format!("encoder.{i}"))?;
        }
        for (i, l) in self.decoder.iter_mut().enumerate() {
            import_linear(l, w, &format!("decoder.{i}"))?;
        }
        import_linear(&mut self.logits, w, "logits")?;
        import_linear(&mut self.feature, w, "feature")
    }

    pub fn to_weights(&self) -> Weights {
        let mut w = Weights::default();
        for (i, l) in self.encoder.iter().enumerate() {
            export_linear(&mut w, &format!("encoder.{i}"), l);
        }
        for (i, l) in self.decoder.iter().enumerate() {
            export_linear(&mut w, &format!("decoder.{i}"), l);
        }
        export_linear(&mut w, "logits", &self.logits);
        export_linear(&mut w, "feature", &self.feature);
        w
    }
}

/// Where the labels `logits` `[N, P, 23]` put each joint among `points` `[N, P, 3]`, as the
/// MPE reads it: `[N, 22 × 4]` (the twin of `xrmbt_core::points::label_centroids`). Its
/// gradient reaches the labels, so the SPC learns labels that place the pose too.
pub fn label_centroids(logits: Tensor<3>, points: Tensor<3>) -> Tensor<2> {
    let [n, p, _] = logits.dims();
    let probs = softmax(logits, 2).narrow(2, 0, NUM_JOINTS);
    let ones = Tensor::ones([n, p, 1], &points.device());
    // [N, 22, 4]: support, then the label-weighted sums of x, y, z.
    let sums = probs
        .swap_dims(1, 2)
        .matmul(Tensor::cat(vec![ones, points], 2));
    let support = sums.clone().narrow(2, 0, 1);
    (sums / (support + 1.0)).reshape([n, CENTROID_DIM])
}

/// A small SPC for tests: 10 points, three encoder and two decoder layers.
#[cfg(test)]
pub fn small_config() -> SpcConfig {
    SpcConfig {
        points: 10,
        encoder: vec![16, 32, 48],
        decoder: vec![24, 12],
        feature: 8,
        temporal_frames: 3,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layers::values;
    use xrmbt_core::Rng;
    use xrmbt_nn::spc::Spc;

    /// The runtime's streaming SPC (encode per frame, mean of recent globals, split decoder)
    /// reproduces the window forward pass on the exported weights.
    #[test]
    fn cpu_inference_matches_the_training_forward() {
        let device = Device::flex();
        let c = small_config();
        let net = SpcNet::new(&c, &device);
        let cpu = Spc::load(&c, &net.to_weights()).unwrap();
        let (w, p) = (5, c.points);
        let mut rng = Rng::new(4);
        let pts: Vec<f32> = (0..w * p * 3).map(|_| rng.normal()).collect();
        let tp: Vec<f32> = (0..w * FEATURE_DIM).map(|_| rng.normal()).collect();
        let out = net.forward(
            &c,
            Tensor::from_data(TensorData::new(pts.clone(), [1, w, p, 3]), &device),
            Tensor::from_data(TensorData::new(tp.clone(), [1, w, FEATURE_DIM]), &device),
        );
        let (logits, feature) = (values(out.logits), values(out.feature));
        let mut s = cpu.scratch();
        let mut globals: Vec<Vec<f32>> = Vec::new();
        let mut max_diff = 0.0f32;
        for t in 0..w {
            globals.push(
                cpu.encode(&pts[t * p * 3..(t + 1) * p * 3], &mut s)
                    .to_vec(),
            );
            let recent = &globals[(t + 1).saturating_sub(c.temporal_frames)..];
            let mean: Vec<f32> = (0..c.global_dim())
                .map(|k| recent.iter().map(|g| g[k]).sum::<f32>() / recent.len() as f32)
                .collect();
            let mut lg = vec![0.0; p * NUM_CLASSES];
            cpu.decode(
                &mean,
                &tp[t * FEATURE_DIM..(t + 1) * FEATURE_DIM],
                &mut s,
                &mut lg,
            );
            let want = &logits[t * p * NUM_CLASSES..(t + 1) * p * NUM_CLASSES];
            max_diff = lg
                .iter()
                .zip(want)
                .map(|(a, b)| (a - b).abs())
                .fold(max_diff, f32::max);
            let mut f = vec![0.0; c.feature];
            cpu.feature(globals.last().unwrap(), &mut f);
            let want = &feature[t * c.feature..(t + 1) * c.feature];
            max_diff = f
                .iter()
                .zip(want)
                .map(|(a, b)| (a - b).abs())
                .fold(max_diff, f32::max);
        }
        assert!(max_diff < 1e-4, "max difference {max_diff}");
    }

    #[test]
    fn imported_weights_are_the_exported_ones() {
        let device = Device::flex();
        let c = small_config();
        let shipped = SpcNet::new(&c, &device).to_weights();
        let mut fresh = SpcNet::new(&c, &device);
        fresh.import(&shipped).unwrap();
        assert_eq!(
            fresh.to_weights().to_safetensors().unwrap(),
            shipped.to_safetensors().unwrap()
        );
    }

    /// The MPE's label centroids in training are the runtime's (`xrmbt_core::points`).
    #[test]
    fn label_centroids_match_the_runtime() {
        let device = Device::flex();
        let (n, p) = (3, 7);
        let mut rng = Rng::new(5);
        let logits: Vec<f32> = (0..n * p * NUM_CLASSES)
            .map(|_| 3.0 * rng.normal())
            .collect();
        let points: Vec<f32> = (0..n * p * 3).map(|_| rng.normal()).collect();
        let got = values(label_centroids(
            Tensor::from_data(
                TensorData::new(logits.clone(), [n, p, NUM_CLASSES]),
                &device,
            ),
            Tensor::from_data(TensorData::new(points.clone(), [n, p, 3]), &device),
        ));
        let mut probs = logits.clone();
        xrmbt_nn::spc::softmax_rows(&mut probs);
        for k in 0..n {
            let mut expect = vec![0.0; CENTROID_DIM];
            xrmbt_core::points::label_centroids(
                &probs[k * p * NUM_CLASSES..(k + 1) * p * NUM_CLASSES],
                &points[k * p * 3..(k + 1) * p * 3],
                &mut expect,
            );
            let row = &got[k * CENTROID_DIM..(k + 1) * CENTROID_DIM];
            for (a, b) in row.iter().zip(&expect) {
                assert!((a - b).abs() < 1e-5, "frame {k}: {a} against {b}");
            }
            assert!(expect.iter().any(|v| v.abs() > 0.01));
        }
    }
}

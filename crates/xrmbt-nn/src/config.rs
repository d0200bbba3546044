//! One config struct per network, serialised in the model's JSON.

use serde::{Deserialize, Serialize};
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::ik::LEG_FEATURE_DIM;
pub use xrmbt_core::points::NUM_CLASSES;
use xrmbt_core::points::{CENTROID_DIM, NUM_POINTS};
use xrmbt_core::skeleton::NUM_JOINTS;

/// 22 joints × 6D.
pub const MOTION_DIM: usize = NUM_JOINTS * 6;

/// AGRoL's DiffMLP: input and sparse projections, concatenated, `blocks` × [LN → time mix →
/// SiLU → residual; LN → linear → SiLU → residual] with a timestep embedding in every block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthesisConfig {
    pub latent: usize,
    pub blocks: usize,
    /// Frames per window (60 fps).
    pub window: usize,
    /// Steps of the cosine noise schedule.
    pub diffusion_steps: usize,
    /// Respaced DDIM steps at sampling.
    pub sampling_steps: usize,
    /// `false`: AGRoL's deterministic regression "MLP" (one pass, no noisy motion input).
    pub diffusion: bool,
    /// Where set, the input's positions are scaled by this over the user's standing head
    /// height (metres), so people of every size look one size to the network; `None`: the
    /// positions as measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_head_height: Option<f32>,
}

impl SynthesisConfig {
    /// The paper's configuration (≈ 7.5 M parameters).
    pub fn paper() -> Self {
        Self {
            latent: 512,
            blocks: 12,
            window: 196,
            diffusion_steps: 1000,
            sampling_steps: 5,
            diffusion: true,
            reference_head_height: None,
        }
    }

    /// AGRoL's deterministic MLP baseline at the paper's size.
    pub fn regression() -> Self {
        Self {
            diffusion: false,
            sampling_steps: 1,
            ..Self::paper()
        }
    }

    /// The factor the input's positions are scaled by for a user whose standing head height
    /// is `head_height` metres (1 where the network reads them as measured).
    pub fn input_scale(&self, head_height: f32) -> f32 {
        match self.reference_head_height {
            Some(reference) if head_height > 0.0 => reference / head_height,
            _ => 1.0,
        }
    }

    pub fn num_parameters(&self) -> usize {
        let (d, w) = (self.latent, self.window);
        let block = 2 * (d * d + d) + (w * w + w) + 4 * d;
        (MOTION_DIM * d + d)
            + (FEATURE_DIM * d + d)
            + (2 * d * d + d)
            + self.blocks * block
            + (d * MOTION_DIM + MOTION_DIM)
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.latent == 0 || self.blocks == 0 || self.window < 2 {
            return Err(format!(
                "synthesis config needs latent, blocks > 0 and window ≥ 2: {self:?}"
            ));
        }
        if let Some(h) = self.reference_head_height {
            if !(h.is_finite() && h > 0.0) {
                return Err(format!(
                    "synthesis reference_head_height must be positive: {h}"
                ));
            }
        }
        if self.diffusion
            && (self.sampling_steps == 0 || self.sampling_steps > self.diffusion_steps)
        {
            return Err(format!(
                "synthesis sampling_steps must be in 1..={}",
                self.diffusion_steps
            ));
        }
        Ok(())
    }
}

/// The semantic point cloud network: a PointNet encoder (shared per-point MLP, max-pool) and a
/// per-point decoder over [local feature ‖ mean global feature of the window ‖ 3-point skip].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpcConfig {
    pub points: usize,
    /// Per-point encoder widths after the 3 input coordinates; the second-to-last is the local
    /// feature, the last the global one.
    pub encoder: Vec<usize>,
    /// Decoder hidden widths; then 23 logits.
    pub decoder: Vec<usize>,
    /// Output feature f_t for MPE.
    pub feature: usize,
    /// Frames whose global features are averaged for the decoder (including the current one).
    pub temporal_frames: usize,
    /// The body filter's radius around the head column, metres, that the SPC was trained
    /// with: the runtime keeps the same points. Models made before it used 0.8.
    #[serde(default = "default_body_radius")]
    pub body_radius: f32,
}

fn default_body_radius() -> f32 {
    xrmbt_core::points::BodyFilter::default().radius
}

impl Default for SpcConfig {
    fn default() -> Self {
        Self {
            points: NUM_POINTS,
            encoder: vec![64, 128, 256],
            decoder: vec![128, 64],
            feature: 128,
            temporal_frames: 8,
            body_radius: default_body_radius(),
        }
    }
}

impl SpcConfig {
    pub fn local_dim(&self) -> usize {
        self.encoder[self.encoder.len() - 2]
    }

    pub fn global_dim(&self) -> usize {
        self.encoder[self.encoder.len() - 1]
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.encoder.len() < 2
            || self.decoder.is_empty()
            || self.points == 0
            || self.temporal_frames == 0
        {
            return Err(format!(
                "SPC config needs ≥ 2 encoder and ≥ 1 decoder layers: {self:?}"
            ));
        }
        if self.encoder.iter().chain(&self.decoder).any(|&w| w == 0) || self.feature == 0 {
            return Err("SPC layer widths must be positive".into());
        }
        if !(self.body_radius.is_finite() && self.body_radius > 0.0) {
            return Err(format!(
                "SPC body_radius must be a positive number of metres, not {}",
                self.body_radius
            ));
        }
        Ok(())
    }
}

/// MPE: z = y + M(x, y, f) over the window, with the DiffMLP block structure (no timestep).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MpeConfig {
    pub latent: usize,
    pub blocks: usize,
    pub window: usize,
    /// Width of the SPC feature it consumes.
    pub feature: usize,
    /// Also read the 3-point IK baseline's legs (`xrmbt_core::ik::leg_features`) after the
    /// 3-point features. Absent from models made before it (false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ik_legs: bool,
    /// Also read, per frame, where the SPC's labels put each joint
    /// (`xrmbt_core::points::label_centroids`) after the SPC feature: the global feature alone
    /// told the MPE little about the legs. Absent from models made before it (false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub label_centroids: bool,
}

impl Default for MpeConfig {
    fn default() -> Self {
        Self {
            latent: 512,
            blocks: 6,
            window: 41,
            feature: 128,
            ik_legs: false,
            label_centroids: false,
        }
    }
}

impl MpeConfig {
    /// Width of the per-frame measured part of the input: the 3-point features, then the IK
    /// legs when `ik_legs`.
    pub fn measured_dim(&self) -> usize {
        FEATURE_DIM + if self.ik_legs { LEG_FEATURE_DIM } else { 0 }
    }

    /// Width of the per-frame depth part before the flag: the SPC feature, then the label
    /// centroids when `label_centroids`.
    pub fn depth_dim(&self) -> usize {
        self.feature
            + if self.label_centroids {
                CENTROID_DIM
            } else {
                0
            }
    }

    /// Per-frame input: the measured part, synthesis pose, the depth part, depth-present flag.
    pub fn input_dim(&self) -> usize {
        self.measured_dim() + MOTION_DIM + self.depth_dim() + 1
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.latent == 0 || self.blocks == 0 || self.window < 1 || self.feature == 0 {
            return Err(format!("MPE config needs positive sizes: {self:?}"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_configuration_has_agrols_size() {
        let n = SynthesisConfig::paper().num_parameters();
        assert!((7_300_000..7_700_000).contains(&n), "{n}");
        assert!(SynthesisConfig::paper().validate().is_ok());
        assert!(SynthesisConfig {
            window: 1,
            ..SynthesisConfig::paper()
        }
        .validate()
        .is_err());
        assert!(SpcConfig::default().validate().is_ok());
        assert!(SpcConfig {
            encoder: vec![64],
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(SpcConfig {
            body_radius: f32::NAN,
            ..Default::default()
        }
        .validate()
        .is_err());
    }

    #[test]
    fn an_spc_config_from_before_the_body_radius_keeps_the_old_filter() {
        let json = r#"{"points": 100, "encoder": [32, 64, 128], "decoder": [64, 32],
                       "feature": 64, "temporal_frames": 8}"#;
        let c: SpcConfig = serde_json::from_str(json).unwrap();
        assert_eq!(c.body_radius, 0.8);
    }
}

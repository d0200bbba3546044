//! A model directory's networks, from its files' bytes (so the same loader serves the file
//! system natively and `fetch` in the browser): `synthesis.{json,safetensors}` and, for
//! XR-MBT, `spc.*` and `mpe.*`. Without SPC + MPE the model is AGRoL (3-point only).
//! `proportions.json` maps the user's height and arm span to the skeleton.

use crate::mpe::Mpe;
use crate::spc::Spc;
use crate::synthesis::Synthesis;
use crate::{MpeConfig, SpcConfig, SynthesisConfig, Weights};
use xrmbt_core::glam::Vec3;
use xrmbt_core::points::BodyFilter;
use xrmbt_core::proportions::{BodySize, ProportionMap};
use xrmbt_core::NUM_JOINTS;

/// The networks of a model. Without SPC + MPE the pipeline is AGRoL (3-point only).
#[derive(Clone)]
pub struct Networks {
    pub synthesis: Synthesis,
    pub spc: Option<Spc>,
    pub mpe: Option<Mpe>,
    /// Height and arm span → bone offsets (the canonical skeleton scaled uniformly where the
    /// model has no `proportions.json`).
    pub proportions: ProportionMap,
}

impl Networks {
    /// Networks of these shapes with random weights drawn from `rng` (tests and benchmarks),
    /// without SPC + MPE where `depth` is `None`; the canonical skeleton scaled uniformly.
    pub fn random(
        synthesis: &SynthesisConfig,
        depth: Option<(&SpcConfig, &MpeConfig)>,
        rng: &mut xrmbt_core::Rng,
    ) -> Networks {
        let weights = Weights::random(&Synthesis::parameter_shapes(synthesis), rng);
        let synthesis = Synthesis::load(synthesis, &weights).expect("weights of its own shapes");
        let (spc, mpe) = match depth {
            Some((spc, mpe)) => {
                let spc_weights = Weights::random(&Spc::parameter_shapes(spc), rng);
                let mpe_weights = Weights::random(&Mpe::parameter_shapes(mpe), rng);
                (
                    Some(Spc::load(spc, &spc_weights).expect("weights of its own shapes")),
                    Some(Mpe::load(mpe, &mpe_weights).expect("weights of its own shapes")),
                )
            }
            None => (None, None),
        };
        Networks {
            synthesis,
            spc,
            mpe,
            proportions: ProportionMap::uniform(),
        }
    }

    /// The body filter the SPC was trained behind, so the runtime keeps the points it learned
    /// from (the default filter for a 3-point-only model).
    pub fn body_filter(&self) -> BodyFilter {
        let default = BodyFilter::default();
        BodyFilter {
            radius: self
                .spc
                .as_ref()
                .map_or(default.radius, |s| s.config.body_radius),
            ..default
        }
    }
}

fn one() -> f32 {
    1.0
}

/// `proportions.json`: [`ProportionMap`] as `xrmbt data proportions` fits it.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct ProportionsFile {
    pub reference_height: f32,
    pub reference_arm_span: f32,
    /// 22 × (x, y, z) each.
    pub offsets: Vec<f32>,
    pub per_height: Vec<f32>,
    pub per_arm_span: Vec<f32>,
    pub arm_span_per_height: f32,
    #[serde(default = "one")]
    pub observed_head_ratio: f32,
    /// How it was made (free text: the command, the bodies, the fit's residual).
    #[serde(default)]
    pub note: String,
}

impl ProportionsFile {
    pub fn from_map(m: &ProportionMap, note: String) -> Self {
        let flat = |v: &[Vec3; NUM_JOINTS]| v.iter().flat_map(|o| o.to_array()).collect();
        Self {
            reference_height: m.reference.height,
            reference_arm_span: m.reference.arm_span,
            offsets: flat(&m.offsets),
            per_height: flat(&m.per_height),
            per_arm_span: flat(&m.per_arm_span),
            arm_span_per_height: m.arm_span_per_height,
            observed_head_ratio: m.observed_head_ratio,
            note,
        }
    }

    pub fn to_map(&self) -> Result<ProportionMap, String> {
        let vectors = |name: &str, v: &[f32]| -> Result<[Vec3; NUM_JOINTS], String> {
            if v.len() != NUM_JOINTS * 3 || !v.iter().all(|x| x.is_finite()) {
                return Err(format!(
                    "{name} must be {} finite numbers, got {}",
                    NUM_JOINTS * 3,
                    v.len()
                ));
            }
            Ok(std::array::from_fn(|j| {
                Vec3::from_slice(&v[3 * j..3 * j + 3])
            }))
        };
        let reference = BodySize {
            height: self.reference_height,
            arm_span: self.reference_arm_span,
        };
        if !reference.is_valid()
            || !self.arm_span_per_height.is_finite()
            || !(0.5..=1.5).contains(&self.observed_head_ratio)
        {
            return Err(format!(
                "reference size {reference:?}, arm_span_per_height {} or observed_head_ratio \
                 {} is out of range",
                self.arm_span_per_height, self.observed_head_ratio
            ));
        }
        Ok(ProportionMap {
            reference,
            offsets: vectors("offsets", &self.offsets)?,
            per_height: vectors("per_height", &self.per_height)?,
            per_arm_span: vectors("per_arm_span", &self.per_arm_span)?,
            arm_span_per_height: self.arm_span_per_height,
            observed_head_ratio: self.observed_head_ratio,
        })
    }
}

/// The files a model may have, in the order a loader should fetch them.
pub const MODEL_FILES: [&str; 7] = [
    "synthesis.json",
    "synthesis.safetensors",
    "spc.json",
    "spc.safetensors",
    "mpe.json",
    "mpe.safetensors",
    "proportions.json",
];

/// Files by name; `file(name)` returns `None` where the model has no such file.
pub fn load_networks<'a>(
    file: impl Fn(&str) -> Option<&'a [u8]>,
    with_depth: bool,
) -> Result<Networks, String> {
    let network = |name: &str| -> Result<Option<(&'a [u8], Weights)>, String> {
        let (json, st) = (format!("{name}.json"), format!("{name}.safetensors"));
        match (file(&json), file(&st)) {
            (Some(j), Some(s)) => {
                let w = Weights::from_safetensors(s).map_err(|e| format!("{st}: {e}"))?;
                Ok(Some((j, w)))
            }
            (None, None) => Ok(None),
            _ => Err(format!("model has only one of {json} and {st}")),
        }
    };
    fn config<C: serde::de::DeserializeOwned>(name: &str, json: &[u8]) -> Result<C, String> {
        serde_json::from_slice(json).map_err(|e| format!("{name}.json: {e}"))
    }
    let (sj, sw) =
        network("synthesis")?.ok_or("model has no synthesis.json + synthesis.safetensors")?;
    let sc: SynthesisConfig = config("synthesis", sj)?;
    let synthesis = Synthesis::load(&sc, &sw).map_err(|e| format!("synthesis: {e}"))?;
    let (mut spc, mut mpe) = (None, None);
    if with_depth {
        if let Some((j, w)) = network("spc")? {
            let c: SpcConfig = config("spc", j)?;
            spc = Some(Spc::load(&c, &w).map_err(|e| format!("spc: {e}"))?);
        }
        if let Some((j, w)) = network("mpe")? {
            let c: MpeConfig = config("mpe", j)?;
            mpe = Some(Mpe::load(&c, &w).map_err(|e| format!("mpe: {e}"))?);
        }
        if spc.is_some() != mpe.is_some() {
            return Err("model has one of SPC and MPE but not the other".into());
        }
        if let (Some(s), Some(m)) = (&spc, &mpe) {
            if m.config.feature != s.config.feature {
                return Err(format!(
                    "mpe.json feature {} differs from spc.json feature {}",
                    m.config.feature, s.config.feature
                ));
            }
            if m.config.window != sc.window {
                return Err(format!(
                    "mpe.json window {} differs from synthesis.json window {}",
                    m.config.window, sc.window
                ));
            }
        }
    }
    let proportions = match file("proportions.json") {
        Some(json) => config::<ProportionsFile>("proportions", json)?
            .to_map()
            .map_err(|e| format!("proportions.json: {e}"))?,
        None => ProportionMap::uniform(),
    };
    Ok(Networks {
        synthesis,
        spc,
        mpe,
        proportions,
    })
}

/// Reads a model directory from the file system.
pub fn load_networks_dir(dir: &std::path::Path, with_depth: bool) -> Result<Networks, String> {
    let mut files = Vec::new();
    for name in MODEL_FILES {
        let path = dir.join(name);
        if path.is_file() {
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            files.push((name, bytes));
        }
    }
    load_networks(
        |n| {
            files
                .iter()
                .find(|(f, _)| *f == n)
                .map(|(_, b)| b.as_slice())
        },
        with_depth,
    )
    .map_err(|e| format!("{}: {e}", dir.display()))
}

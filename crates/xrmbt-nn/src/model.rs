//! A model directory's networks, from its files' bytes (so the same loader serves the file
//! system natively and `fetch` in the browser): `synthesis.{json,safetensors}` and, for
//! XR-MBT, `spc.*` and `mpe.*`. Without SPC + MPE the model is AGRoL (3-point only).

use crate::mpe::Mpe;
use crate::spc::Spc;
use crate::synthesis::Synthesis;
use crate::{MpeConfig, SpcConfig, SynthesisConfig, Weights};

/// The networks of a model. Without SPC + MPE the pipeline is AGRoL (3-point only).
pub struct Networks {
    pub synthesis: Synthesis,
    pub spc: Option<Spc>,
    pub mpe: Option<Mpe>,
}

/// The files a model may have, in the order a loader should fetch them.
pub const MODEL_FILES: [&str; 6] = [
    "synthesis.json",
    "synthesis.safetensors",
    "spc.json",
    "spc.safetensors",
    "mpe.json",
    "mpe.safetensors",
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
    Ok(Networks {
        synthesis,
        spc,
        mpe,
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

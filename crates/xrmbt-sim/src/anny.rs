//! Reading the Anny body-model assets (PyPI `anny` 0.6.2: MakeHuman-derived CC0 assets under
//! `anny/data/mpfb2/`) straight from the wheel zip: the base mesh, the joint cubes, the
//! `cmu_mb` rig and skin weights, and the macrodetails shape targets.
//!
//! The wheel is fetched by the project's setup (`scripts/fetch-anny.sh`: `pip download
//! --no-deps anny==0.6.2 -d .cache/anny`); `XRMBT_ANNY_WHEEL` overrides where it is read from.

use crate::{Error, Result};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use xrmbt_core::glam::Vec3;

pub const WHEEL_NAME: &str = "anny-0.6.2-py3-none-any.whl";
const ROOT: &str = "anny/data/mpfb2/";
/// The first 13,380 vertices of `base.obj` are the body; the rest are helpers and joint cubes.
pub const BODY_VERTICES: usize = 13_380;

/// Where the wheel is: `XRMBT_ANNY_WHEEL`, else `.cache/anny/` in this folder or any above it.
pub fn find_wheel() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("XRMBT_ANNY_WHEEL") {
        return Some(PathBuf::from(p)).filter(|p| p.is_file());
    }
    let mut starts = vec![std::env::current_dir().ok()?];
    starts.push(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    starts.iter().find_map(|s| {
        s.ancestors()
            .map(|d| d.join(".cache/anny").join(WHEEL_NAME))
            .find(|p| p.is_file())
    })
}

pub struct AnnyAssets {
    zip: zip::ZipArchive<std::fs::File>,
    path: PathBuf,
    /// All vertices of the base mesh, metres, Y up, facing +Z (MakeHuman's axes).
    pub vertices: Vec<Vec3>,
    /// Body triangles (quads split), indices into `vertices` below [`BODY_VERTICES`].
    pub triangles: Vec<[u32; 3]>,
    /// Vertex groups (`joint-head`, …) as inclusive index ranges.
    pub groups: HashMap<String, Vec<[usize; 2]>>,
    targets: HashMap<String, Vec<(u32, Vec3)>>,
}

/// A rig bone of `rig.cmu_mb.json`: its parent and where its head sits.
#[derive(Clone, Debug)]
pub struct RigBone {
    pub name: String,
    pub parent: Option<String>,
    /// The vertices whose mean is the bone's head (the joint position).
    pub head_vertices: Vec<usize>,
}

impl AnnyAssets {
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let zip = zip::ZipArchive::new(file)
            .map_err(|e| Error::parse(path, 0, format!("not a readable wheel (zip): {e}")))?;
        let mut a = AnnyAssets {
            zip,
            path: path.to_path_buf(),
            vertices: Vec::new(),
            triangles: Vec::new(),
            groups: HashMap::new(),
            targets: HashMap::new(),
        };
        let obj = a.read_text("3dobjs/base.obj")?;
        for line in obj.lines() {
            let mut w = line.split_whitespace();
            match w.next() {
                Some("v") => {
                    let v: Vec<f32> = w.take(3).filter_map(|x| x.parse().ok()).collect();
                    if v.len() != 3 {
                        return Err(Error::parse(
                            path,
                            0,
                            format!("base.obj: bad vertex line `{line}`"),
                        ));
                    }
                    a.vertices.push(Vec3::new(v[0], v[1], v[2]) * 0.1); // decimetres
                }
                Some("f") => {
                    let idx: Vec<u32> = w
                        .filter_map(|x| x.split('/').next()?.parse::<u32>().ok())
                        .map(|i| i - 1)
                        .collect();
                    if idx.len() >= 3 && idx.iter().all(|&i| (i as usize) < BODY_VERTICES) {
                        for k in 1..idx.len() - 1 {
                            a.triangles.push([idx[0], idx[k], idx[k + 1]]);
                        }
                    }
                }
                _ => {}
            }
        }
        if a.vertices.len() <= BODY_VERTICES || a.triangles.is_empty() {
            return Err(Error::parse(
                path,
                0,
                "base.obj has fewer vertices than the body",
            ));
        }
        let groups: HashMap<String, Vec<[usize; 2]>> =
            serde_json::from_str(&a.read_text("mesh_metadata/basemesh_vertex_groups.json")?)
                .map_err(|e| Error::parse(path, 0, format!("vertex groups: {e}")))?;
        a.groups = groups;
        Ok(a)
    }

    fn read_bytes(&mut self, name: &str) -> Result<Vec<u8>> {
        let full = format!("{ROOT}{name}");
        let mut f = self
            .zip
            .by_name(&full)
            .map_err(|e| Error::parse(&self.path, 0, format!("{full}: {e}")))?;
        let mut out = Vec::new();
        f.read_to_end(&mut out)
            .map_err(|e| Error::io(&self.path, e))?;
        Ok(out)
    }

    fn read_text(&mut self, name: &str) -> Result<String> {
        String::from_utf8(self.read_bytes(name)?)
            .map_err(|_| Error::parse(&self.path, 0, format!("{name}: not UTF-8")))
    }

    pub fn read_json(&mut self, name: &str) -> Result<serde_json::Value> {
        serde_json::from_str(&self.read_text(name)?)
            .map_err(|e| Error::parse(&self.path, 0, format!("{name}: {e}")))
    }

    /// Vertices of a vertex group (its ranges are inclusive).
    pub fn group(&self, name: &str) -> Option<Vec<usize>> {
        self.groups
            .get(name)
            .map(|ranges| ranges.iter().flat_map(|r| r[0]..=r[1]).collect())
    }

    /// The `cmu_mb` rig: bone heads as vertex sets (cube means or explicit vertex means).
    pub fn rig(&mut self) -> Result<Vec<RigBone>> {
        let json = self.read_json("rigs/standard/rig.cmu_mb.json")?;
        let obj = json
            .as_object()
            .ok_or_else(|| Error::parse(&self.path, 0, "rig is not an object"))?;
        let mut bones = Vec::new();
        for (name, bone) in obj {
            let head = &bone["head"];
            let head_vertices = match head["strategy"].as_str() {
                Some("CUBE") => {
                    let cube = head["cube_name"].as_str().unwrap_or_default();
                    self.group(cube).ok_or_else(|| {
                        Error::parse(&self.path, 0, format!("rig: no vertex group {cube}"))
                    })?
                }
                Some("MEAN") => head["vertex_indices"]
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .filter_map(|v| v.as_u64().map(|x| x as usize))
                            .collect()
                    })
                    .unwrap_or_default(),
                other => {
                    return Err(Error::parse(
                        &self.path,
                        0,
                        format!("rig: bone {name} strategy {other:?}"),
                    ))
                }
            };
            if head_vertices.is_empty() || head_vertices.iter().any(|&v| v >= self.vertices.len()) {
                return Err(Error::parse(
                    &self.path,
                    0,
                    format!("rig: bone {name} has no valid head vertices"),
                ));
            }
            let parent = bone["parent"]
                .as_str()
                .filter(|p| !p.is_empty())
                .map(String::from);
            bones.push(RigBone {
                name: name.clone(),
                parent,
                head_vertices,
            });
        }
        Ok(bones)
    }

    /// `weights.cmu_mb.json`: per bone, (vertex, weight) pairs.
    pub fn skin_weights(&mut self) -> Result<HashMap<String, Vec<(usize, f32)>>> {
        let json = self.read_json("rigs/standard/weights.cmu_mb.json")?;
        let w = json["weights"]
            .as_object()
            .ok_or_else(|| Error::parse(&self.path, 0, "weights: no `weights`"))?;
        Ok(w.iter()
            .map(|(bone, list)| {
                let pairs = list
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .filter_map(|p| Some((p[0].as_u64()? as usize, p[1].as_f64()? as f32)))
                            .collect()
                    })
                    .unwrap_or_default();
                (bone.clone(), pairs)
            })
            .collect())
    }

    /// A macrodetails target (`macrodetails/…`, without `.target.gz`), cached: sparse
    /// per-vertex offsets in metres. Missing targets are an error.
    pub fn target(&mut self, name: &str) -> Result<&[(u32, Vec3)]> {
        if !self.targets.contains_key(name) {
            let bytes = self.read_bytes(&format!("targets/macrodetails/{name}.target.gz"))?;
            let mut text = String::new();
            flate2::read::GzDecoder::new(&bytes[..])
                .read_to_string(&mut text)
                .map_err(|e| Error::parse(&self.path, 0, format!("{name}: {e}")))?;
            let mut offsets = Vec::new();
            for line in text.lines() {
                let w: Vec<&str> = line.split_whitespace().collect();
                if w.len() == 4 && !line.starts_with('#') {
                    let (Ok(i), Ok(x), Ok(y), Ok(z)) = (
                        w[0].parse::<u32>(),
                        w[1].parse::<f32>(),
                        w[2].parse::<f32>(),
                        w[3].parse::<f32>(),
                    ) else {
                        return Err(Error::parse(
                            &self.path,
                            0,
                            format!("{name}: bad line `{line}`"),
                        ));
                    };
                    offsets.push((i, Vec3::new(x, y, z) * 0.1));
                }
            }
            self.targets.insert(name.to_string(), offsets);
        }
        Ok(&self.targets[name])
    }
}

//! CMU Acclaim ASF (skeleton) + AMC (motion) import. Y-up; lengths in `:units length`
//! (0.45 for CMU: one unit = 1/0.45 inch). A joint here is a bone's start point and turns
//! with that bone; the head bone's end is the top of the head.

use crate::motion::{MotionClip, SourceFormat};
use crate::retarget::{map_by_name, retarget, SourceMotion};
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};

const INCH: f32 = 0.0254;

#[derive(Clone, Debug)]
pub struct AsfBone {
    pub name: String,
    pub parent: Option<usize>,
    pub direction: Vec3,
    pub length: f32,
    /// Bone frame C (from `axis`), so that L = C · M · C⁻¹.
    pub axis: Quat,
    /// Degrees of freedom in file order: 0..3 = rx ry rz, 3..6 = tx ty tz.
    pub dof: Vec<usize>,
}

#[derive(Clone, Debug)]
pub struct Asf {
    /// Index 0 is the root.
    pub bones: Vec<AsfBone>,
    /// Metres per length unit.
    pub scale: f32,
    pub degrees: bool,
}

fn euler_xyz(rx: f32, ry: f32, rz: f32) -> Quat {
    // Acclaim applies X, then Y, then Z (static axes): M = Rz · Ry · Rx.
    Quat::from_rotation_z(rz) * Quat::from_rotation_y(ry) * Quat::from_rotation_x(rx)
}

fn euler_in_order(values: [f32; 3], order: &str) -> Quat {
    // `axis ... XYZ` style orders, applied left to right as static rotations.
    let mut q = Quat::IDENTITY;
    for c in order.chars() {
        let r = match c.to_ascii_uppercase() {
            'X' => Quat::from_rotation_x(values[0]),
            'Y' => Quat::from_rotation_y(values[1]),
            'Z' => Quat::from_rotation_z(values[2]),
            _ => Quat::IDENTITY,
        };
        q = r * q;
    }
    q
}

fn num(path: &Path, line: usize, w: &str) -> Result<f32> {
    match w.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Error::parse(
            path,
            line,
            format!("`{w}` is not a finite number"),
        )),
    }
}

pub fn parse_asf(path: &Path, text: &str) -> Result<Asf> {
    let mut scale = INCH / 0.45;
    let mut degrees = true;
    let mut bones = vec![AsfBone {
        name: "root".into(),
        parent: None,
        direction: Vec3::ZERO,
        length: 0.0,
        axis: Quat::IDENTITY,
        dof: vec![3, 4, 5, 0, 1, 2],
    }];
    let mut section = String::new();
    let mut current: Option<AsfBone> = None;
    let mut hierarchy: Vec<(usize, String, Vec<String>)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        if let Some(s) = words[0].strip_prefix(':') {
            section = s.to_ascii_lowercase();
            continue;
        }
        match section.as_str() {
            "units" => match words[0] {
                "length" if words.len() > 1 => scale = INCH / num(path, line_no, words[1])?,
                "angle" if words.len() > 1 => degrees = words[1].eq_ignore_ascii_case("deg"),
                _ => {}
            },
            "root" if words[0] == "order" => {
                let mut dof = Vec::new();
                for w in &words[1..] {
                    dof.push(match w.to_ascii_lowercase().as_str() {
                        "rx" => 0,
                        "ry" => 1,
                        "rz" => 2,
                        "tx" => 3,
                        "ty" => 4,
                        "tz" => 5,
                        other => {
                            return Err(Error::parse(
                                path,
                                line_no,
                                format!("unknown root order `{other}`"),
                            ))
                        }
                    });
                }
                bones[0].dof = dof;
            }
            "bonedata" => match words[0] {
                "begin" => {
                    current = Some(AsfBone {
                        name: String::new(),
                        parent: None,
                        direction: Vec3::Y,
                        length: 0.0,
                        axis: Quat::IDENTITY,
                        dof: Vec::new(),
                    })
                }
                "end" => match current.take() {
                    Some(b) if !b.name.is_empty() => bones.push(b),
                    _ => return Err(Error::parse(path, line_no, "bone without a name")),
                },
                key => {
                    let b = current.as_mut().ok_or_else(|| {
                        Error::parse(path, line_no, format!("`{key}` outside begin/end"))
                    })?;
                    match key {
                        "name" if words.len() > 1 => b.name = words[1].to_string(),
                        "direction" if words.len() >= 4 => {
                            b.direction = Vec3::new(
                                num(path, line_no, words[1])?,
                                num(path, line_no, words[2])?,
                                num(path, line_no, words[3])?,
                            )
                        }
                        "length" if words.len() > 1 => b.length = num(path, line_no, words[1])?,
                        "axis" if words.len() >= 4 => {
                            let k = if degrees {
                                std::f32::consts::PI / 180.0
                            } else {
                                1.0
                            };
                            let v = [
                                num(path, line_no, words[1])? * k,
                                num(path, line_no, words[2])? * k,
                                num(path, line_no, words[3])? * k,
                            ];
                            b.axis = euler_in_order(v, words.get(4).copied().unwrap_or("XYZ"));
                        }
                        "dof" => {
                            for w in &words[1..] {
                                b.dof.push(match w.to_ascii_lowercase().as_str() {
                                    "rx" => 0,
                                    "ry" => 1,
                                    "rz" => 2,
                                    "tx" | "ty" | "tz" | "l" => 6, // translation/stretch: ignored
                                    other => {
                                        return Err(Error::parse(
                                            path,
                                            line_no,
                                            format!("unknown dof `{other}`"),
                                        ))
                                    }
                                });
                            }
                        }
                        _ => {}
                    }
                }
            },
            "hierarchy" => match words[0] {
                "begin" | "end" => {}
                parent => hierarchy.push((
                    line_no,
                    parent.to_string(),
                    words[1..].iter().map(|s| s.to_string()).collect(),
                )),
            },
            _ => {}
        }
    }
    if current.is_some() {
        return Err(Error::parse(
            path,
            0,
            "bone data ends inside a begin/end block (truncated?)",
        ));
    }
    let index: HashMap<String, usize> = bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.clone(), i))
        .collect();
    for (line, parent, children) in hierarchy {
        let p = *index.get(&parent).ok_or_else(|| {
            Error::parse(
                path,
                line,
                format!("hierarchy names unknown bone `{parent}`"),
            )
        })?;
        for c in children {
            let ci = *index.get(&c).ok_or_else(|| {
                Error::parse(path, line, format!("hierarchy names unknown bone `{c}`"))
            })?;
            bones[ci].parent = Some(p);
        }
    }
    if bones.len() < 2 || bones.iter().skip(1).any(|b| b.parent.is_none()) {
        let orphans: Vec<&str> = bones
            .iter()
            .skip(1)
            .filter(|b| b.parent.is_none())
            .map(|b| b.name.as_str())
            .collect();
        return Err(Error::parse(
            path,
            0,
            format!(
                "bones without a parent in :hierarchy: {}",
                orphans.join(", ")
            ),
        ));
    }
    Ok(Asf {
        bones,
        scale,
        degrees,
    })
}

/// AMC frames: per bone, the values of its dofs in file order.
pub fn parse_amc(path: &Path, text: &str, asf: &Asf) -> Result<Vec<Vec<Vec<f32>>>> {
    let index: HashMap<&str, usize> = asf
        .bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.as_str(), i))
        .collect();
    let mut frames: Vec<Vec<Vec<f32>>> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(':') {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.len() == 1 && words[0].parse::<u64>().is_ok() {
            frames.push(vec![Vec::new(); asf.bones.len()]);
            continue;
        }
        let frame = frames.last_mut().ok_or_else(|| {
            Error::parse(path, line_no, "bone values before the first frame number")
        })?;
        let b = *index
            .get(words[0])
            .ok_or_else(|| Error::parse(path, line_no, format!("unknown bone `{}`", words[0])))?;
        let expected = asf.bones[b].dof.len();
        if words.len() - 1 != expected {
            return Err(Error::parse(
                path,
                line_no,
                format!(
                    "bone {} has {} values, its dof declares {expected}",
                    words[0],
                    words.len() - 1
                ),
            ));
        }
        frame[b] = words[1..]
            .iter()
            .map(|w| num(path, line_no, w))
            .collect::<Result<_>>()?;
    }
    if frames.is_empty() {
        return Err(Error::parse(path, 0, "no frames"));
    }
    // A last frame cut short (missing bones) is a truncated file.
    let last = frames.len();
    for (n, f) in frames.iter().enumerate() {
        for (b, bone) in asf.bones.iter().enumerate() {
            if !bone.dof.is_empty() && f[b].is_empty() {
                return Err(Error::parse(
                    path,
                    0,
                    format!(
                        "frame {} of {last} has no values for bone {} (truncated?)",
                        n + 1,
                        bone.name
                    ),
                ));
            }
        }
    }
    Ok(frames)
}

impl Asf {
    /// Global poses of the joints (bone starts) for one frame, or the rest pose for `None`.
    fn pose(&self, values: Option<&[Vec<f32>]>) -> Vec<RigidPose> {
        let k = if self.degrees {
            std::f32::consts::PI / 180.0
        } else {
            1.0
        };
        let n = self.bones.len();
        let mut rot = vec![Quat::IDENTITY; n];
        let mut start = vec![Vec3::ZERO; n];
        let mut end = vec![Vec3::ZERO; n];
        for (b, bone) in self.bones.iter().enumerate() {
            let mut r = [0.0f32; 3];
            let mut t = Vec3::ZERO;
            if let Some(v) = values {
                for (slot, &d) in bone.dof.iter().enumerate() {
                    let x = v[b].get(slot).copied().unwrap_or(0.0);
                    match d {
                        0..=2 => r[d] = x * k,
                        3..=5 => t[d - 3] = x,
                        _ => {}
                    }
                }
            }
            let local = bone.axis * euler_xyz(r[0], r[1], r[2]) * bone.axis.inverse();
            match bone.parent {
                None => {
                    rot[b] = local;
                    start[b] = t * self.scale;
                    end[b] = start[b];
                }
                Some(p) => {
                    rot[b] = (rot[p] * local).normalize();
                    start[b] = end[p];
                    end[b] = start[b]
                        + rot[b] * (bone.direction.normalize_or_zero() * bone.length * self.scale);
                }
            }
        }
        (0..n).map(|b| RigidPose::new(start[b], rot[b])).collect()
    }

    fn head_top(&self) -> Option<Vec3> {
        let rest = self.pose(None);
        let b = self.bones.iter().position(|b| b.name == "head")?;
        let bone = &self.bones[b];
        Some(rest[b].position + bone.direction.normalize_or_zero() * bone.length * self.scale)
    }
}

/// The `.asf` for an `.amc`: `SS.asf` for `SS_TT.amc`, else the only `.asf` in the folder.
pub fn skeleton_path_for(amc: &Path) -> Result<PathBuf> {
    let dir = amc.parent().unwrap_or(Path::new("."));
    let stem = amc
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Some((subject, _)) = stem.split_once('_') {
        let p = dir.join(format!("{subject}.asf"));
        if p.is_file() {
            return Ok(p);
        }
    }
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let asfs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("asf")))
        .collect();
    match asfs.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(Error::Invalid(format!(
            "{}: no .asf skeleton beside it",
            amc.display()
        ))),
        _ => Err(Error::Invalid(format!(
            "{}: several .asf files beside it and none named after the subject",
            amc.display()
        ))),
    }
}

pub fn load(path: &Path) -> Result<MotionClip> {
    let asf_path = skeleton_path_for(path)?;
    let asf_text = std::fs::read_to_string(&asf_path).map_err(|e| Error::io(&asf_path, e))?;
    let asf = parse_asf(&asf_path, &asf_text)?;
    let amc_text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let frames = parse_amc(path, &amc_text, &asf)?;
    let names: Vec<String> = asf.bones.iter().map(|b| b.name.clone()).collect();
    let attach = map_by_name(&names).map_err(|e| Error::parse(&asf_path, 0, e))?;
    let source = SourceMotion {
        names,
        fps: 120.0,
        rest: asf.pose(None),
        frames: frames.iter().map(|f| asf.pose(Some(f))).collect(),
        head_top: asf.head_top(),
    };
    let r = retarget(&source, &attach).map_err(|e| Error::parse(path, 0, e.to_string()))?;
    MotionClip::from_retargeted(r, SourceFormat::AsfAmc, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASF: &str = ":version 1.10
:units
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
:bonedata
  begin
     id 1
     name lfemur
     direction 0 -1 0
     length 10
     axis 0 0 20  XYZ
    dof rx ry rz
  end
:hierarchy
  begin
    root lfemur
  end
";

    #[test]
    fn parses_and_poses_a_bone() {
        let p = Path::new("t.asf");
        let asf = parse_asf(p, ASF).unwrap();
        assert_eq!(asf.bones.len(), 2);
        assert!((asf.scale - 0.0254 / 0.45).abs() < 1e-7);
        let amc = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 17.7165 0 0 0 0\nlfemur 90 0 0\n";
        let frames = parse_amc(Path::new("t.amc"), amc, &asf).unwrap();
        let pose = asf.pose(Some(&frames[0]));
        assert!((pose[0].position.y - 1.0).abs() < 1e-3); // 17.7165 × 0.0254 / 0.45 = 1 m
                                                          // rx 90° in a bone frame rolled 20° about Z still swings the leg forward/backward.
        let leg = pose[1].rotation * Vec3::NEG_Y;
        assert!(leg.y.abs() < 0.35 && leg.z.abs() > 0.9, "{leg}");
    }

    #[test]
    fn malformed_amc_is_a_clear_error() {
        let asf = parse_asf(Path::new("t.asf"), ASF).unwrap();
        let p = Path::new("t.amc");
        let e = parse_amc(p, "1\nroot 0 0 0 0 0 0\nlfemur 1 2\n", &asf)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.amc:3") && e.contains("2 values"), "{e}");
        let e = parse_amc(p, "1\nroot 0 0 0 0 0 0\nlfemur 1 2 z\n", &asf)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`z`"), "{e}");
        let e = parse_amc(
            p,
            "1\nroot 0 0 0 0 0 0\nlfemur 1 2 3\n2\nroot 0 0 0 0 0 0\n",
            &asf,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = parse_amc(p, "1\nknee 0\n", &asf).unwrap_err().to_string();
        assert!(e.contains("unknown bone `knee`"), "{e}");
        let e = parse_asf(
            Path::new("t.asf"),
            &ASF.replace("root lfemur", "root lfemur ltibia"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("ltibia"), "{e}");
    }
}

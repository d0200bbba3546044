//! DeepMimic motion import (`humanoid3d_*.txt`, the same files PyPI `pybullet` ships under
//! `pybullet_data/data/motions/`). Each frame: `[dt, root pos(3), root quat(4, wxyz), then per
//! joint quat(4, wxyz) or a 1-DoF angle]` for DeepMimic's 15-link humanoid (Y up, metres,
//! facing +X, right side towards +Z, rest pose standing with the arms down).

use crate::motion::{MotionClip, SourceFormat};
use crate::retarget::{retarget, Attach, SourceMotion};
use crate::{Error, Result};
use std::path::Path;
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::skeleton::NUM_JOINTS;

#[derive(Clone, Copy)]
enum Dof {
    Spherical,
    /// Revolute about the joint's Z axis.
    Revolute,
    Fixed,
}

/// DeepMimic `data/characters/humanoid3d.txt`: name, parent, attach offset, joint type.
const JOINTS: [(&str, Option<usize>, [f32; 3], Dof); 15] = [
    ("root", None, [0.0, 0.0, 0.0], Dof::Fixed),
    ("chest", Some(0), [0.0, 0.236151, 0.0], Dof::Spherical),
    ("neck", Some(1), [0.0, 0.223894, 0.0], Dof::Spherical),
    ("right_hip", Some(0), [0.0, 0.0, 0.084887], Dof::Spherical),
    ("right_knee", Some(3), [0.0, -0.421546, 0.0], Dof::Revolute),
    ("right_ankle", Some(4), [0.0, -0.40987, 0.0], Dof::Spherical),
    (
        "right_shoulder",
        Some(1),
        [-0.02405, 0.2435, 0.18311],
        Dof::Spherical,
    ),
    ("right_elbow", Some(6), [0.0, -0.274788, 0.0], Dof::Revolute),
    ("right_wrist", Some(7), [0.0, -0.258947, 0.0], Dof::Fixed),
    ("left_hip", Some(0), [0.0, 0.0, -0.084887], Dof::Spherical),
    ("left_knee", Some(9), [0.0, -0.421546, 0.0], Dof::Revolute),
    ("left_ankle", Some(10), [0.0, -0.40987, 0.0], Dof::Spherical),
    (
        "left_shoulder",
        Some(1),
        [-0.02405, 0.2435, -0.18311],
        Dof::Spherical,
    ),
    ("left_elbow", Some(12), [0.0, -0.274788, 0.0], Dof::Revolute),
    ("left_wrist", Some(13), [0.0, -0.258947, 0.0], Dof::Fixed),
];

/// Values per frame: dt + root pos + root quat + 8 spherical × 4 + 4 revolute × 1.
pub const FRAME_VALUES: usize = 44;

/// The head sphere's centre is 0.175 m above the neck joint, its diameter 0.205 m.
const HEAD_TOP_ABOVE_NECK: f32 = 0.175 + 0.1025;

/// Canonical joints on the DeepMimic body. Joints it lacks sit at fixed offsets: the spine
/// split between root, chest and neck, collars inboard of the shoulders, the toe ball in the
/// foot box (centre 0.045 m forward of the ankle, 0.177 m long), the head joint at the skull base.
fn attachment() -> [Attach; NUM_JOINTS] {
    use Attach::{Joint as J, Offset as O};
    let o = |joint: usize, x: f32, y: f32, z: f32| O {
        joint,
        rest_offset: Vec3::new(x, y, z),
    };
    [
        J(0),
        J(9),
        J(3),
        o(0, 0.0, 0.11, 0.0),
        J(10),
        J(4),
        J(1),
        J(11),
        J(5),
        o(1, 0.0, 0.07, 0.0),
        o(11, 0.11, -0.04, 0.0),
        o(5, 0.11, -0.04, 0.0),
        J(2),
        o(1, -0.024, 0.21, -0.07),
        o(1, -0.024, 0.21, 0.07),
        o(2, 0.0, 0.10, 0.0),
        J(12),
        J(6),
        J(13),
        J(7),
        J(14),
        J(8),
    ]
}

fn wxyz(v: &[f64]) -> Quat {
    Quat::from_xyzw(v[1] as f32, v[2] as f32, v[3] as f32, v[0] as f32).normalize()
}

fn pose(values: Option<&[f64]>) -> Vec<RigidPose> {
    let mut out: Vec<RigidPose> = Vec::with_capacity(JOINTS.len());
    let mut cursor = 8;
    for (_, parent, offset, dof) in JOINTS.iter() {
        let local = match (values, dof) {
            (Some(v), Dof::Spherical) => {
                cursor += 4;
                wxyz(&v[cursor - 4..cursor])
            }
            (Some(v), Dof::Revolute) => {
                cursor += 1;
                Quat::from_rotation_z(v[cursor - 1] as f32)
            }
            _ => Quat::IDENTITY,
        };
        out.push(match parent {
            None => match values {
                Some(v) => RigidPose::new(
                    Vec3::new(v[1] as f32, v[2] as f32, v[3] as f32),
                    wxyz(&v[4..8]),
                ),
                None => RigidPose::new(Vec3::new(0.0, 0.9, 0.0), Quat::IDENTITY),
            },
            Some(p) => {
                let parent = out[*p];
                RigidPose::new(
                    parent.position + parent.rotation * Vec3::from_array(*offset),
                    (parent.rotation * local).normalize(),
                )
            }
        });
    }
    out
}

pub fn parse(path: &Path, text: &str) -> Result<Vec<Vec<f64>>> {
    let json: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| Error::parse(path, e.line(), format!("not valid JSON: {e}")))?;
    let frames = json
        .get("Frames")
        .and_then(|f| f.as_array())
        .ok_or_else(|| Error::parse(path, 0, "no `Frames` array"))?;
    if frames.is_empty() {
        return Err(Error::parse(path, 0, "`Frames` is empty"));
    }
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let row = f
                .as_array()
                .ok_or_else(|| Error::parse(path, 0, format!("frame {i} is not an array")))?;
            if row.len() != FRAME_VALUES {
                return Err(Error::parse(
                    path,
                    0,
                    format!(
                        "frame {i} has {} values, the humanoid3d layout has {FRAME_VALUES}",
                        row.len()
                    ),
                ));
            }
            row.iter()
                .enumerate()
                .map(|(k, v)| {
                    v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                        Error::parse(
                            path,
                            0,
                            format!("frame {i} value {k} is not a finite number"),
                        )
                    })
                })
                .collect()
        })
        .collect()
}

pub fn load(path: &Path) -> Result<MotionClip> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let frames = parse(path, &text)?;
    let dt = frames[0][0];
    if !(dt > 1e-4 && dt < 1.0) {
        return Err(Error::parse(
            path,
            0,
            format!("frame duration {dt} s is out of range"),
        ));
    }
    let rest = pose(None);
    let neck = rest[2];
    let source = SourceMotion {
        names: JOINTS.iter().map(|j| j.0.to_string()).collect(),
        fps: (1.0 / dt) as f32,
        head_top: Some(neck.position + Vec3::new(0.0, HEAD_TOP_ABOVE_NECK, 0.0)),
        rest,
        frames: frames.iter().map(|f| pose(Some(f))).collect(),
    };
    let r = retarget(&source, &attachment()).map_err(|e| Error::parse(path, 0, e.to_string()))?;
    MotionClip::from_retargeted(r, SourceFormat::DeepMimic, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_files_are_clear_errors() {
        let p = Path::new("humanoid3d_x.txt");
        assert!(parse(p, "{\"Frames\": [[1, 2]]}")
            .unwrap_err()
            .to_string()
            .contains("2 values"));
        assert!(parse(p, "{\"Frames\": []}")
            .unwrap_err()
            .to_string()
            .contains("empty"));
        assert!(parse(p, "{\"Frames\": [[")
            .unwrap_err()
            .to_string()
            .contains("JSON"));
        let mut row = vec!["0.1"; FRAME_VALUES];
        row[7] = "\"a\"";
        let text = format!("{{\"Frames\": [[{}]]}}", row.join(","));
        assert!(parse(p, &text).unwrap_err().to_string().contains("value 7"));
    }
}

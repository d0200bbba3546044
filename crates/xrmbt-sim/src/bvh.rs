//! BVH import: any humanoid rig whose limbs and head map by name (CMU's MotionBuilder-,
//! 3dsMax- and Daz-friendly conversions, Mixamo, the iClone CC3 rig, …), with any number of
//! spine and neck joints and with or without toe joints ([`map_humanoid`]). Units and up axis
//! are detected from the rest pose; for iClone CC3 files the prepended first frame is the
//! T-pose rest and is dropped, and so are the Daz conversion's prepended T-pose frames.

use crate::motion::{MotionClip, SourceFormat};
use crate::retarget::{
    map_by_name, map_humanoid, match_names, retarget, Attach, Rig, SourceMotion,
};
use crate::{Error, Result};
use std::path::Path;
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::skeleton::{Joint, NUM_JOINTS};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Channel {
    Pos(usize),
    Rot(usize),
}

#[derive(Clone, Debug)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: Vec3,
    channels: Vec<Channel>,
    /// First channel's column in a frame line.
    column: usize,
    /// Offset of an `End Site` directly below this joint.
    pub end_site: Option<Vec3>,
}

#[derive(Clone, Debug)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    pub frame_time: f32,
    /// Channel values, `frames × channels`.
    pub values: Vec<Vec<f32>>,
}

struct Tokens<'a> {
    path: &'a Path,
    items: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let items = text
            .lines()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |w| (i + 1, w)))
            .collect();
        Self {
            path,
            items,
            pos: 0,
        }
    }

    fn line(&self) -> usize {
        self.items
            .get(self.pos.min(self.items.len().saturating_sub(1)))
            .map_or(0, |t| t.0)
    }

    fn next(&mut self, what: &str) -> Result<&'a str> {
        let t = self.items.get(self.pos).ok_or_else(|| {
            Error::parse(
                self.path,
                self.line(),
                format!("file ends where {what} was expected (truncated?)"),
            )
        })?;
        self.pos += 1;
        Ok(t.1)
    }

    fn expect(&mut self, word: &str) -> Result<()> {
        let line = self.line();
        let got = self.next(word)?;
        if got.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            Err(Error::parse(
                self.path,
                line,
                format!("expected `{word}`, found `{got}`"),
            ))
        }
    }

    /// `OFFSET x y z`.
    fn offset(&mut self) -> Result<Vec3> {
        self.expect("OFFSET")?;
        Ok(Vec3::new(
            self.number("OFFSET x")?,
            self.number("OFFSET y")?,
            self.number("OFFSET z")?,
        ))
    }

    fn number(&mut self, what: &str) -> Result<f32> {
        let line = self.line();
        let w = self.next(what)?;
        match w.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Error::parse(
                self.path,
                line,
                format!("{what}: `{w}` is not a finite number"),
            )),
        }
    }
}

/// A BVH file's hierarchy and motion as written (`path` only names the file in errors, which
/// give its line).
pub fn parse(path: &Path, text: &str) -> Result<Bvh> {
    let mut t = Tokens::new(path, text);
    t.expect("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new(); // joint index, or None for an End Site
    let mut columns = 0usize;
    loop {
        let line = t.line();
        let word = t.next("a joint or MOTION")?;
        match word.to_ascii_uppercase().as_str() {
            "ROOT" | "JOINT" => {
                let name = t.next("joint name")?.to_string();
                if word.eq_ignore_ascii_case("ROOT") != stack.is_empty() {
                    return Err(Error::parse(
                        path,
                        line,
                        "ROOT must be the outermost joint, and only once",
                    ));
                }
                let parent = stack.last().copied().flatten();
                t.expect("{")?;
                let offset = t.offset()?;
                t.expect("CHANNELS")?;
                let cline = t.line();
                let n = t.number("channel count")?;
                if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                    return Err(Error::parse(
                        path,
                        cline,
                        format!("joint {name}: {n} channels (0–6 expected)"),
                    ));
                }
                let mut channels = Vec::new();
                for _ in 0..n as usize {
                    let c = t.next("channel name")?;
                    channels.push(match c.to_ascii_lowercase().as_str() {
                        "xposition" => Channel::Pos(0),
                        "yposition" => Channel::Pos(1),
                        "zposition" => Channel::Pos(2),
                        "xrotation" => Channel::Rot(0),
                        "yrotation" => Channel::Rot(1),
                        "zrotation" => Channel::Rot(2),
                        _ => {
                            return Err(Error::parse(
                                path,
                                cline,
                                format!("joint {name}: unknown channel `{c}`"),
                            ))
                        }
                    });
                }
                joints.push(BvhJoint {
                    name,
                    parent,
                    offset,
                    column: columns,
                    channels,
                    end_site: None,
                });
                columns += n as usize;
                stack.push(Some(joints.len() - 1));
            }
            "END" => {
                t.expect("Site")?;
                t.expect("{")?;
                let offset = t.offset()?;
                t.expect("}")?;
                match stack.last().copied().flatten() {
                    Some(j) => joints[j].end_site = Some(offset),
                    None => return Err(Error::parse(path, line, "End Site outside a joint")),
                }
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(Error::parse(path, line, "unbalanced `}`"));
                }
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(Error::parse(
                        path,
                        line,
                        "MOTION before the hierarchy was closed",
                    ));
                }
                break;
            }
            other => {
                return Err(Error::parse(
                    path,
                    line,
                    format!("unexpected `{other}` in the hierarchy"),
                ))
            }
        }
    }
    if joints.is_empty() {
        return Err(Error::parse(path, 0, "no joints in the hierarchy"));
    }
    t.expect("Frames:")?;
    let fline = t.line();
    let frames = t.number("frame count")?;
    if frames < 1.0 || frames.fract() != 0.0 {
        return Err(Error::parse(
            path,
            fline,
            format!("frame count {frames} must be a positive integer"),
        ));
    }
    t.expect("Frame")?;
    t.expect("Time:")?;
    let tline = t.line();
    let frame_time = t.number("frame time")?;
    if frame_time <= 0.0 {
        return Err(Error::parse(
            path,
            tline,
            format!("frame time {frame_time} must be positive"),
        ));
    }
    // Frame lines: one per frame, exactly `columns` numbers each.
    let first_line = t.items.get(t.pos).map_or(usize::MAX, |x| x.0);
    let mut values = Vec::with_capacity(frames as usize);
    for (i, line) in text.lines().enumerate().skip(first_line.saturating_sub(1)) {
        if line.trim().is_empty() {
            continue;
        }
        let mut row = Vec::with_capacity(columns);
        for w in line.split_whitespace() {
            match w.parse::<f32>() {
                Ok(v) if v.is_finite() => row.push(v),
                _ => {
                    return Err(Error::parse(
                        path,
                        i + 1,
                        format!("`{w}` is not a finite number"),
                    ))
                }
            }
        }
        if row.len() != columns {
            return Err(Error::parse(
                path,
                i + 1,
                format!(
                    "frame has {} values, the hierarchy declares {columns} channels",
                    row.len()
                ),
            ));
        }
        values.push(row);
    }
    if values.len() != frames as usize {
        return Err(Error::parse(
            path,
            0,
            format!(
                "header says {frames} frames but the file has {} (truncated?)",
                values.len()
            ),
        ));
    }
    Ok(Bvh {
        joints,
        frame_time,
        values,
    })
}

impl BvhJoint {
    /// The joint's rotation from its channels in one frame (identity: its rest).
    fn channel_rotation(&self, row: &[f32]) -> Quat {
        let mut rot = Quat::IDENTITY;
        for (k, c) in self.channels.iter().enumerate() {
            if let Channel::Rot(axis) = *c {
                let a = row[self.column + k].to_radians();
                rot *= match axis {
                    0 => Quat::from_rotation_x(a),
                    1 => Quat::from_rotation_y(a),
                    _ => Quat::from_rotation_z(a),
                };
            }
        }
        rot
    }
}

impl Bvh {
    /// How many leading frames were added to the capture, not captured: a first frame at the
    /// rest pose (every joint below the root within [`PREPENDED_REST_DEGREES`] of it) from
    /// which the motion jumps (some joint turns more than [`PREPENDED_JUMP_DEGREES`] to the
    /// next frame), and a frame after it blended from it that jumps again — the Daz-friendly
    /// conversion prepends both (its wrists then move 30 cm in a frame). A capture that merely
    /// starts in a T-pose keeps its frames.
    fn prepended_frames(&self) -> usize {
        let below_root = || self.joints.iter().filter(|j| j.parent.is_some());
        let jumps = |a: &[f32], b: &[f32]| {
            below_root().any(|j| {
                let turn = j.channel_rotation(a).angle_between(j.channel_rotation(b));
                turn.to_degrees() > PREPENDED_JUMP_DEGREES
            })
        };
        let v = &self.values;
        if v.len() < 3 {
            return 0;
        }
        let at_rest = below_root().all(|j| {
            j.channel_rotation(&v[0])
                .angle_between(Quat::IDENTITY)
                .to_degrees()
                < PREPENDED_REST_DEGREES
        });
        if !at_rest || !jumps(&v[0], &v[1]) {
            0
        } else if jumps(&v[1], &v[2]) {
            2
        } else {
            1
        }
    }

    /// Global poses of all joints for one frame of channel values, in file units and axes.
    fn pose(&self, row: Option<&[f32]>) -> Vec<RigidPose> {
        let mut out: Vec<RigidPose> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let mut pos = j.offset;
            let mut rot = Quat::IDENTITY;
            if let Some(row) = row {
                for (k, c) in j.channels.iter().enumerate() {
                    if let Channel::Pos(axis) = *c {
                        pos[axis] = row[j.column + k];
                    }
                }
                rot = j.channel_rotation(row);
            }
            out.push(match j.parent {
                Some(p) => {
                    let parent = out[p];
                    RigidPose::new(
                        parent.position + parent.rotation * pos,
                        (parent.rotation * rot).normalize(),
                    )
                }
                None => RigidPose::new(pos, rot),
            });
        }
        out
    }
}

/// Metres per file unit: the candidate that makes head-to-ankle closest to an adult's 1.45 m.
fn detect_scale(extent: f32) -> f32 {
    const CANDIDATES: [f32; 6] = [1.0, 0.1, 0.01, 0.001, 0.0254, 0.0254 / 0.45];
    *CANDIDATES
        .iter()
        .min_by(|a, b| {
            let ea = ((extent * **a) / 1.45).ln().abs();
            let eb = ((extent * **b) / 1.45).ln().abs();
            ea.total_cmp(&eb)
        })
        .expect("non-empty")
}

/// Rotation taking the file's up axis (the dominant axis of ankle → head) to +Y.
fn detect_up(up: Vec3) -> Quat {
    let a = up.abs();
    if a.y >= a.x && a.y >= a.z {
        if up.y >= 0.0 {
            Quat::IDENTITY
        } else {
            Quat::from_rotation_x(std::f32::consts::PI)
        }
    } else if a.z >= a.x {
        // Z-up (3ds Max, iClone): (x, y, z) → (x, z, −y), or flipped for −Z.
        Quat::from_rotation_x(if up.z >= 0.0 {
            -std::f32::consts::FRAC_PI_2
        } else {
            std::f32::consts::FRAC_PI_2
        })
    } else {
        Quat::from_rotation_z(if up.x >= 0.0 {
            std::f32::consts::FRAC_PI_2
        } else {
            -std::f32::consts::FRAC_PI_2
        })
    }
}

/// A first frame within this of the hierarchy's rest pose at every joint may be a prepended
/// T-pose (the Daz-friendly conversion adds one; its joints sit within 11° of rest, where a
/// captured frame has its arms down, 70–90° from it).
const PREPENDED_REST_DEGREES: f32 = 20.0;
/// A joint turning more than this in one frame is not captured motion (from the Daz T-pose
/// frame the shoulders turn 45° and more to the next frame).
const PREPENDED_JUMP_DEGREES: f32 = 20.0;

/// Convert to a [`SourceMotion`] in Y-up metres with the canonical joint attachment.
pub fn to_source(path: &Path, bvh: &Bvh) -> Result<(SourceMotion, [Attach; NUM_JOINTS])> {
    let names: Vec<String> = bvh.joints.iter().map(|j| j.name.clone()).collect();
    let iclone = names.iter().any(|n| n.starts_with("CC_Base_"));
    if iclone && bvh.values.len() < 2 {
        return Err(Error::parse(
            path,
            0,
            "iClone file needs its T-pose frame and at least one motion frame",
        ));
    }
    let rest_raw = if iclone {
        bvh.pose(Some(&bvh.values[0]))
    } else {
        bvh.pose(None)
    };
    // Units and up axis from the head and ankles, found by name before the whole mapping.
    let named = match_names(&names);
    let [Some(head), Some(l_ankle), Some(r_ankle)] =
        [Joint::Head, Joint::LAnkle, Joint::RAnkle].map(|j| named[j.index()])
    else {
        return Err(Error::parse(path, 0, map_by_name(&names).unwrap_err()));
    };
    let ankles = (rest_raw[l_ankle].position + rest_raw[r_ankle].position) / 2.0;
    let up_vec = rest_raw[head].position - ankles;
    let scale = detect_scale(up_vec.length());
    let to_y_up = detect_up(up_vec);
    let convert = |pose: Vec<RigidPose>| -> Vec<RigidPose> {
        pose.into_iter()
            .map(|p| {
                RigidPose::new(
                    to_y_up * (p.position * scale),
                    (to_y_up * p.rotation).normalize(),
                )
            })
            .collect()
    };
    let end_site = |j: usize| {
        bvh.joints[j]
            .end_site
            .filter(|e| e.length() > 1e-6)
            .map(|e| {
                let r = rest_raw[j];
                to_y_up * ((r.position + r.rotation * e) * scale)
            })
    };
    let rest = convert(rest_raw.clone());
    let rest_positions: Vec<Vec3> = rest.iter().map(|p| p.position).collect();
    let parents: Vec<Option<usize>> = bvh.joints.iter().map(|j| j.parent).collect();
    let end_sites: Vec<Option<Vec3>> = (0..names.len()).map(end_site).collect();
    let attach = map_humanoid(&Rig {
        names: &names,
        parents: &parents,
        rest: &rest_positions,
        end_sites: &end_sites,
    })
    .map_err(|e| Error::parse(path, 0, e))?;
    let skip = if iclone { 1 } else { bvh.prepended_frames() };
    let frames = bvh.values[skip..]
        .iter()
        .map(|row| convert(bvh.pose(Some(row))))
        .collect();
    Ok((
        SourceMotion {
            names,
            fps: 1.0 / bvh.frame_time,
            rest,
            frames,
            head_top: end_site(head),
        },
        attach,
    ))
}

/// A BVH file as a clip on the canonical skeleton: parsed, its rig mapped onto the canonical
/// joints (`to_source`: `map_humanoid`, a converter's prepended frames dropped), retargeted.
pub fn load(path: &Path) -> Result<MotionClip> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let bvh = parse(path, &text)?;
    let (source, attach) = to_source(path, &bvh)?;
    let r = retarget(&source, &attach).map_err(|e| Error::parse(path, 0, e.to_string()))?;
    MotionClip::from_retargeted(r, SourceFormat::Bvh, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0083333
0 90 0 0 0 0 0 0 0
1 90 0 90 0 0 0 0 0
";

    #[test]
    fn parses_hierarchy_and_channels() {
        let bvh = parse(Path::new("tiny.bvh"), TINY).unwrap();
        assert_eq!(bvh.joints.len(), 2);
        assert_eq!(bvh.joints[1].parent, Some(0));
        assert_eq!(bvh.joints[1].end_site, Some(Vec3::new(0.0, 5.0, 0.0)));
        let p = bvh.pose(Some(&bvh.values[1]));
        // Root rolled 90° about Z: the spine's +Y offset points to −X.
        assert!((p[1].position - Vec3::new(-9.0, 90.0, 0.0)).length() < 1e-4);
    }

    #[test]
    fn malformed_files_are_clear_errors() {
        let p = Path::new("bad.bvh");
        let truncated = &TINY[..TINY.len() - 20];
        let e = parse(p, truncated).unwrap_err().to_string();
        assert!(e.contains("values") || e.contains("truncated"), "{e}");
        let e = parse(p, &TINY.replace("1 90 0 90", "1 90 x 90"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`x` is not a finite number") && e.contains("bad.bvh:20"),
            "{e}"
        );
        let e = parse(p, &TINY.replace("0 90 0 0 0 0 0 0 0", "0 90 0 0 0 0 0 0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("8 values") && e.contains("9 channels"), "{e}");
        let e = parse(p, &TINY.replace("CHANNELS 3", "CHANNELS 9"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("9 channels"), "{e}");
        let e = parse(p, &TINY[..60]).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        assert!(parse(p, "").is_err());
        // Joints that cannot be mapped are listed.
        let bvh = parse(p, TINY).unwrap();
        let e = to_source(p, &bvh).unwrap_err().to_string();
        assert!(e.contains("l_hip") && e.contains("Hips, Spine"), "{e}");
    }

    #[test]
    fn scale_and_up_axis_detection() {
        assert_eq!(detect_scale(150.0), 0.01);
        assert_eq!(detect_scale(1.5), 1.0);
        assert_eq!(detect_scale(57.0), 0.0254);
        let q = detect_up(Vec3::new(0.0, 0.0, 100.0));
        assert!((q * Vec3::Z - Vec3::Y).length() < 1e-6);
        assert!((q * Vec3::Y - Vec3::NEG_Z).length() < 1e-6);
    }
}

//! Retargeting any source skeleton onto the canonical 22 joints.
//!
//! Each importer produces a [`SourceMotion`]: global joint rotations and positions per frame
//! in Y-up metres plus a rest pose. Each canonical joint is attached to one source joint
//! (optionally at a fixed offset in that joint's frame, for joints the source lacks). With
//! G(t) the source joint's global rotation and S the swing that takes the canonical T-pose
//! bone direction onto the source's rest bone direction, the canonical global rotation is
//!
//! ```text
//! Gc(t) = G(t) · G(rest)⁻¹ · S
//! ```
//!
//! so identity means "the canonical T-pose" whatever the source's rest pose (T, A or arms
//! down) or joint-frame conventions are. Bone offsets are the source's rest offsets with the
//! parent's swing undone, so forward kinematics reproduces the source joint positions
//! wherever a canonical bone is rigid in the source.

use crate::{Error, Result};
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::rotation::rotation_between;
use xrmbt_core::skeleton::{Joint, Skeleton, NUM_JOINTS, PARENTS, PRIMARY_CHILD};

/// A source skeleton's motion in Y-up metres (any facing; retargeting turns it to face −Z).
#[derive(Clone, Debug)]
pub struct SourceMotion {
    pub names: Vec<String>,
    pub fps: f32,
    /// Rest pose: global rotation and position of every joint.
    pub rest: Vec<RigidPose>,
    /// `frames[t][j]`: global pose of joint j at frame t.
    pub frames: Vec<Vec<RigidPose>>,
    /// Top of the head in the rest pose, where the source knows it.
    pub head_top: Option<Vec3>,
}

/// Where a canonical joint sits on the source: on a joint, or at an offset expressed in
/// that joint's rest-world axes (for joints the source does not have).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attach {
    Joint(usize),
    Offset { joint: usize, rest_offset: Vec3 },
}

impl Attach {
    fn joint(&self) -> usize {
        match *self {
            Attach::Joint(j) | Attach::Offset { joint: j, .. } => j,
        }
    }

    fn local_offset(&self, motion: &SourceMotion) -> Vec3 {
        match *self {
            Attach::Joint(_) => Vec3::ZERO,
            Attach::Offset { joint, rest_offset } => {
                motion.rest[joint].rotation.inverse() * rest_offset
            }
        }
    }
}

/// Canonical joints, retargeted: what a [`crate::MotionClip`] is built from.
pub struct Retargeted {
    pub skeleton: Skeleton,
    pub head_top: Vec3,
    pub root: Vec<Vec3>,
    pub local: Vec<[Quat; NUM_JOINTS]>,
    pub fps: f32,
}

/// Candidate source names per canonical joint, after [`normalise_name`]. Earlier candidates
/// win; a source joint is used once, which resolves CMU's LowerBack/Spine/Spine1 against
/// Mixamo's Spine/Spine1/Spine2, and the MotionBuilder-friendly LeftShoulder (a clavicle)
/// against the 3dsMax-friendly LeftCollar + LeftShoulder (an upper arm).
#[rustfmt::skip]
const NAME_CANDIDATES: [&[&str]; NUM_JOINTS] = [
    &["hips", "hip", "pelvis", "root"],
    &["lfemur", "leftupleg", "lthigh", "leftthigh", "lefthip", "lhip", "lupleg"],
    &["rfemur", "rightupleg", "rthigh", "rightthigh", "righthip", "rhip", "rupleg"],
    &["lowerback", "waist", "spine", "abdomen"],
    &["ltibia", "leftleg", "lcalf", "leftknee", "lknee", "leftshin", "lshin", "leftlowerleg"],
    &["rtibia", "rightleg", "rcalf", "rightknee", "rknee", "rightshin", "rshin", "rightlowerleg"],
    &["upperback", "spine01", "spine", "spine1", "chest"],
    &["lfoot", "leftfoot", "leftankle", "lankle"],
    &["rfoot", "rightfoot", "rightankle", "rankle"],
    &["thorax", "spine02", "spine1", "spine2", "upperchest", "chest"],
    &["ltoes", "ltoebase", "lefttoebase", "lefttoe", "lefttoes", "ltoe"],
    &["rtoes", "rtoebase", "righttoebase", "righttoe", "righttoes", "rtoe"],
    &["lowerneck", "necktwist01", "neck", "neck1"],
    &["lclavicle", "leftclavicle", "lcollar", "leftcollar", "leftshoulder"],
    &["rclavicle", "rightclavicle", "rcollar", "rightcollar", "rightshoulder"],
    &["head"],
    &["lhumerus", "lupperarm", "leftarm", "leftupperarm", "lshoulder", "lshldr", "leftshoulder"],
    &["rhumerus", "rupperarm", "rightarm", "rightupperarm", "rshoulder", "rshldr", "rightshoulder"],
    &["lradius", "lforearm", "leftforearm", "leftelbow", "lelbow", "leftlowerarm"],
    &["rradius", "rforearm", "rightforearm", "rightelbow", "relbow", "rightlowerarm"],
    &["lwrist", "lhand", "lefthand", "leftwrist"],
    &["rwrist", "rhand", "righthand", "rightwrist"],
];

/// Lower-case, without rig prefixes (`CC_Base_`, `mixamorig:`, `Bip01 `) and separators.
pub fn normalise_name(name: &str) -> String {
    let lower = name.to_ascii_lowercase();
    let mut s = lower.as_str();
    for prefix in [
        "cc_base_",
        "mixamorig:",
        "mixamorig_",
        "mixamorig",
        "bip01_",
        "bip01 ",
        "bip001 ",
    ] {
        if let Some(rest) = s.strip_prefix(prefix) {
            s = rest;
        }
    }
    s.chars().filter(|c| c.is_ascii_alphanumeric()).collect()
}

/// Attach every canonical joint to a source joint by name; the error lists what is missing.
pub fn map_by_name(names: &[String]) -> std::result::Result<[Attach; NUM_JOINTS], String> {
    let normalised: Vec<String> = names.iter().map(|n| normalise_name(n)).collect();
    let mut used = vec![false; names.len()];
    let mut out = [None; NUM_JOINTS];
    for (j, candidates) in NAME_CANDIDATES.iter().enumerate() {
        'search: for cand in candidates.iter() {
            for (i, n) in normalised.iter().enumerate() {
                if !used[i] && n == cand {
                    used[i] = true;
                    out[j] = Some(Attach::Joint(i));
                    break 'search;
                }
            }
        }
    }
    let missing: Vec<&str> = (0..NUM_JOINTS)
        .filter(|&j| out[j].is_none())
        .map(|j| xrmbt_core::JOINT_NAMES[j])
        .collect();
    if missing.is_empty() {
        Ok(out.map(|a| a.expect("checked above")))
    } else {
        Err(format!(
            "cannot map canonical joints [{}] to any of the source joints [{}]",
            missing.join(", "),
            names.join(", ")
        ))
    }
}

/// Rotation about +Y that turns the rest pose to face −Z (left side towards −X).
fn facing_alignment(rest_pos: &[Vec3; NUM_JOINTS]) -> Quat {
    let left = (rest_pos[Joint::LHip.index()] - rest_pos[Joint::RHip.index()])
        + (rest_pos[Joint::LShoulder.index()] - rest_pos[Joint::RShoulder.index()]);
    let flat = Vec3::new(left.x, 0.0, left.z);
    if flat.length() < 1e-6 {
        return Quat::IDENTITY;
    }
    rotation_between(flat, Vec3::NEG_X)
}

pub fn retarget(motion: &SourceMotion, attach: &[Attach; NUM_JOINTS]) -> Result<Retargeted> {
    if motion.frames.is_empty() {
        return Err(Error::Invalid("motion has no frames".into()));
    }
    if !(motion.fps.is_finite() && motion.fps > 0.0) {
        return Err(Error::Invalid(format!("invalid frame rate {}", motion.fps)));
    }
    let n_src = motion.rest.len();
    if attach.iter().any(|a| a.joint() >= n_src) || motion.frames.iter().any(|f| f.len() != n_src) {
        return Err(Error::Invalid(
            "source frames and joint mapping disagree".into(),
        ));
    }
    let offsets: [Vec3; NUM_JOINTS] = std::array::from_fn(|j| attach[j].local_offset(motion));
    let place = |pose: &[RigidPose], j: usize| -> RigidPose {
        let p = pose[attach[j].joint()];
        RigidPose::new(p.position + p.rotation * offsets[j], p.rotation)
    };

    let rest: [RigidPose; NUM_JOINTS] = std::array::from_fn(|j| place(&motion.rest, j));
    let align = facing_alignment(&rest.map(|p| p.position));
    let rest_pos = rest.map(|p| align * p.position);
    let rest_rot = rest.map(|p| (align * p.rotation).normalize());

    // Swing from the canonical bone direction onto the source's rest bone direction.
    let directions = Skeleton::rest_directions();
    let mut swing = [Quat::IDENTITY; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        swing[j] = match (directions[j], PRIMARY_CHILD[j]) {
            (Some(d), Some(c)) => rotation_between(d, rest_pos[c] - rest_pos[j]),
            _ => swing[PARENTS[j].unwrap_or(0)],
        };
    }
    let mut skeleton = Skeleton {
        offsets: [Vec3::ZERO; NUM_JOINTS],
    };
    for j in 1..NUM_JOINTS {
        let parent = PARENTS[j].expect("non-root");
        skeleton.offsets[j] = swing[parent].inverse() * (rest_pos[j] - rest_pos[parent]);
    }
    let head = Joint::Head.index();
    let head_top = match motion.head_top {
        Some(top) => swing[head].inverse() * (align * top - rest_pos[head]),
        None => Vec3::new(0.0, 0.12, 0.0),
    };
    // Bring the source joint frames to canonical: Gc = G · G_rest⁻¹ · S.
    let to_canonical: [Quat; NUM_JOINTS] =
        std::array::from_fn(|j| rest_rot[j].inverse() * swing[j]);

    let mut root = Vec::with_capacity(motion.frames.len());
    let mut local = Vec::with_capacity(motion.frames.len());
    for frame in &motion.frames {
        let mut global = [Quat::IDENTITY; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let g = align * place(frame, j).rotation;
            global[j] = (g * to_canonical[j]).normalize();
        }
        let mut l = [Quat::IDENTITY; NUM_JOINTS];
        l[0] = global[0];
        for j in 1..NUM_JOINTS {
            l[j] = (global[PARENTS[j].expect("non-root")].inverse() * global[j]).normalize();
        }
        root.push(align * place(frame, 0).position);
        local.push(l);
    }
    let all_finite = root.iter().all(|r| r.is_finite())
        && local.iter().all(|f| f.iter().all(|q| q.is_finite()))
        && skeleton.is_finite();
    if !all_finite {
        return Err(Error::Invalid(
            "retargeting produced non-finite values".into(),
        ));
    }
    Ok(Retargeted {
        skeleton,
        head_top,
        root,
        local,
        fps: motion.fps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_for_the_common_rigs() {
        let cmu = "Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg RightFoot RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm LeftForeArm LeftHand RightShoulder RightArm RightForeArm RightHand";
        let names: Vec<String> = cmu.split(' ').map(String::from).collect();
        let map = map_by_name(&names).unwrap();
        let name_of = |j: usize| match map[j] {
            Attach::Joint(i) => names[i].as_str(),
            _ => unreachable!(),
        };
        assert_eq!(name_of(3), "LowerBack");
        assert_eq!(name_of(6), "Spine");
        assert_eq!(name_of(9), "Spine1");
        assert_eq!(name_of(12), "Neck");
        assert_eq!(name_of(13), "LeftShoulder");
        assert_eq!(name_of(16), "LeftArm");

        let mixamo = "mixamorig:Hips mixamorig:Spine mixamorig:Spine1 mixamorig:Spine2 mixamorig:Neck mixamorig:Head mixamorig:LeftShoulder mixamorig:LeftArm mixamorig:LeftForeArm mixamorig:LeftHand mixamorig:RightShoulder mixamorig:RightArm mixamorig:RightForeArm mixamorig:RightHand mixamorig:LeftUpLeg mixamorig:LeftLeg mixamorig:LeftFoot mixamorig:LeftToeBase mixamorig:RightUpLeg mixamorig:RightLeg mixamorig:RightFoot mixamorig:RightToeBase";
        let names: Vec<String> = mixamo.split(' ').map(String::from).collect();
        let map = map_by_name(&names).unwrap();
        assert_eq!(map[3], Attach::Joint(1));
        assert_eq!(map[6], Attach::Joint(2));
        assert_eq!(map[9], Attach::Joint(3));
    }

    #[test]
    fn unmappable_skeleton_lists_the_missing_joints() {
        let names: Vec<String> = ["Hips", "Spine", "Head", "Tail"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let err = map_by_name(&names).unwrap_err();
        assert!(
            err.contains("l_hip") && err.contains("r_wrist") && err.contains("Tail"),
            "{err}"
        );
        assert!(!err.contains("[pelvis"), "{err}");
    }

    /// A source made from the canonical skeleton itself in an arms-down rest pose and facing
    /// +Z retargets back to the same canonical motion.
    #[test]
    fn retargeting_recovers_a_known_motion_from_another_rest_pose_and_facing() {
        let skeleton = Skeleton::default();
        let turn = Quat::from_rotation_y(std::f32::consts::PI);
        // Arms-down rest: collars rotated so the arm hangs (−X → −Y for the left side).
        let mut rest_local = [Quat::IDENTITY; NUM_JOINTS];
        rest_local[13] = rotation_between(Vec3::NEG_X, Vec3::NEG_Y);
        rest_local[14] = rotation_between(Vec3::X, Vec3::NEG_Y);
        rest_local[0] = turn;
        let mut truth = [Quat::IDENTITY; NUM_JOINTS];
        truth[18] = Quat::from_rotation_y(-1.0);
        truth[5] = Quat::from_rotation_x(-0.8);
        truth[0] = Quat::from_rotation_y(0.4);
        // The source's pose is the canonical one turned by 180°. Its joint frames carry the
        // arms-down rest and an arbitrary per-joint axis convention (as a BVH's own axes
        // would): G(t) = turn · Gc(t) · frame, G_rest = turn · R_armsdown · frame.
        let rest_pose = skeleton.forward(Vec3::new(0.0, 1.0, 0.0), &rest_local);
        let mut truth_turned = truth;
        truth_turned[0] = turn * truth[0];
        let pose = skeleton.forward(Vec3::new(0.0, 1.0, 0.0), &truth_turned);
        let frame_of = |j: usize| Quat::from_rotation_z(0.1 * j as f32);
        let src = SourceMotion {
            names: xrmbt_core::JOINT_NAMES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            fps: 60.0,
            rest: (0..NUM_JOINTS)
                .map(|j| {
                    RigidPose::new(rest_pose.positions[j], rest_pose.rotations[j] * frame_of(j))
                })
                .collect(),
            frames: vec![(0..NUM_JOINTS)
                .map(|j| RigidPose::new(pose.positions[j], pose.rotations[j] * frame_of(j)))
                .collect()],
            head_top: None,
        };
        let attach: [Attach; NUM_JOINTS] = std::array::from_fn(Attach::Joint);
        let out = retarget(&src, &attach).unwrap();
        let got = out.skeleton.forward(out.root[0], &out.local[0]);
        let want = skeleton.forward(Vec3::new(0.0, 1.0, 0.0), &truth);
        for j in 0..NUM_JOINTS {
            assert!(
                (got.positions[j] - want.positions[j]).length() < 1e-4,
                "joint {j}"
            );
        }
        for (a, b) in out.skeleton.offsets.iter().zip(skeleton.offsets.iter()) {
            assert!((*a - *b).length() < 1e-4, "{a} vs {b}");
        }
    }
}

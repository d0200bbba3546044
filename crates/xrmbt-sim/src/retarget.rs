//! Retargeting any source skeleton onto the canonical 22 joints.
//!
//! Each importer produces a [`SourceMotion`]: global joint rotations and positions per frame
//! in Y-up metres plus a rest pose. Each canonical joint is attached to one source joint
//! (optionally at a fixed offset in that joint's frame, for joints the source lacks, or
//! sharing a source joint's rotation with the canonical joint below it, where the source's
//! spine has fewer joints: [`Attach::Blend`]). With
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
/// that joint's rest-world axes (for joints the source does not have). `Blend` is a joint
/// inserted into a chain the source has fewer joints in (a two-joint spine): it sits at
/// `rest_offset` from `joint` and takes the fraction `weight` of `joint`'s rotation relative
/// to `below` (the source joint of the canonical joint under it); the canonical joint above
/// takes the rest, so the chain's bend is distributed instead of put on one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attach {
    Joint(usize),
    Offset {
        joint: usize,
        rest_offset: Vec3,
    },
    Blend {
        joint: usize,
        rest_offset: Vec3,
        below: usize,
        weight: f32,
    },
}

impl Attach {
    /// The source joint whose frame carries this canonical joint.
    pub fn joint(&self) -> usize {
        match *self {
            Attach::Joint(j) | Attach::Offset { joint: j, .. } | Attach::Blend { joint: j, .. } => {
                j
            }
        }
    }

    fn local_offset(&self, motion: &SourceMotion) -> Vec3 {
        match *self {
            Attach::Joint(_) => Vec3::ZERO,
            Attach::Offset { joint, rest_offset }
            | Attach::Blend {
                joint, rest_offset, ..
            } => motion.rest[joint].rotation.inverse() * rest_offset,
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

/// The source joint each canonical joint's name candidates find, where one does.
pub fn match_names(names: &[String]) -> [Option<usize>; NUM_JOINTS] {
    let normalised: Vec<String> = names.iter().map(|n| normalise_name(n)).collect();
    let mut used = vec![false; names.len()];
    let mut out = [None; NUM_JOINTS];
    for (j, candidates) in NAME_CANDIDATES.iter().enumerate() {
        'search: for cand in candidates.iter() {
            for (i, n) in normalised.iter().enumerate() {
                if !used[i] && n == cand {
                    used[i] = true;
                    out[j] = Some(i);
                    break 'search;
                }
            }
        }
    }
    out
}

/// The error for canonical joints no source joint was found for.
fn missing_joints(missing: &[usize], names: &[String]) -> String {
    let missing: Vec<&str> = missing
        .iter()
        .map(|&j| xrmbt_core::JOINT_NAMES[j])
        .collect();
    format!(
        "cannot map canonical joints [{}] to any of the source joints [{}]",
        missing.join(", "),
        names.join(", ")
    )
}

/// Attach every canonical joint to a source joint by name; the error lists what is missing.
/// For rigs whose hierarchy is known, [`map_humanoid`] also takes other spine lengths and
/// feet without toe joints.
pub fn map_by_name(names: &[String]) -> std::result::Result<[Attach; NUM_JOINTS], String> {
    let found = match_names(names);
    if found.iter().all(Option::is_some) {
        Ok(found.map(|i| Attach::Joint(i.expect("checked above"))))
    } else {
        let missing: Vec<usize> = (0..NUM_JOINTS).filter(|&j| found[j].is_none()).collect();
        Err(missing_joints(&missing, names))
    }
}

/// The canonical chain from the pelvis to the head, which [`map_humanoid`] maps by structure.
const SPINE_AND_NECK: [Joint; 4] = [Joint::Spine1, Joint::Spine2, Joint::Spine3, Joint::Neck];

/// A source rig's hierarchy in its rest pose, what [`map_humanoid`] reads.
pub struct Rig<'a> {
    pub names: &'a [String],
    pub parents: &'a [Option<usize>],
    /// Rest-pose joint positions.
    pub rest: &'a [Vec3],
    /// Rest-pose position of the end site directly below each joint, where it has one.
    pub end_sites: &'a [Option<Vec3>],
}

/// Attach the canonical joints to any humanoid rig: limbs, pelvis and head by name
/// ([`match_names`]), the spine and neck by the hierarchy. The source's chain from the pelvis
/// to the head is split where the collars branch off: the joints up to the branch are the
/// spine, the rest the neck. Three or more spine joints give spine1, spine2 and spine3 (the
/// first, middle and branch joint; the rotations of the others collapse into the next
/// canonical joint), two or one are shared out over several canonical joints
/// ([`Attach::Blend`]); the neck is the lowest neck joint (or inserted on the way to the head
/// where there is none). A foot without a toe joint ends at its end site.
pub fn map_humanoid(rig: &Rig) -> std::result::Result<[Attach; NUM_JOINTS], String> {
    let n = rig.names.len();
    if rig.parents.len() != n || rig.rest.len() != n || rig.end_sites.len() != n {
        return Err("rig names, parents, rest positions and end sites disagree in length".into());
    }
    let found = match_names(rig.names);
    let toes = [(Joint::LFoot, Joint::LAnkle), (Joint::RFoot, Joint::RAnkle)];
    // The spine and neck are found by structure, a foot without toes by its end site.
    let by_structure = SPINE_AND_NECK.map(Joint::index);
    let by_end_site = |j: usize| {
        toes.iter().any(|(foot, ankle)| {
            foot.index() == j && found[ankle.index()].is_some_and(|a| rig.end_sites[a].is_some())
        })
    };
    let missing: Vec<usize> = (0..NUM_JOINTS)
        .filter(|&j| found[j].is_none() && !by_structure.contains(&j) && !by_end_site(j))
        .collect();
    if !missing.is_empty() {
        return Err(missing_joints(&missing, rig.names));
    }
    // The joints not found by name are all set below.
    let mut attach = found.map(|i| Attach::Joint(i.unwrap_or(0)));
    for (foot, ankle) in toes {
        let a = found[ankle.index()].expect("checked above");
        if found[foot.index()].is_none() {
            let end = rig.end_sites[a].expect("checked above");
            attach[foot.index()] = Attach::Offset {
                joint: a,
                rest_offset: end - rig.rest[a],
            };
        }
    }
    let at = |j: Joint| found[j.index()].expect("checked above");
    let spine = attach_spine(
        rig,
        at(Joint::Pelvis),
        at(Joint::Head),
        [at(Joint::LCollar), at(Joint::RCollar)],
    )?;
    for (j, a) in SPINE_AND_NECK.into_iter().zip(spine) {
        attach[j.index()] = a;
    }
    Ok(attach)
}

/// Spine1, spine2, spine3 and neck on the source's pelvis → head chain (see [`map_humanoid`]).
fn attach_spine(
    rig: &Rig,
    pelvis: usize,
    head: usize,
    collars: [usize; 2],
) -> std::result::Result<[Attach; 4], String> {
    let name = |i: usize| rig.names[i].as_str();
    let ancestors = |mut i: usize| {
        let mut out = Vec::new();
        while let Some(p) = rig.parents[i] {
            out.push(p);
            i = p;
        }
        out
    };
    let above_head = ancestors(head);
    let Some(depth) = above_head.iter().position(|&a| a == pelvis) else {
        return Err(format!(
            "the head {} is not below the pelvis {}",
            name(head),
            name(pelvis)
        ));
    };
    // Bottom-up: the joints strictly between the pelvis and the head.
    let chain: Vec<usize> = above_head[..depth].iter().rev().copied().collect();
    let left = ancestors(collars[0]);
    let branch = ancestors(collars[1]).into_iter().find(|a| left.contains(a));
    let Some(branch) = branch.and_then(|b| chain.iter().position(|&c| c == b)) else {
        return Err(format!(
            "the collars do not branch from the spine between {} and {}",
            name(pelvis),
            name(head)
        ));
    };
    let (spine, neck) = chain.split_at(branch + 1);
    let next = |i: usize| {
        chain
            .iter()
            .position(|&c| c == i)
            .and_then(|k| chain.get(k + 1))
            .copied()
            .unwrap_or(head)
    };
    let bone = |i: usize| rig.rest[next(i)] - rig.rest[i];
    // How many canonical joints each source joint carries, bottom-up, four in all.
    let mut covers: Vec<(usize, usize)> = match *spine {
        [a] => vec![(a, 3)],
        [a, b] if bone(a).length() > bone(b).length() => vec![(a, 2), (b, 1)],
        [a, b] => vec![(a, 1), (b, 2)],
        _ => vec![
            (spine[0], 1),
            (spine[spine.len() / 2], 1),
            (spine[spine.len() - 1], 1),
        ],
    };
    match neck.first() {
        Some(&n) => covers.push((n, 1)),
        None => covers.last_mut().expect("non-empty").1 += 1,
    }
    let mut out = Vec::with_capacity(4);
    let mut below = pelvis;
    for (joint, count) in covers {
        for k in 0..count {
            let rest_offset = bone(joint) * (k as f32 / count as f32);
            out.push(if k + 1 < count {
                Attach::Blend {
                    joint,
                    rest_offset,
                    below,
                    weight: (k + 1) as f32 / count as f32,
                }
            } else if k == 0 {
                Attach::Joint(joint)
            } else {
                Attach::Offset { joint, rest_offset }
            });
        }
        below = joint;
    }
    Ok(out.try_into().expect("four spine joints"))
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
    let below = |a: &Attach| match *a {
        Attach::Blend { below, .. } => below,
        _ => a.joint(),
    };
    if attach
        .iter()
        .any(|a| a.joint() >= n_src || below(a) >= n_src)
        || motion.frames.iter().any(|f| f.len() != n_src)
    {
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
            // The head looks straight ahead in every rig's rest pose, however far its neck
            // leans there (CC3's 24°, Daz's 10°): taking the neck's swing would pitch the
            // canonical head, and with it the headset and its depth camera, down by as much.
            _ if j == Joint::Head.index() => Quat::IDENTITY,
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
            global[j] = match attach[j] {
                Attach::Blend {
                    joint,
                    below,
                    weight,
                    ..
                } => {
                    // Rotations from rest, in world axes: the part of the chain's bend this
                    // inserted joint takes.
                    let from_rest = |s: usize| {
                        (align * frame[s].rotation) * (align * motion.rest[s].rotation).inverse()
                    };
                    (from_rest(below).slerp(from_rest(joint), weight) * swing[j]).normalize()
                }
                _ => {
                    let g = align * place(frame, j).rotation;
                    (g * to_canonical[j]).normalize()
                }
            };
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

    /// A source rig named as the canonical joints, so `Attach::Joint` maps it one to one.
    fn canonical_names() -> Vec<String> {
        xrmbt_core::JOINT_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect()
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
            names: canonical_names(),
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

    /// A rig whose neck leans forward at rest (as CC3's does) while its face looks ahead:
    /// in its rest pose the canonical head looks ahead too, not down the neck's lean.
    #[test]
    fn a_leaning_neck_at_rest_does_not_pitch_the_head() {
        let skeleton = Skeleton::default();
        let lean = Quat::from_rotation_x(-24f32.to_radians()); // top of the neck forward (−Z)
        let mut rest_local = [Quat::IDENTITY; NUM_JOINTS];
        rest_local[Joint::Neck.index()] = lean;
        rest_local[Joint::Head.index()] = lean.inverse();
        let rest_pose = skeleton.forward(Vec3::new(0.0, 1.0, 0.0), &rest_local);
        let neck_dir =
            rest_pose.positions[Joint::Head.index()] - rest_pose.positions[Joint::Neck.index()];
        assert!(
            neck_dir.z < -0.03,
            "the source's neck leans forward: {neck_dir}"
        );
        let posed: Vec<RigidPose> = (0..NUM_JOINTS)
            .map(|j| RigidPose::new(rest_pose.positions[j], rest_pose.rotations[j]))
            .collect();
        let src = SourceMotion {
            names: canonical_names(),
            fps: 60.0,
            rest: posed.clone(),
            frames: vec![posed],
            head_top: None,
        };
        let attach: [Attach; NUM_JOINTS] = std::array::from_fn(Attach::Joint);
        let out = retarget(&src, &attach).unwrap();
        let got = out.skeleton.forward(out.root[0], &out.local[0]);
        let head = Joint::Head.index();
        let forward = got.rotations[head] * Vec3::NEG_Z;
        assert!(
            forward.y.abs() < 1e-3 && forward.z < -0.999,
            "the head looks along {forward}"
        );
        // Its position is the source's: only the head's turn changed.
        assert!((got.positions[head] - rest_pose.positions[head]).length() < 1e-4);
    }
}

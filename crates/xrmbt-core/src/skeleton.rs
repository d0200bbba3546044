//! The canonical skeleton: the 22 SMPL-order joints used by AGRoL and the 3-point papers,
//! in a T-pose rest whose joint frames are all aligned with the world axes (the VRM
//! "normalized humanoid" convention), facing −Z with the subject's left towards −X.

use glam::{Quat, Vec3};

pub const NUM_JOINTS: usize = 22;

/// Joint names, SMPL order. Exposed to JS as `JOINT_NAMES`.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis",
    "l_hip",
    "r_hip",
    "spine1",
    "l_knee",
    "r_knee",
    "spine2",
    "l_ankle",
    "r_ankle",
    "spine3",
    "l_foot",
    "r_foot",
    "neck",
    "l_collar",
    "r_collar",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
];

/// Parent of each joint; the pelvis (root) has none.
pub const PARENTS: [Option<usize>; NUM_JOINTS] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
];

/// The child a joint's rotation "points" at (its bone direction), `None` for end joints.
pub const PRIMARY_CHILD: [Option<usize>; NUM_JOINTS] = [
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(10),
    Some(11),
    Some(12),
    None,
    None,
    Some(15),
    Some(16),
    Some(17),
    None,
    Some(18),
    Some(19),
    Some(20),
    Some(21),
    None,
    None,
];

/// Left/right counterpart of each joint (itself on the midline).
pub const MIRROR: [usize; NUM_JOINTS] = [
    0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20,
];

/// Joint groups of AGRoL's metrics.
pub const UPPER_BODY: [usize; 13] = [3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21];
pub const LOWER_BODY: [usize; 9] = [0, 1, 2, 4, 5, 7, 8, 10, 11];
pub const HANDS: [usize; 2] = [20, 21];
pub const ROOT: [usize; 1] = [0];
/// Each leg's chain, left then right: hip, knee, ankle, foot.
pub const LEGS: [[Joint; 4]; 2] = [
    [Joint::LHip, Joint::LKnee, Joint::LAnkle, Joint::LFoot],
    [Joint::RHip, Joint::RKnee, Joint::RAnkle, Joint::RFoot],
];

/// Named indices for the joints the code refers to directly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Joint {
    Pelvis = 0,
    LHip = 1,
    RHip = 2,
    Spine1 = 3,
    LKnee = 4,
    RKnee = 5,
    Spine2 = 6,
    LAnkle = 7,
    RAnkle = 8,
    Spine3 = 9,
    LFoot = 10,
    RFoot = 11,
    Neck = 12,
    LCollar = 13,
    RCollar = 14,
    Head = 15,
    LShoulder = 16,
    RShoulder = 17,
    LElbow = 18,
    RElbow = 19,
    LWrist = 20,
    RWrist = 21,
}

impl Joint {
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Height of the toe-ball ("foot") joint above the floor when standing flat.
pub const FOOT_CLEARANCE: f32 = 0.02;

/// Rest offsets of every joint from its parent, in the world-aligned T-pose (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub offsets: [Vec3; NUM_JOINTS],
}

/// Global rotations and positions of all joints for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotations: [Quat; NUM_JOINTS],
    pub positions: [Vec3; NUM_JOINTS],
}

impl Default for Skeleton {
    /// An average adult of about 1.75 m (pelvis 0.97 m above the floor at rest).
    fn default() -> Self {
        let v = Vec3::new;
        Self {
            offsets: [
                Vec3::ZERO,
                v(-0.09, -0.08, 0.0),
                v(0.09, -0.08, 0.0),
                v(0.0, 0.11, 0.0),
                v(0.0, -0.40, 0.0),
                v(0.0, -0.40, 0.0),
                v(0.0, 0.13, 0.0),
                v(0.0, -0.41, 0.0),
                v(0.0, -0.41, 0.0),
                v(0.0, 0.06, 0.0),
                v(0.0, -0.06, -0.13),
                v(0.0, -0.06, -0.13),
                v(0.0, 0.21, 0.0),
                v(-0.07, 0.12, 0.0),
                v(0.07, 0.12, 0.0),
                v(0.0, 0.09, 0.0),
                v(-0.12, 0.0, 0.0),
                v(0.12, 0.0, 0.0),
                v(-0.26, 0.0, 0.0),
                v(0.26, 0.0, 0.0),
                v(-0.25, 0.0, 0.0),
                v(0.25, 0.0, 0.0),
            ],
        }
    }
}

impl Skeleton {
    /// Bone direction of each joint in the canonical rest pose (towards its primary child);
    /// end joints get `None`. Retargeting rotates every source bone onto these.
    pub fn rest_directions() -> [Option<Vec3>; NUM_JOINTS] {
        let offsets = Skeleton::default().offsets;
        std::array::from_fn(|j| PRIMARY_CHILD[j].map(|c| offsets[c].normalize()))
    }

    /// Joint positions of the rest T-pose with the pelvis at `root`.
    pub fn rest_positions(&self, root: Vec3) -> [Vec3; NUM_JOINTS] {
        let mut p = [root; NUM_JOINTS];
        for j in 1..NUM_JOINTS {
            let parent = PARENTS[j].expect("non-root joint has a parent");
            p[j] = p[parent] + self.offsets[j];
        }
        p
    }

    /// Forward kinematics: local rotations (relative to the parent, rest = identity) and the
    /// pelvis position to global rotations and joint positions.
    pub fn forward(&self, root: Vec3, local: &[Quat; NUM_JOINTS]) -> Pose {
        let mut rotations = [Quat::IDENTITY; NUM_JOINTS];
        let mut positions = [root; NUM_JOINTS];
        rotations[0] = local[0];
        for j in 1..NUM_JOINTS {
            let parent = PARENTS[j].expect("non-root joint has a parent");
            rotations[j] = rotations[parent] * local[j];
            positions[j] = positions[parent] + rotations[parent] * self.offsets[j];
        }
        Pose {
            rotations,
            positions,
        }
    }

    /// Length of the bone from each joint's parent to the joint (0 for the pelvis).
    pub fn bone_lengths(&self) -> [f32; NUM_JOINTS] {
        self.offsets.map(|o| o.length())
    }

    /// Height of the pelvis above the lowest foot joint in the rest pose.
    pub fn leg_length(&self) -> f32 {
        let p = self.rest_positions(Vec3::ZERO);
        -p[Joint::LFoot.index()].y.min(p[Joint::RFoot.index()].y)
    }

    /// The left/right mirror image (x → −x, left and right swapped).
    pub fn mirrored(&self) -> Skeleton {
        Skeleton {
            offsets: std::array::from_fn(|j| {
                let o = self.offsets[MIRROR[j]];
                Vec3::new(-o.x, o.y, o.z)
            }),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.offsets.iter().all(|o| o.is_finite())
    }
}

/// Mirror a frame of local rotations and the root position left/right.
pub fn mirror_local_rotations(local: &[Quat; NUM_JOINTS]) -> [Quat; NUM_JOINTS] {
    std::array::from_fn(|j| crate::rotation::mirror_quat_x(local[MIRROR[j]]))
}

/// [`mirror_local_rotations`] on frames of 6D local rotations (`[n × 22·6]`, `to` as long as
/// `from`).
pub fn mirror_local_6d(from: &[f32], to: &mut [f32]) {
    let frame = NUM_JOINTS * 6;
    for (a, b) in from.chunks_exact(frame).zip(to.chunks_exact_mut(frame)) {
        for (j, out) in b.chunks_exact_mut(6).enumerate() {
            out.copy_from_slice(&crate::rotation::mirror_6d(&a[MIRROR[j] * 6..][..6]));
        }
    }
}

/// A pose averaged, joint by joint, with the pose of the mirrored user mirrored back (signs
/// aligned, normalised): two estimates of one pose from two views of the same input. `weight`
/// is the mirrored estimate's share (0.5: the plain mean).
pub fn mean_with_mirrored(
    local: &[Quat; NUM_JOINTS],
    mirrored: &[Quat; NUM_JOINTS],
    weight: f32,
) -> [Quat; NUM_JOINTS] {
    let back = mirror_local_rotations(mirrored);
    std::array::from_fn(|j| {
        let (a, b) = (local[j], back[j]);
        let b = if a.dot(b) < 0.0 { -b } else { b };
        (a * (1.0 - weight) + b * weight).normalize()
    })
}

pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|n| *n == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    /// `mirror_local_6d` on 6D rotations is `mirror_local_rotations` on quaternions.
    #[test]
    fn mirrored_6d_motion_is_the_mirrored_pose() {
        use crate::rotation::{quat_from_6d, quat_to_6d};
        let pose: [Quat; NUM_JOINTS] = std::array::from_fn(|j| {
            let angles = (0.1 * j as f32, -0.3 + 0.05 * j as f32, 0.7);
            Quat::from_euler(glam::EulerRot::YXZ, angles.0, angles.1, angles.2)
        });
        let six: Vec<f32> = pose.iter().flat_map(|q| quat_to_6d(*q)).collect();
        let mut mirrored = vec![0.0; NUM_JOINTS * 6];
        mirror_local_6d(&six, &mut mirrored);
        let expected = mirror_local_rotations(&pose);
        for j in 0..NUM_JOINTS {
            let got = quat_from_6d(&mirrored[j * 6..j * 6 + 6]);
            assert!(
                got.dot(expected[j]).abs() > 1.0 - 1e-5,
                "joint {j}: {got} vs {}",
                expected[j]
            );
        }
    }

    /// A pose averaged with its exact mirror twin is itself; with another pose, the plain mean
    /// lies halfway between the pose and that pose mirrored back, a weighted one nearer the
    /// heavier.
    #[test]
    fn mean_with_mirrored_of_an_agreeing_twin_is_the_pose() {
        let mut rng = crate::Rng::new(3);
        let mut random_pose = || -> [Quat; NUM_JOINTS] {
            std::array::from_fn(|_| {
                Quat::from_euler(
                    glam::EulerRot::YXZ,
                    rng.range(-0.5, 0.5),
                    rng.range(-0.5, 0.5),
                    rng.range(-0.5, 0.5),
                )
            })
        };
        let local = random_pose();
        let mean = mean_with_mirrored(&local, &mirror_local_rotations(&local), 0.3);
        for j in 0..NUM_JOINTS {
            // (f32 acos near 1 resolves about 3e-4 rad: compare the dot product.)
            assert!(mean[j].dot(local[j]).abs() > 1.0 - 1e-6, "joint {j}");
        }
        let other = random_pose();
        let mean = mean_with_mirrored(&local, &other, 0.5);
        let leaning = mean_with_mirrored(&local, &other, 0.3);
        let back = mirror_local_rotations(&other);
        for j in 0..NUM_JOINTS {
            let (a, b) = (
                mean[j].angle_between(local[j]),
                mean[j].angle_between(back[j]),
            );
            assert!(
                a > 0.01 && (a - b).abs() < 1e-3,
                "joint {j}: {a} against {b}"
            );
            let (a, b) = (
                leaning[j].angle_between(local[j]),
                leaning[j].angle_between(back[j]),
            );
            assert!(a < b && a > 0.005, "joint {j}, weight 0.3: {a} against {b}");
        }
    }

    #[test]
    fn parents_precede_children_and_mirror_is_an_involution() {
        for (j, parent) in PARENTS.iter().enumerate().skip(1) {
            assert!(parent.unwrap() < j);
        }
        for j in 0..NUM_JOINTS {
            assert_eq!(MIRROR[MIRROR[j]], j);
            let (a, b) = (JOINT_NAMES[j], JOINT_NAMES[MIRROR[j]]);
            assert_eq!(a.replace("l_", "r_"), b.replace("l_", "r_"));
        }
        let groups: usize = UPPER_BODY.len() + LOWER_BODY.len();
        assert_eq!(groups, NUM_JOINTS);
    }

    #[test]
    fn default_rest_pose_is_a_t_pose_facing_minus_z() {
        let s = Skeleton::default();
        let p = s.rest_positions(Vec3::new(0.0, 0.97, 0.0));
        assert!(p[Joint::LWrist.index()].x < -0.6 && p[Joint::RWrist.index()].x > 0.6);
        assert!((p[Joint::LWrist.index()].y - p[Joint::LShoulder.index()].y).abs() < 1e-6);
        assert!(p[Joint::LFoot.index()].z < p[Joint::LAnkle.index()].z);
        assert!(p[Joint::LFoot.index()].y > 0.0 && p[Joint::LFoot.index()].y < 0.05);
        assert!((p[Joint::Head.index()].y - 1.57).abs() < 0.01);
    }

    #[test]
    fn forward_kinematics_of_known_poses() {
        let s = Skeleton::default();
        let root = Vec3::new(1.0, 0.9, -2.0);
        let identity = [Quat::IDENTITY; NUM_JOINTS];
        let pose = s.forward(root, &identity);
        assert_eq!(pose.positions, s.rest_positions(root));

        // +90° about Y maps −X onto +Z, so −90° brings the left forearm forward (−Z).
        let mut local = identity;
        local[Joint::LElbow.index()] = Quat::from_rotation_y(-FRAC_PI_2);
        let pose = s.forward(root, &local);
        let elbow = pose.positions[Joint::LElbow.index()];
        let wrist = pose.positions[Joint::LWrist.index()];
        assert!((wrist - (elbow + Vec3::new(0.0, 0.0, -0.25))).length() < 1e-5);

        // Whole-body yaw of 180° turns the subject to face +Z: the left wrist goes to +X.
        let mut local = identity;
        local[0] = Quat::from_rotation_y(std::f32::consts::PI);
        let pose = s.forward(root, &local);
        assert!(pose.positions[Joint::LWrist.index()].x > root.x + 0.6);
        // Global rotations compose down the chain.
        assert!(pose.rotations[Joint::LWrist.index()].abs_diff_eq(local[0], 1e-6));

        // Knee bent 90°: −90° about X swings the shin (−Y) behind the knee (+Z).
        let mut local = identity;
        local[Joint::LKnee.index()] = Quat::from_rotation_x(-FRAC_PI_2);
        let pose = s.forward(root, &local);
        let d = pose.positions[Joint::LAnkle.index()] - pose.positions[Joint::LKnee.index()];
        assert!((d - Vec3::new(0.0, 0.0, 0.41)).length() < 1e-5);
    }

    #[test]
    fn mirroring_twice_is_identity_and_mirrors_positions() {
        let s = Skeleton::default();
        assert_eq!(s.mirrored(), s);
        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[Joint::LElbow.index()] = Quat::from_rotation_y(-FRAC_PI_2);
        local[0] = Quat::from_rotation_y(0.3);
        let pose = s.forward(Vec3::new(0.2, 1.0, 0.0), &local);
        let mirrored = s.forward(Vec3::new(-0.2, 1.0, 0.0), &mirror_local_rotations(&local));
        for j in 0..NUM_JOINTS {
            let a = pose.positions[MIRROR[j]];
            let b = mirrored.positions[j];
            assert!((Vec3::new(-a.x, a.y, a.z) - b).length() < 1e-5, "joint {j}");
        }
        assert_eq!(
            mirror_local_rotations(&mirror_local_rotations(&local)),
            local
        );
    }
}

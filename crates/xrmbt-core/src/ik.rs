//! The 3-point IK baseline — what web avatars do today: the body turns with the head yaw and
//! hangs below the head, two-bone IK brings the arms to the controllers, and the legs stand
//! on planted feet that step when the pelvis walks away from them.

use crate::features::{RigidPose, ThreePoint};
use crate::rotation::{quat_to_6d, rotation_between, yaw_of};
use crate::skeleton::{Joint, Skeleton, NUM_JOINTS, PARENTS};
use glam::{Quat, Vec3};

/// A foot re-plants once it is this far (horizontally) from where it would stand.
pub const STEP_DISTANCE: f32 = 0.25;

/// The IK legs as an input to MPE: the local rotations of these joints, 6D each.
pub const LEG_JOINTS: [Joint; 6] = [
    Joint::LHip,
    Joint::RHip,
    Joint::LKnee,
    Joint::RKnee,
    Joint::LAnkle,
    Joint::RAnkle,
];

/// Width of [`leg_features`].
pub const LEG_FEATURE_DIM: usize = 6 * LEG_JOINTS.len();

/// The legs of an IK pose (`local` from [`IkBaseline::solve`]) as MPE reads them: the planted,
/// stepping feet carry the head's history since the session began, which a window does not.
/// Local rotations do not depend on the heading, so they need no heading frame.
pub fn leg_features(local: &[Quat; NUM_JOINTS]) -> [f32; LEG_FEATURE_DIM] {
    let mut out = [0.0; LEG_FEATURE_DIM];
    for (k, j) in LEG_JOINTS.iter().enumerate() {
        out[6 * k..6 * k + 6].copy_from_slice(&quat_to_6d(local[j.index()]));
    }
    out
}

pub struct IkBaseline {
    pub skeleton: Skeleton,
    planted: Option<[Vec3; 2]>,
}

/// Elbow/knee position for a two-bone chain from `root` to `target` with bone lengths `a`, `b`,
/// bending towards `pole`.
fn two_bone(root: Vec3, target: Vec3, a: f32, b: f32, pole: Vec3) -> Vec3 {
    let to = target - root;
    let d = to.length().clamp((a - b).abs() + 1e-4, a + b - 1e-4);
    let dir = to.try_normalize().unwrap_or(Vec3::NEG_Y);
    let cos = ((a * a + d * d - b * b) / (2.0 * a * d)).clamp(-1.0, 1.0);
    let side = (pole - dir * pole.dot(dir))
        .try_normalize()
        .unwrap_or_else(|| dir.any_orthonormal_vector());
    root + (dir * cos + side * (1.0 - cos * cos).sqrt()) * a
}

/// Bring both wrists onto their targets by two-bone IK from the shoulders, editing `local`
/// (pelvis global) in place. The elbow bends towards `pole` (world), or keeps its current
/// swivel when `pole` is `None`; each wrist takes its target's rotation.
pub fn reach_arms(
    skeleton: &Skeleton,
    local: &mut [Quat; NUM_JOINTS],
    root: Vec3,
    left: &RigidPose,
    right: &RigidPose,
    pole: Option<Vec3>,
) {
    for (chain, target) in [
        ([Joint::LShoulder, Joint::LElbow, Joint::LWrist], left),
        ([Joint::RShoulder, Joint::RElbow, Joint::RWrist], right),
    ] {
        reach(skeleton, local, root, chain, target, pole);
    }
}

/// Two-bone IK on one limb `[upper, middle, end]` (shoulder, elbow, wrist or hip, knee,
/// ankle): the end joint onto `target.position` with global rotation `target.rotation`,
/// the middle joint bending towards `pole` (world), or keeping its swivel when `None`.
pub fn reach(
    skeleton: &Skeleton,
    local: &mut [Quat; NUM_JOINTS],
    root: Vec3,
    [upper, middle, end]: [Joint; 3],
    target: &RigidPose,
    pole: Option<Vec3>,
) {
    let pose = skeleton.forward(root, local);
    let (sh, el, wr) = (upper.index(), middle.index(), end.index());
    let parent = PARENTS[sh].expect("a limb's first joint has a parent");
    let (a, b) = (skeleton.offsets[el].length(), skeleton.offsets[wr].length());
    let hint = pole.unwrap_or(pose.positions[el] - pose.positions[sh]);
    let e = two_bone(pose.positions[sh], target.position, a, b, hint);
    let g_sh = rotation_between(
        pose.rotations[sh] * skeleton.offsets[el],
        e - pose.positions[sh],
    ) * pose.rotations[sh];
    let g_el0 = g_sh * local[el];
    let g_el = rotation_between(g_el0 * skeleton.offsets[wr], target.position - e) * g_el0;
    local[sh] = (pose.rotations[parent].inverse() * g_sh).normalize();
    local[el] = (g_sh.inverse() * g_el).normalize();
    local[wr] = (g_el.inverse() * target.rotation).normalize();
}

impl IkBaseline {
    pub fn new(skeleton: Skeleton) -> Self {
        Self {
            skeleton,
            planted: None,
        }
    }

    pub fn reset(&mut self) {
        self.planted = None;
    }

    /// Local rotations (pelvis global) and the root position for one frame.
    pub fn solve(&mut self, tp: &ThreePoint) -> ([Quat; NUM_JOINTS], Vec3) {
        let s = &self.skeleton;
        let rest = s.rest_positions(Vec3::ZERO);
        let yaw = Quat::from_rotation_y(yaw_of(tp.head.rotation));
        let leg = s.leg_length();
        // The pelvis hangs under the head; crouching lowers it, it never rises above standing.
        let head_above_pelvis = rest[Joint::Head.index()].y;
        let root_y =
            (tp.head.position.y - head_above_pelvis).min(leg + crate::skeleton::FOOT_CLEARANCE);
        let root = Vec3::new(tp.head.position.x, root_y, tp.head.position.z)
            - yaw * Vec3::new(0.0, 0.0, -0.03);

        let mut global = [yaw; NUM_JOINTS];
        let mut pos = [root; NUM_JOINTS];
        for j in 1..NUM_JOINTS {
            let p = PARENTS[j].expect("non-root");
            pos[j] = pos[p] + global[p] * s.offsets[j];
        }
        global[Joint::Head.index()] = tp.head.rotation;
        // (The arms are placed at the end, on the finished chain, by `reach_arms`.)

        // Legs: ankles on planted targets that step when left behind, knees forward.
        let ankle_height = [Joint::LAnkle, Joint::RAnkle]
            .map(|a| rest[a.index()].y + leg + crate::skeleton::FOOT_CLEARANCE);
        let home = [Joint::LHip, Joint::RHip].map(|h| {
            let p = pos[h.index()];
            Vec3::new(p.x, 0.0, p.z)
        });
        let planted = self.planted.get_or_insert(home);
        for (k, (hip, knee, ankle)) in [
            (Joint::LHip, Joint::LKnee, Joint::LAnkle),
            (Joint::RHip, Joint::RKnee, Joint::RAnkle),
        ]
        .into_iter()
        .enumerate()
        {
            if (Vec3::new(planted[k].x, 0.0, planted[k].z) - home[k]).length() > STEP_DISTANCE {
                planted[k] = home[k];
            }
            let target = Vec3::new(planted[k].x, ankle_height[k], planted[k].z);
            let (hi, kn, an) = (hip.index(), knee.index(), ankle.index());
            let (a, b) = (s.offsets[kn].length(), s.offsets[an].length());
            let pole = yaw * Vec3::new(0.0, 0.0, -1.0);
            let kp = two_bone(pos[hi], target, a, b, pole);
            global[hi] = rotation_between(yaw * s.offsets[kn], kp - pos[hi]) * yaw;
            pos[kn] = kp;
            global[kn] = rotation_between(global[hi] * s.offsets[an], target - kp) * global[hi];
            global[an] = yaw;
        }
        let foot = [Joint::LFoot, Joint::RFoot];
        for f in foot {
            global[f.index()] = yaw;
        }

        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[0] = global[0];
        for j in 1..NUM_JOINTS {
            let p = PARENTS[j].expect("non-root");
            local[j] = (global[p].inverse() * global[j]).normalize();
        }
        // Arms: shoulder → elbow → wrist onto the controllers, elbows down and back.
        reach_arms(
            s,
            &mut local,
            root,
            &tp.left,
            &tp.right,
            Some(yaw * Vec3::new(0.0, -1.0, 0.4)),
        );
        (local, root)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arms_reach_the_controllers_and_feet_stay_on_the_floor() {
        let s = Skeleton::default();
        let mut ik = IkBaseline::new(s.clone());
        let head = RigidPose::new(
            Vec3::new(0.5, 1.57 + 0.97 + 0.02 - 0.97, -1.0),
            Quat::from_rotation_y(0.4),
        );
        let tp = ThreePoint {
            head,
            left: RigidPose::new(Vec3::new(0.2, 1.1, -1.3), Quat::IDENTITY),
            right: RigidPose::new(Vec3::new(0.8, 1.2, -1.35), Quat::IDENTITY),
        };
        let (local, root) = ik.solve(&tp);
        let pose = s.forward(root, &local);
        assert!((pose.positions[Joint::LWrist.index()] - tp.left.position).length() < 0.01);
        assert!((pose.positions[Joint::RWrist.index()] - tp.right.position).length() < 0.01);
        assert!((pose.positions[Joint::Head.index()] - head.position).length() < 0.1);
        for f in [Joint::LFoot, Joint::RFoot] {
            let y = pose.positions[f.index()].y;
            assert!((-0.01..0.06).contains(&y), "foot at {y}");
        }
        // Walking forward 1 m: the feet step to keep up.
        let mut moved = tp;
        moved.head.position.z -= 1.0;
        let (local, root) = ik.solve(&moved);
        let pose = s.forward(root, &local);
        assert!((pose.positions[Joint::LAnkle.index()].z - root.z).abs() < 0.3);
        assert!(local.iter().all(|q| q.is_finite()));
    }

    #[test]
    fn leg_features_are_the_leg_rotations_in_6d() {
        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[Joint::RKnee.index()] = Quat::from_rotation_x(0.7);
        let f = leg_features(&local);
        assert_eq!(f.len(), 36);
        let identity = quat_to_6d(Quat::IDENTITY);
        assert_eq!(&f[..6], &identity, "left hip");
        // RKnee is the fourth joint of LEG_JOINTS.
        let knee = crate::rotation::quat_from_6d(&f[18..24]);
        assert!(knee.angle_between(local[Joint::RKnee.index()]) < 1e-5);
        assert_ne!(&f[18..24], &identity);
    }
}

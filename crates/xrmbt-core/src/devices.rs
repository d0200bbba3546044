//! Headset and controllers relative to the body, shared by the simulator and the runtime:
//! headset = head joint × head→headset offset, controller grip = wrist joint × wrist→grip
//! offset (the simulator adds a little pose noise; the runtime applies the inverse).

use crate::features::{RigidPose, ThreePoint};
use crate::glam::{Quat, Vec3};
use crate::skeleton::{Joint, Pose};
use crate::Rng;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceConfig {
    /// Headset (viewer) pose in the head joint's frame. The canonical head joint sits at the
    /// skull base; the eyes' midpoint is about 9 cm forward and 8 cm up from it.
    pub head_to_headset: RigidPose,
    /// Left controller grip pose in the left wrist's frame: the palm centre, about 8 cm along
    /// the hand (−X in the T-pose), grip −Z pointing along the fingers.
    pub left_wrist_to_grip: RigidPose,
    pub right_wrist_to_grip: RigidPose,
    /// Tracking noise: position σ (m) and rotation σ (rad), per axis.
    pub position_noise: f32,
    pub rotation_noise: f32,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        let half_turn = std::f32::consts::FRAC_PI_2;
        Self {
            head_to_headset: RigidPose::new(Vec3::new(0.0, 0.08, -0.09), Quat::IDENTITY),
            left_wrist_to_grip: RigidPose::new(
                Vec3::new(-0.08, -0.01, 0.0),
                Quat::from_rotation_y(half_turn),
            ),
            right_wrist_to_grip: RigidPose::new(
                Vec3::new(0.08, -0.01, 0.0),
                Quat::from_rotation_y(-half_turn),
            ),
            position_noise: 0.002,
            rotation_noise: 0.5f32.to_radians(),
        }
    }
}

/// What the WebXR frame would report: viewer pose and the two grip poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DevicePoses {
    pub headset: RigidPose,
    pub left: RigidPose,
    pub right: RigidPose,
}

impl DeviceConfig {
    fn jitter(&self, p: RigidPose, rng: &mut Rng) -> RigidPose {
        let dp = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * self.position_noise;
        let dr = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * self.rotation_noise;
        RigidPose::new(
            p.position + dp,
            (p.rotation * crate::rotation::quat_from_axis_angle(dr)).normalize(),
        )
    }

    /// Device poses of a body pose; `rng = None` gives the noise-free poses.
    pub fn devices(&self, pose: &Pose, rng: Option<&mut Rng>) -> DevicePoses {
        let joint = |j: Joint| RigidPose::new(pose.positions[j.index()], pose.rotations[j.index()]);
        let mut d = DevicePoses {
            headset: joint(Joint::Head).compose(&self.head_to_headset),
            left: joint(Joint::LWrist).compose(&self.left_wrist_to_grip),
            right: joint(Joint::RWrist).compose(&self.right_wrist_to_grip),
        };
        if let Some(rng) = rng {
            d = DevicePoses {
                headset: self.jitter(d.headset, rng),
                left: self.jitter(d.left, rng),
                right: self.jitter(d.right, rng),
            };
        }
        d
    }

    /// The 3-point joint poses the networks use, recovered from device poses (what the
    /// runtime does with the same offsets).
    pub fn three_point(&self, d: &DevicePoses) -> ThreePoint {
        ThreePoint {
            head: d.headset.compose(&self.head_to_headset.inverse()),
            left: d.left.compose(&self.left_wrist_to_grip.inverse()),
            right: d.right.compose(&self.right_wrist_to_grip.inverse()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{Skeleton, NUM_JOINTS};

    #[test]
    fn devices_round_trip_to_joints() {
        let s = Skeleton::default();
        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[0] = Quat::from_rotation_y(0.7);
        local[18] = Quat::from_rotation_y(-1.0);
        let pose = s.forward(Vec3::new(0.5, 0.97, -1.0), &local);
        let cfg = DeviceConfig::default();
        let d = cfg.devices(&pose, None);
        assert!(d.headset.position.y > pose.positions[15].y);
        let tp = cfg.three_point(&d);
        assert!((tp.left.position - pose.positions[20]).length() < 1e-5);
        assert!((tp.head.position - pose.positions[15]).length() < 1e-5);
        // In the T-pose the left grip's forward (−Z) points along the arm (−X).
        let t = cfg.devices(&s.forward(Vec3::ZERO, &[Quat::IDENTITY; NUM_JOINTS]), None);
        assert!((t.left.rotation * Vec3::NEG_Z - Vec3::NEG_X).length() < 1e-5);
        let mut rng = Rng::new(1);
        let noisy = cfg.devices(&pose, Some(&mut rng));
        assert!((noisy.left.position - d.left.position).length() < 0.02);
    }
}

//! Heading normalisation: a frame on the floor under the head, turned by the head's yaw, so
//! that models see the same input wherever the user stands and whichever way they face.

use crate::rotation::yaw_of;
use glam::{Quat, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingFrame {
    /// Head position projected on the floor (y = 0).
    pub origin: Vec3,
    /// Head yaw about +Y in radians (0 = facing −Z).
    pub yaw: f32,
}

impl HeadingFrame {
    pub fn from_head(position: Vec3, rotation: Quat) -> Self {
        Self {
            origin: Vec3::new(position.x, 0.0, position.z),
            yaw: yaw_of(rotation),
        }
    }

    fn world_from_local_rotation(&self) -> Quat {
        Quat::from_rotation_y(self.yaw)
    }

    pub fn point_to_local(&self, p: Vec3) -> Vec3 {
        self.world_from_local_rotation().inverse() * (p - self.origin)
    }

    pub fn vector_to_local(&self, v: Vec3) -> Vec3 {
        self.world_from_local_rotation().inverse() * v
    }

    pub fn rotation_to_local(&self, q: Quat) -> Quat {
        self.world_from_local_rotation().inverse() * q
    }

    pub fn point_to_world(&self, p: Vec3) -> Vec3 {
        self.world_from_local_rotation() * p + self.origin
    }

    pub fn rotation_to_world(&self, q: Quat) -> Quat {
        self.world_from_local_rotation() * q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_frame_faces_minus_z_under_the_head() {
        let head_rot = Quat::from_rotation_y(1.1) * Quat::from_rotation_x(-0.4);
        let head_pos = Vec3::new(2.0, 1.6, -3.0);
        let f = HeadingFrame::from_head(head_pos, head_rot);
        let local_head = f.point_to_local(head_pos);
        assert!((local_head - Vec3::new(0.0, 1.6, 0.0)).length() < 1e-5);
        let local_rot = f.rotation_to_local(head_rot);
        assert!(crate::rotation::yaw_of(local_rot).abs() < 1e-5);
        let p = Vec3::new(0.3, 0.2, 0.7);
        assert!((f.point_to_world(f.point_to_local(p)) - p).length() < 1e-5);
        assert!(f.rotation_to_world(local_rot).abs_diff_eq(head_rot, 1e-5));
    }
}

//! AGRoL's 54-value 3-point input: for head, left wrist, right wrist — global 6D rotation
//! (18), 6D rotation velocity R_{t−1}ᵀ R_t (18), position (9), position delta (9) — in that
//! order, expressed in a heading frame.

use crate::heading::HeadingFrame;
use crate::rotation::quat_to_6d;
use glam::{Quat, Vec3};

pub const FEATURE_DIM: usize = 54;

/// The position and position-delta values of a frame's features: the ones that grow with the
/// body's size (rotations do not).
pub const POSITION_FEATURES: std::ops::Range<usize> = 36..54;

/// Scales the positions and position deltas of every frame in `frames` (`[N × 54]`) by
/// `factor`.
pub fn scale_positions(frames: &mut [f32], factor: f32) {
    for frame in frames.chunks_exact_mut(FEATURE_DIM) {
        for v in &mut frame[POSITION_FEATURES] {
            *v *= factor;
        }
    }
}

/// A rigid pose (position + orientation) in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidPose {
    pub position: Vec3,
    pub rotation: Quat,
}

impl RigidPose {
    pub const IDENTITY: RigidPose = RigidPose {
        position: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    };

    pub fn new(position: Vec3, rotation: Quat) -> Self {
        Self { position, rotation }
    }

    /// This pose composed with a local offset (e.g. head joint × head→headset offset).
    pub fn compose(&self, offset: &RigidPose) -> RigidPose {
        RigidPose {
            position: self.position + self.rotation * offset.position,
            rotation: (self.rotation * offset.rotation).normalize(),
        }
    }

    pub fn inverse(&self) -> RigidPose {
        let r = self.rotation.inverse();
        RigidPose {
            position: -(r * self.position),
            rotation: r,
        }
    }

    pub fn is_finite(&self) -> bool {
        self.position.is_finite() && self.rotation.is_finite()
    }
}

/// The three tracked points of one frame: head, left wrist, right wrist (joint poses, i.e.
/// after the device → joint offsets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThreePoint {
    pub head: RigidPose,
    pub left: RigidPose,
    pub right: RigidPose,
}

impl ThreePoint {
    pub fn points(&self) -> [RigidPose; 3] {
        [self.head, self.left, self.right]
    }

    /// The 3 points of the mirrored user (x → −x): the left hand where the right one was.
    pub fn mirrored(&self) -> ThreePoint {
        let m = |p: &RigidPose| {
            RigidPose::new(
                Vec3::new(-p.position.x, p.position.y, p.position.z),
                crate::rotation::mirror_quat_x(p.rotation),
            )
        };
        ThreePoint {
            head: m(&self.head),
            left: m(&self.right),
            right: m(&self.left),
        }
    }
}

/// Frames of features (`[n × 54]`, `to` as long as `from`) of the mirrored user: the hands
/// swapped, every rotation R → M R M, positions and deltas x → −x (the mirrored head's heading
/// frame is the mirror of the head's).
pub fn mirror_features(from: &[f32], to: &mut [f32]) {
    use crate::rotation::mirror_6d;
    const SOURCE: [usize; 3] = [0, 2, 1]; // head, left ← right, right ← left
    for (a, b) in from
        .chunks_exact(FEATURE_DIM)
        .zip(to.chunks_exact_mut(FEATURE_DIM))
    {
        for (k, &src) in SOURCE.iter().enumerate() {
            for base in [0, 18] {
                let rotation = mirror_6d(&a[base + src * 6..][..6]);
                b[base + k * 6..][..6].copy_from_slice(&rotation);
            }
            for base in [36, 45] {
                let v = &a[base + src * 3..][..3];
                b[base + k * 3..][..3].copy_from_slice(&[-v[0], v[1], v[2]]);
            }
        }
    }
}

/// Features of frame t from frames t−1 and t, expressed in `frame`.
pub fn three_point_features(
    previous: &ThreePoint,
    current: &ThreePoint,
    frame: &HeadingFrame,
) -> [f32; FEATURE_DIM] {
    let mut out = [0.0f32; FEATURE_DIM];
    let (prev, cur) = (previous.points(), current.points());
    for k in 0..3 {
        let rot = frame.rotation_to_local(cur[k].rotation);
        out[k * 6..k * 6 + 6].copy_from_slice(&quat_to_6d(rot));
        let velocity = prev[k].rotation.inverse() * cur[k].rotation;
        out[18 + k * 6..18 + k * 6 + 6].copy_from_slice(&quat_to_6d(velocity));
        let pos = frame.point_to_local(cur[k].position);
        out[36 + k * 3..36 + k * 3 + 3].copy_from_slice(&pos.to_array());
        let delta = frame.vector_to_local(cur[k].position - prev[k].position);
        out[45 + k * 3..45 + k * 3 + 3].copy_from_slice(&delta.to_array());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The mirrored user's left hand is where the right one was; mirroring twice gives the 3
    /// points back.
    #[test]
    fn mirroring_the_three_points_swaps_the_hands_and_twice_is_identity() {
        let pose = |x: f32| RigidPose::new(Vec3::new(x, 1.0, -0.5), Quat::from_rotation_y(x));
        let tp = ThreePoint {
            head: pose(0.1),
            left: pose(-0.3),
            right: pose(0.4),
        };
        let m = tp.mirrored();
        assert_eq!(m.left.position.x, -0.4);
        assert_eq!(m.right.position.x, 0.3);
        assert_eq!(m.head.position.x, -0.1);
        let back = m.mirrored();
        for (a, b) in back.points().iter().zip(tp.points()) {
            assert!((a.position - b.position).length() < 1e-6);
            assert!(a.rotation.dot(b.rotation).abs() > 1.0 - 1e-6);
        }
    }

    fn sample(yaw: f32, shift: Vec3) -> (ThreePoint, ThreePoint) {
        let turn = Quat::from_rotation_y(yaw);
        let make = |t: f32| ThreePoint {
            head: RigidPose::new(
                turn * Vec3::new(0.0, 1.6, 0.05 * t) + shift,
                turn * Quat::from_rotation_x(-0.3 - 0.1 * t),
            ),
            left: RigidPose::new(
                turn * Vec3::new(-0.3, 1.0 + 0.02 * t, -0.2) + shift,
                turn * Quat::from_rotation_z(0.2 * t),
            ),
            right: RigidPose::new(
                turn * Vec3::new(0.3, 1.1, -0.25) + shift,
                turn * Quat::from_rotation_y(0.1),
            ),
        };
        (make(0.0), make(1.0))
    }

    /// The mirrored user's features are the user's features mirrored.
    #[test]
    fn mirrored_features_are_the_mirrored_users_features() {
        for yaw in [0.0, 0.7, -2.5] {
            let (a, b) = sample(yaw, Vec3::new(0.4, 0.0, -1.0));
            let heading =
                |tp: &ThreePoint| HeadingFrame::from_head(tp.head.position, tp.head.rotation);
            let f = three_point_features(&a, &b, &heading(&b));
            let (ma, mb) = (a.mirrored(), b.mirrored());
            let expected = three_point_features(&ma, &mb, &heading(&mb));
            let mut got = [0.0; FEATURE_DIM];
            mirror_features(&f, &mut got);
            for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
                assert!((g - e).abs() < 1e-5, "yaw {yaw}, value {i}: {g} vs {e}");
            }
            assert!(
                f.iter().zip(&got).any(|(x, y)| (x - y).abs() > 1e-3),
                "not symmetric already"
            );
        }
    }

    #[test]
    fn layout_follows_agrol() {
        let (a, b) = sample(0.0, Vec3::ZERO);
        let frame = HeadingFrame::from_head(b.head.position, b.head.rotation);
        let f = three_point_features(&a, &b, &frame);
        // Head position (36..39) is straight above the origin.
        assert!((f[36] - 0.0).abs() < 1e-6 && (f[37] - 1.6).abs() < 1e-6 && f[38].abs() < 1e-6);
        // Left wrist delta (48..51) is the 2 cm rise.
        assert!((f[49] - 0.02).abs() < 1e-6);
        // Right wrist did not rotate: its velocity 6D (30..36) is the identity's.
        assert_eq!(&f[30..36], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        // Left wrist rotation velocity is 0.2 rad about Z.
        let v = crate::rotation::quat_from_6d(&f[24..30]);
        assert!(v.abs_diff_eq(Quat::from_rotation_z(0.2), 1e-5));
    }

    #[test]
    fn invariant_to_where_the_user_stands_and_faces() {
        let (a0, b0) = sample(0.0, Vec3::ZERO);
        let (a1, b1) = sample(2.3, Vec3::new(4.0, 0.0, -1.5));
        let f0 = three_point_features(
            &a0,
            &b0,
            &HeadingFrame::from_head(b0.head.position, b0.head.rotation),
        );
        let f1 = three_point_features(
            &a1,
            &b1,
            &HeadingFrame::from_head(b1.head.position, b1.head.rotation),
        );
        for k in 0..FEATURE_DIM {
            assert!(
                (f0[k] - f1[k]).abs() < 1e-4,
                "feature {k}: {} vs {}",
                f0[k],
                f1[k]
            );
        }
    }

    #[test]
    fn rigid_pose_compose_and_inverse() {
        let a = RigidPose::new(Vec3::new(1.0, 2.0, 3.0), Quat::from_rotation_y(0.5));
        let b = RigidPose::new(Vec3::new(0.0, 0.0, -0.1), Quat::from_rotation_x(0.2));
        let c = a.compose(&b);
        assert!((c.position - (a.position + a.rotation * b.position)).length() < 1e-6);
        let id = c.compose(&c.inverse());
        assert!(id.position.length() < 1e-5 && id.rotation.abs_diff_eq(Quat::IDENTITY, 1e-5));
    }
}

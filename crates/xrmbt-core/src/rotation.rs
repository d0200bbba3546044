//! Rotation conversions: continuous 6D (Zhou et al. 2019: the first two columns of the
//! rotation matrix) ⇄ matrix ⇄ quaternion ⇄ axis-angle, plus small helpers.

use glam::{Mat3, Quat, Vec3};

/// The 6D representation: first column then second column of the rotation matrix
/// (the layout AGRoL uses after `matrot2sixd`).
pub fn mat3_to_6d(m: &Mat3) -> [f32; 6] {
    [
        m.x_axis.x, m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.y, m.y_axis.z,
    ]
}

/// Gram–Schmidt back to a proper rotation. Degenerate input (zero or parallel columns)
/// falls back to the closest sensible frame instead of producing NaN.
pub fn mat3_from_6d(d: &[f32]) -> Mat3 {
    let a = Vec3::new(d[0], d[1], d[2]);
    let b = Vec3::new(d[3], d[4], d[5]);
    let x = a.try_normalize().unwrap_or(Vec3::X);
    let y_raw = b - x * x.dot(b);
    let y = y_raw
        .try_normalize()
        .unwrap_or_else(|| x.any_orthonormal_vector());
    let z = x.cross(y);
    Mat3::from_cols(x, y, z)
}

pub fn quat_to_6d(q: Quat) -> [f32; 6] {
    mat3_to_6d(&Mat3::from_quat(q))
}

pub fn quat_from_6d(d: &[f32]) -> Quat {
    Quat::from_mat3(&mat3_from_6d(d)).normalize()
}

/// Axis-angle vector (axis × angle, angle in [0, π]).
pub fn quat_to_axis_angle(q: Quat) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let (axis, angle) = q.normalize().to_axis_angle();
    if angle.is_finite() {
        axis * angle
    } else {
        Vec3::ZERO
    }
}

pub fn quat_from_axis_angle(v: Vec3) -> Quat {
    let angle = v.length();
    if angle < 1e-12 {
        Quat::IDENTITY
    } else {
        Quat::from_axis_angle(v / angle, angle)
    }
}

/// Shortest-arc rotation taking direction `from` onto direction `to`.
pub fn rotation_between(from: Vec3, to: Vec3) -> Quat {
    match (from.try_normalize(), to.try_normalize()) {
        (Some(a), Some(b)) => Quat::from_rotation_arc(a, b),
        _ => Quat::IDENTITY,
    }
}

/// Angle in radians between two rotations.
pub fn angle_between(a: Quat, b: Quat) -> f32 {
    let d = (a.normalize().dot(b.normalize())).abs().min(1.0);
    2.0 * d.acos()
}

/// Reflection of a rotation through the YZ plane (x → −x): R' = M R M with M = diag(−1, 1, 1).
pub fn mirror_quat_x(q: Quat) -> Quat {
    Quat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

/// [`mirror_quat_x`] in the 6D layout: M R M's first two columns are (c0.x, −c0.y, −c0.z) and
/// (−c1.x, c1.y, c1.z).
pub fn mirror_6d(d: &[f32]) -> [f32; 6] {
    [d[0], -d[1], -d[2], -d[3], d[4], d[5]]
}

/// A difference of two angles in [−π, π] (so within [−2π, 2π]) wrapped into [−π, π], like
/// AGRoL does component-wise.
pub fn wrap_angle(mut d: f32) -> f32 {
    use std::f32::consts::PI;
    if d > PI {
        d -= 2.0 * PI;
    }
    if d < -PI {
        d += 2.0 * PI;
    }
    d
}

/// Yaw (rotation about +Y) of a rotation's forward axis (−Z), in radians; 0 = facing −Z.
pub fn yaw_of(q: Quat) -> f32 {
    yaw_of_direction(q * Vec3::NEG_Z)
}

/// Yaw (rotation about +Y) of a direction, in radians; 0 = along −Z.
pub fn yaw_of_direction(f: Vec3) -> f32 {
    (-f.x).atan2(-f.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rng;

    pub(crate) fn random_quat(rng: &mut Rng) -> Quat {
        Quat::from_xyzw(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize()
    }

    #[test]
    fn six_d_round_trip() {
        let mut rng = Rng::new(1);
        for _ in 0..1000 {
            let q = random_quat(&mut rng);
            let back = quat_from_6d(&quat_to_6d(q));
            assert!(angle_between(q, back) < 1e-3, "{q:?} {back:?}");
            let m = Mat3::from_quat(q);
            let m2 = mat3_from_6d(&mat3_to_6d(&m));
            assert!((m - m2).abs_diff_eq(Mat3::ZERO, 1e-5));
        }
    }

    #[test]
    fn six_d_projects_noisy_input_to_a_rotation() {
        let m = mat3_from_6d(&[2.0, 0.1, 0.0, 0.3, 3.0, 0.0]);
        assert!((m.determinant() - 1.0).abs() < 1e-5);
        assert!((m.x_axis - Vec3::X).length() < 0.06);
        let degenerate = mat3_from_6d(&[0.0; 6]);
        assert!((degenerate.determinant() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn axis_angle_round_trip() {
        let mut rng = Rng::new(2);
        for _ in 0..1000 {
            let q = random_quat(&mut rng);
            let v = quat_to_axis_angle(q);
            assert!(v.length() <= std::f32::consts::PI + 1e-5);
            assert!(angle_between(q, quat_from_axis_angle(v)) < 1e-3);
        }
        let q = Quat::from_rotation_y(0.5);
        assert!((quat_to_axis_angle(q) - Vec3::new(0.0, 0.5, 0.0)).length() < 1e-6);
    }

    #[test]
    fn mirror_matches_matrix_reflection() {
        let mut rng = Rng::new(3);
        let m = Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0));
        for _ in 0..100 {
            let q = random_quat(&mut rng);
            let expect = m * Mat3::from_quat(q) * m;
            let got = Mat3::from_quat(mirror_quat_x(q));
            assert!((expect - got).abs_diff_eq(Mat3::ZERO, 1e-5));
        }
    }

    #[test]
    fn yaw_convention() {
        assert!(yaw_of(Quat::IDENTITY).abs() < 1e-6);
        // Turning left (counter-clockwise seen from above) is a positive rotation about +Y.
        let q = Quat::from_rotation_y(0.7);
        assert!((yaw_of(q) - 0.7).abs() < 1e-5);
        // Pitch does not change yaw.
        let q = Quat::from_rotation_y(-1.2) * Quat::from_rotation_x(-0.6);
        assert!((yaw_of(q) + 1.2).abs() < 1e-5);
    }

    #[test]
    fn rotation_between_maps_directions() {
        let q = rotation_between(Vec3::Y, Vec3::new(1.0, 1.0, 0.0));
        assert!((q * Vec3::Y - Vec3::new(1.0, 1.0, 0.0).normalize()).length() < 1e-6);
        assert_eq!(rotation_between(Vec3::ZERO, Vec3::X), Quat::IDENTITY);
    }
}

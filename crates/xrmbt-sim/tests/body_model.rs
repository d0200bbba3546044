//! The Anny body: shapes, joints that follow them, skinning. Skips without the wheel
//! (`scripts/fetch-anny.sh` fetches it; CI runs that first).

use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::skeleton::{Joint, NUM_JOINTS};
use xrmbt_core::Rng;
use xrmbt_sim::anny::find_wheel;
use xrmbt_sim::body::{BodyModel, BodyShape};

fn model() -> Option<BodyModel> {
    match find_wheel() {
        Some(w) => Some(BodyModel::load(&w).unwrap()),
        None => {
            eprintln!("SKIPPED: no Anny wheel (run scripts/fetch-anny.sh or set XRMBT_ANNY_WHEEL)");
            None
        }
    }
}

#[test]
fn bodies_are_adults_with_a_t_pose_skeleton_that_follows_the_shape() {
    let Some(mut m) = model() else { return };
    let avg = m.body(&BodyShape::AVERAGE).unwrap();
    assert!(
        (1.5..1.9).contains(&avg.height),
        "average height {}",
        avg.height
    );
    let rest = avg.skeleton.rest_positions(Vec3::ZERO);
    assert!(rest[Joint::LWrist.index()].x < -0.5 && rest[Joint::RWrist.index()].x > 0.5);
    assert!((rest[Joint::LWrist.index()].y - rest[Joint::LShoulder.index()].y).abs() < 0.02);
    // The bind pose is MakeHuman's A-pose: wrists well below the shoulders.
    let b = avg.bind.positions;
    assert!(b[Joint::LWrist.index()].y < b[Joint::LShoulder.index()].y - 0.2);
    assert!(b[Joint::LWrist.index()].x < 0.0, "left is −X");
    assert!(
        b[Joint::LFoot.index()].z < b[Joint::LAnkle.index()].z,
        "faces −Z"
    );

    let mut rng = Rng::new(11);
    let mut heights = Vec::new();
    for _ in 0..6 {
        let shape = BodyShape::random_adult(&mut rng);
        let body = m.body(&shape).unwrap();
        assert!(
            (1.45..2.05).contains(&body.height),
            "{shape:?}: {}",
            body.height
        );
        // Leg length grows with height.
        heights.push((body.height, body.skeleton.leg_length()));
    }
    heights.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert!(heights.last().unwrap().1 > heights[0].1);
    assert!(m
        .body(&BodyShape {
            gender: 2.0,
            ..BodyShape::AVERAGE
        })
        .is_err());
}

#[test]
fn skinning_the_bind_pose_is_the_identity_and_follows_joints() {
    let Some(mut m) = model() else { return };
    let body = m.body(&BodyShape::AVERAGE).unwrap();
    let mut out = Vec::new();
    body.skin(&body.bind, &mut out);
    let err = body
        .vertices
        .iter()
        .zip(&out)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    assert!(err < 1e-4, "bind-pose skinning moved a vertex by {err}");
    // Bend the left elbow: left-hand vertices move, right-hand ones stay.
    let mut local = body.bind_local;
    local[Joint::LElbow.index()] *= Quat::from_rotation_y(-1.2);
    let pose = body.skeleton.forward(body.bind.positions[0], &local);
    body.skin(&pose, &mut out);
    let labels = body.vertex_joint();
    let moved = |j: usize| {
        let (n, s) = labels
            .iter()
            .zip(body.vertices.iter().zip(&out))
            .filter(|(l, _)| **l as usize == j)
            .fold((0, 0.0), |(n, s), (_, (a, b))| {
                (n + 1, s + (*a - *b).length())
            });
        s / n.max(1) as f32
    };
    assert!(moved(Joint::LWrist.index()) > 0.1);
    assert!(moved(Joint::RWrist.index()) < 1e-4);
    let small = body.decimated(0.03);
    assert!(
        small.vertices.len() < body.vertices.len() / 3,
        "{} vertices",
        small.vertices.len()
    );
    assert!(small.triangles.len() > 1000);
    assert!(small
        .weights
        .iter()
        .all(|w| (w.iter().map(|x| x.1).sum::<f32>() - 1.0).abs() < 1e-4));
    assert_eq!(NUM_JOINTS, 22);
}

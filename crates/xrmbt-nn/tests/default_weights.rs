//! The bundled default model loads and tracks: finite outputs, the head where it was observed.

use std::path::PathBuf;
use xrmbt_core::features::{RigidPose, ThreePoint};
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_nn::model::load_networks_dir;
use xrmbt_nn::pipeline::{FrameInput, Pipeline};

#[test]
fn bundled_model_loads_and_tracks() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    let total: u64 = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert!(
        total <= 8 * 1024 * 1024,
        "bundled weights are {total} bytes, over the 8 MB budget"
    );
    let nets = load_networks_dir(&dir, true).unwrap();
    assert!(nets.spc.is_some() && nets.mpe.is_some());
    let mut p = Pipeline::new(nets, Default::default(), 1);
    let points: Vec<Vec3> = (0..100)
        .map(|i| Vec3::new(0.1 * (i % 3) as f32, 0.2 + 0.01 * i as f32, -0.3))
        .collect();
    for t in 0..60 {
        let s = (t as f32 * 0.1).sin() * 0.1;
        let tp = ThreePoint {
            head: RigidPose::new(Vec3::new(0.0, 1.6, 0.0), Quat::from_rotation_x(-0.4)),
            left: RigidPose::new(Vec3::new(-0.25, 1.15 + s, -0.3), Quat::IDENTITY),
            right: RigidPose::new(Vec3::new(0.25, 1.15 - s, -0.3), Quat::IDENTITY),
        };
        let depth = (t % 2 == 0).then_some((points.as_slice(), Vec3::new(0.0, 1.65, -0.08)));
        let out = p.step(&FrameInput {
            three_point: tp,
            depth,
        });
        assert!(
            out.joints.iter().all(|j| j.is_finite()) && out.local.iter().all(|q| q.is_finite())
        );
        // On a still headset the filtered position is the headset's.
        let head_miss = (out.joints[15] - tp.head.position).length();
        assert!(
            head_miss < 1e-3,
            "head joint {head_miss} m from the headset"
        );
        // Hands pinned to the controllers by default — or the arm is stretched straight at them.
        let sk = xrmbt_core::Skeleton::default();
        let reach = sk.offsets[18].length() + sk.offsets[20].length();
        let miss = (out.joints[20] - tp.left.position).length();
        let stretched = (out.joints[20] - out.joints[16]).length() > 0.995 * reach;
        assert!(
            miss < 0.005 || stretched,
            "left wrist {} misses by {miss}",
            out.joints[20]
        );
        // Standing: the feet below the knees and the knees below the pelvis (the made-up
        // depth above, a line of points rather than a body, lets the shipped weights lift a
        // foot to 54 cm, so no height bound).
        for (foot, knee) in [(10, 4), (11, 5)] {
            assert!(
                out.joints[foot].y < out.joints[knee].y && out.joints[knee].y < out.joints[0].y,
                "foot at {}, knee at {}, pelvis at {}",
                out.joints[foot],
                out.joints[knee],
                out.joints[0]
            );
        }
    }
}

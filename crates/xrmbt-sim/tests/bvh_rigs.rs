//! BVH rigs named as the community CMU conversions name them (MotionBuilder-friendly and
//! 3dsMax-friendly), written by the test from a known skeleton and motion, imported back.

use xrmbt_core::glam::Vec3;
use xrmbt_sim::bvh;

/// (name, parent, offset in cm) of a 31-joint CMU-style rig, Y up, facing +Z, left at +X.
fn cmu_rig(three_ds_max: bool) -> Vec<(&'static str, Option<usize>, [f32; 3])> {
    let (hip, knee, ankle, toe) = if three_ds_max {
        (
            ["LeftHip", "RightHip"],
            ["LeftKnee", "RightKnee"],
            ["LeftAnkle", "RightAnkle"],
            ["LeftToe", "RightToe"],
        )
    } else {
        (
            ["LeftUpLeg", "RightUpLeg"],
            ["LeftLeg", "RightLeg"],
            ["LeftFoot", "RightFoot"],
            ["LeftToeBase", "RightToeBase"],
        )
    };
    let (collar, shoulder, elbow, wrist) = if three_ds_max {
        (
            ["LeftCollar", "RightCollar"],
            ["LeftShoulder", "RightShoulder"],
            ["LeftElbow", "RightElbow"],
            ["LeftWrist", "RightWrist"],
        )
    } else {
        (
            ["LeftShoulder", "RightShoulder"],
            ["LeftArm", "RightArm"],
            ["LeftForeArm", "RightForeArm"],
            ["LeftHand", "RightHand"],
        )
    };
    let mut j: Vec<(&'static str, Option<usize>, [f32; 3])> = vec![("Hips", None, [0.0, 0.0, 0.0])];
    for (side, s) in [(0usize, 1.0f32), (1, -1.0)] {
        let base = j.len();
        j.push((
            if side == 0 { "LHipJoint" } else { "RHipJoint" },
            Some(0),
            [0.0, 0.0, 0.0],
        ));
        j.push((hip[side], Some(base), [s * 9.0, -8.0, 0.0]));
        j.push((knee[side], Some(base + 1), [0.0, -42.0, 0.0]));
        j.push((ankle[side], Some(base + 2), [0.0, -41.0, 0.0]));
        j.push((toe[side], Some(base + 3), [0.0, -6.0, 13.0]));
    }
    let lower_back = j.len();
    j.push(("LowerBack", Some(0), [0.0, 0.0, 0.0]));
    j.push(("Spine", Some(lower_back), [0.0, 11.0, 0.0]));
    j.push(("Spine1", Some(lower_back + 1), [0.0, 19.0, 0.0]));
    let spine1 = lower_back + 2;
    j.push(("Neck", Some(spine1), [0.0, 21.0, 0.0]));
    j.push(("Neck1", Some(spine1 + 1), [0.0, 5.0, 0.0]));
    j.push(("Head", Some(spine1 + 2), [0.0, 5.0, 0.0]));
    for (side, s) in [(0usize, 1.0f32), (1, -1.0)] {
        let base = j.len();
        j.push((collar[side], Some(spine1), [s * 7.0, 12.0, 0.0]));
        j.push((shoulder[side], Some(base), [s * 12.0, 0.0, 0.0]));
        j.push((elbow[side], Some(base + 1), [s * 27.0, 0.0, 0.0]));
        j.push((wrist[side], Some(base + 2), [s * 25.0, 0.0, 0.0]));
        j.push((
            if side == 0 {
                "LeftFingerBase"
            } else {
                "RightFingerBase"
            },
            Some(base + 3),
            [s * 5.0, 0.0, 0.0],
        ));
        j.push((
            if side == 0 { "LThumb" } else { "RThumb" },
            Some(base + 3),
            [s * 2.0, 0.0, 3.0],
        ));
    }
    j
}

fn write_bvh(
    rig: &[(&str, Option<usize>, [f32; 3])],
    frames: &[Vec<[f32; 3]>],
    root: &[[f32; 3]],
) -> String {
    fn emit(rig: &[(&str, Option<usize>, [f32; 3])], j: usize, depth: usize, out: &mut String) {
        let pad = "  ".repeat(depth);
        let (name, parent, o) = rig[j];
        let kind = if parent.is_none() { "ROOT" } else { "JOINT" };
        out.push_str(&format!(
            "{pad}{kind} {name}\n{pad}{{\n{pad}  OFFSET {} {} {}\n",
            o[0], o[1], o[2]
        ));
        if parent.is_none() {
            out.push_str(&format!(
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
            ));
        } else {
            out.push_str(&format!(
                "{pad}  CHANNELS 3 Zrotation Yrotation Xrotation\n"
            ));
        }
        let children: Vec<usize> = (0..rig.len()).filter(|&c| rig[c].1 == Some(j)).collect();
        if children.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 10 0\n{pad}  }}\n"
            ));
        }
        for c in children {
            emit(rig, c, depth + 1, out);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut text = String::from("HIERARCHY\n");
    emit(rig, 0, 0, &mut text);
    // Channel order follows the emitted (depth-first) order.
    let mut order = Vec::new();
    fn visit(rig: &[(&str, Option<usize>, [f32; 3])], j: usize, order: &mut Vec<usize>) {
        order.push(j);
        for c in (0..rig.len()).filter(|&c| rig[c].1 == Some(j)) {
            visit(rig, c, order);
        }
    }
    visit(rig, 0, &mut order);
    text.push_str(&format!(
        "MOTION\nFrames: {}\nFrame Time: 0.0083333\n",
        frames.len()
    ));
    for (f, r) in frames.iter().zip(root) {
        let mut row = vec![r[0], r[1], r[2]];
        for &j in &order {
            row.extend_from_slice(&f[j]);
        }
        text.push_str(
            &row.iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(" "),
        );
        text.push('\n');
    }
    text
}

fn check_variant(three_ds_max: bool) {
    let rig = cmu_rig(three_ds_max);
    let index = |name: &str| rig.iter().position(|j| j.0 == name).unwrap();
    let n = 240; // 2 s at 120 fps
    let mut frames = Vec::new();
    let mut root = Vec::new();
    for t in 0..n {
        let phase = t as f32 / n as f32 * std::f32::consts::TAU;
        let mut f = vec![[0.0f32; 3]; rig.len()];
        // ZYX degrees: swing the left knee, raise the right arm, turn the body.
        f[index(if three_ds_max { "LeftKnee" } else { "LeftLeg" })] =
            [0.0, 0.0, 40.0 * (1.0 - phase.cos())];
        f[index(if three_ds_max {
            "RightShoulder"
        } else {
            "RightArm"
        })] = [-60.0 * phase.sin().abs(), 0.0, 0.0];
        f[0] = [0.0, 30.0 * phase.sin(), 0.0];
        frames.push(f);
        root.push([10.0 * phase.sin(), 96.0, 50.0 * t as f32 / n as f32]);
    }
    let text = write_bvh(&rig, &frames, &root);
    let dir = std::env::temp_dir().join(format!("xrmbt-bvh-{}-{three_ds_max}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("99_01.bvh");
    std::fs::write(&path, &text).unwrap();
    let clip = bvh::load(&path).unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_dir_all(&dir).ok();

    assert_eq!(clip.frames(), 120, "120 fps resampled to 60");
    let s = clip.stats();
    assert!((1.6..1.9).contains(&s.height_m), "height {}", s.height_m);
    // The knee bend came through as a knee bend on the canonical skeleton.
    let t = 60; // phase π: knee at 80°
    let pose = clip.pose(t);
    let thigh = (pose.positions[4] - pose.positions[1]).normalize();
    let shin = (pose.positions[7] - pose.positions[4]).normalize();
    let knee_angle = thigh.angle_between(shin).to_degrees();
    assert!((knee_angle - 80.0).abs() < 3.0, "knee {knee_angle}");
    // The right arm was raised (at a quarter of the cycle, −60° about Z), not the left.
    let pose = clip.pose(30);
    let r_arm = (pose.positions[19] - pose.positions[17]).normalize();
    let l_arm = (pose.positions[18] - pose.positions[16]).normalize();
    assert!(
        (r_arm.y.asin().to_degrees().abs() - 60.0).abs() < 3.0,
        "right arm {r_arm}"
    );
    assert!(l_arm.y.abs() < 0.05, "left arm {l_arm}");
    // Facing: the file faces +Z; the canonical clip faces −Z at yaw 0 with the left at −X.
    let rest = clip.skeleton.rest_positions(Vec3::ZERO);
    assert!(rest[16].x < 0.0);
}

#[test]
fn motionbuilder_friendly_cmu_bvh() {
    check_variant(false);
}

#[test]
fn three_ds_max_friendly_cmu_bvh() {
    check_variant(true);
}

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
    // 3dsMax-friendly: lowerback, Chest, Chest2 (the collars' parent), LowerNeck, Neck.
    let spine = if three_ds_max {
        ["LowerBack", "Chest", "Chest2", "LowerNeck", "Neck"]
    } else {
        ["LowerBack", "Spine", "Spine1", "Neck", "Neck1"]
    };
    let lower_back = j.len();
    j.push((spine[0], Some(0), [0.0, 0.0, 0.0]));
    j.push((spine[1], Some(lower_back), [0.0, 11.0, 0.0]));
    j.push((spine[2], Some(lower_back + 1), [0.0, 19.0, 0.0]));
    let spine1 = lower_back + 2;
    j.push((spine[3], Some(spine1), [0.0, 21.0, 0.0]));
    j.push((spine[4], Some(spine1 + 1), [0.0, 5.0, 0.0]));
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

/// A BVH file of the rig: channels Z Y X, rotations in degrees, `frame_time` seconds apart,
/// every leaf joint ending at its `end_site` offset.
fn write_bvh(
    rig: &[(&str, Option<usize>, [f32; 3])],
    frames: &[Vec<[f32; 3]>],
    root: &[[f32; 3]],
    frame_time: f32,
    end_site: &dyn Fn(&str) -> [f32; 3],
) -> String {
    fn emit(
        rig: &[(&str, Option<usize>, [f32; 3])],
        j: usize,
        depth: usize,
        end_site: &dyn Fn(&str) -> [f32; 3],
        out: &mut String,
    ) {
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
            let e = end_site(name);
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {} {} {}\n{pad}  }}\n",
                e[0], e[1], e[2]
            ));
        }
        for c in children {
            emit(rig, c, depth + 1, end_site, out);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut text = String::from("HIERARCHY\n");
    emit(rig, 0, 0, end_site, &mut text);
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
        "MOTION\nFrames: {}\nFrame Time: {frame_time}\n",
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
    let text = write_bvh(&rig, &frames, &root, 0.0083333, &|_| [0.0, 10.0, 0.0]);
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

// Hand-written rigs with other spines and feet than the canonical skeleton. Each is built in
// the canonical convention (Y up, facing −Z, left at −X, cm) with its bones along the
// canonical rest directions, so a known canonical pose has a known source pose: the
// canonical joints the rig has get their rotation as is, an extra joint's rotation is undone
// by the joint below it, and a chain with fewer joints carries the product of the canonical
// rotations it stands for.

use xrmbt_core::glam::{EulerRot, Quat};

/// (name, parent's name, offset in cm); the root's parent is "".
type Spec = (&'static str, &'static str, [f32; 3]);

/// The canonical pose the rigs are posed in: local rotations (ZYX degrees) of the 22 joints.
/// Spine2 and spine3 carry the same rotation and the feet none, as a two-joint spine and a
/// foot without toes can show; the arms hang, so no frame is mistaken for the rest T-pose.
fn known_pose() -> [Quat; 22] {
    let d = |z: f32, y: f32, x: f32| {
        Quat::from_euler(
            EulerRot::ZYX,
            z.to_radians(),
            y.to_radians(),
            x.to_radians(),
        )
    };
    [
        d(3.0, 20.0, 5.0),    // pelvis
        d(4.0, 6.0, -30.0),   // l_hip
        d(-3.0, -5.0, 15.0),  // r_hip
        d(2.0, 4.0, 10.0),    // spine1
        d(0.0, 2.0, 40.0),    // l_knee
        d(0.0, -3.0, 20.0),   // r_knee
        d(8.0, 3.0, 5.0),     // spine2
        d(5.0, 0.0, -10.0),   // l_ankle
        d(-4.0, 6.0, 8.0),    // r_ankle
        d(8.0, 3.0, 5.0),     // spine3
        Quat::IDENTITY,       // l_foot
        Quat::IDENTITY,       // r_foot
        d(0.0, 15.0, 6.0),    // neck
        d(10.0, 2.0, 0.0),    // l_collar
        d(-10.0, -2.0, 0.0),  // r_collar
        d(3.0, -8.0, -10.0),  // head
        d(70.0, 10.0, 5.0),   // l_shoulder
        d(-70.0, -12.0, 5.0), // r_shoulder
        d(0.0, -30.0, 0.0),   // l_elbow
        d(0.0, 35.0, 0.0),    // r_elbow
        d(5.0, 0.0, 20.0),    // l_wrist
        d(-5.0, 0.0, 15.0),   // r_wrist
    ]
}

/// Mixamo's (and CMU MotionBuilder-friendly) names for [`limbs`].
const MIXAMO_LIMBS: [[&str; 2]; 7] = [
    ["LeftUpLeg", "RightUpLeg"],
    ["LeftLeg", "RightLeg"],
    ["LeftFoot", "RightFoot"],
    ["LeftShoulder", "RightShoulder"],
    ["LeftArm", "RightArm"],
    ["LeftForeArm", "RightForeArm"],
    ["LeftHand", "RightHand"],
];

/// Legs and arms named `names[k][side]` for hip, knee, ankle, collar, shoulder, elbow, wrist,
/// on the canonical bone lengths; the collars hang from `collar_parent`.
fn limbs(
    pelvis: &'static str,
    collar_parent: &'static str,
    names: [[&'static str; 2]; 7],
    collar_offset_y: f32,
) -> Vec<Spec> {
    let mut out = Vec::new();
    for (side, s) in [(0, -1.0f32), (1, 1.0)] {
        let [hip, knee, ankle, collar, shoulder, elbow, wrist] = names.map(|n| n[side]);
        out.extend([
            (hip, pelvis, [s * 9.0, -8.0, 0.0]),
            (knee, hip, [0.0, -40.0, 0.0]),
            (ankle, knee, [0.0, -41.0, 0.0]),
            (collar, collar_parent, [s * 7.0, collar_offset_y, 0.0]),
            (shoulder, collar, [s * 12.0, 0.0, 0.0]),
            (elbow, shoulder, [s * 26.0, 0.0, 0.0]),
            (wrist, elbow, [s * 25.0, 0.0, 0.0]),
        ]);
    }
    out
}

/// Write the rig posed by `local` (per joint name; identity where absent) as a 60 fps BVH,
/// `frames` times, import it and return the clip. With `prepended`, the file starts as the
/// Daz-friendly conversion's do: a rest T-pose frame, then one halfway to the pose.
fn import_posed(
    tag: &str,
    spec: &[Spec],
    local: &dyn Fn(&str) -> Quat,
    end_site: &dyn Fn(&str) -> [f32; 3],
    frames: usize,
    prepended: bool,
) -> xrmbt_sim::motion::MotionClip {
    let rig: Vec<(&str, Option<usize>, [f32; 3])> = spec
        .iter()
        .map(|&(name, parent, offset)| (name, spec.iter().position(|s| s.0 == parent), offset))
        .collect();
    let euler = |q: Quat| {
        let (z, y, x) = q.to_euler(EulerRot::ZYX);
        [z.to_degrees(), y.to_degrees(), x.to_degrees()]
    };
    let posed: Vec<[f32; 3]> = spec.iter().map(|s| euler(local(s.0))).collect();
    let mut rows = vec![posed; frames];
    if prepended {
        let halfway = spec
            .iter()
            .map(|s| euler(Quat::IDENTITY.slerp(local(s.0), 0.5)))
            .collect();
        rows.splice(0..0, [vec![[0.0; 3]; spec.len()], halfway]);
    }
    let root = vec![[0.0, 97.0, 0.0]; rows.len()];
    let text = write_bvh(&rig, &rows, &root, 1.0 / 60.0, end_site);
    let dir = std::env::temp_dir().join(format!("xrmbt-rig-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("99_02.bvh");
    std::fs::write(&path, &text).unwrap();
    let clip = bvh::load(&path).unwrap_or_else(|e| panic!("{tag}: {e}"));
    std::fs::remove_dir_all(&dir).ok();
    clip
}

/// Every canonical joint of every frame within 1° of the known pose.
fn assert_known_pose(tag: &str, clip: &xrmbt_sim::motion::MotionClip, frames: usize) {
    assert_eq!(clip.frames(), frames, "{tag}: frames");
    let want = known_pose();
    for (t, local) in clip.local.iter().enumerate() {
        for j in 0..22 {
            let err = local[j].angle_between(want[j]).to_degrees();
            assert!(
                err < 1.0,
                "{tag}: frame {t}, {} off by {err:.2}°",
                xrmbt_core::JOINT_NAMES[j]
            );
        }
    }
}

/// Daz-friendly naming: two spine joints (abdomen, chest), buttocks above the thighs, feet
/// with only an end site below them, eyes and fingers; a prepended rest T-pose first frame.
#[test]
fn two_spine_joints_no_toes_and_extra_finger_and_eye_joints() {
    let mut spec: Vec<Spec> = vec![
        ("hip", "", [0.0, 0.0, 0.0]),
        ("abdomen", "hip", [0.0, 11.0, 0.0]),
        ("chest", "abdomen", [0.0, 13.0, 0.0]),
        ("neck", "chest", [0.0, 27.0, 0.0]),
        ("head", "neck", [0.0, 9.0, 0.0]),
        ("leftEye", "head", [-3.0, 8.0, -8.0]),
        ("rightEye", "head", [3.0, 8.0, -8.0]),
        ("lButtock", "hip", [-9.0, -4.0, 0.0]),
        ("rButtock", "hip", [9.0, -4.0, 0.0]),
    ];
    let mut legs_and_arms = limbs(
        "hip",
        "chest",
        [
            ["lThigh", "rThigh"],
            ["lShin", "rShin"],
            ["lFoot", "rFoot"],
            ["lCollar", "rCollar"],
            ["lShldr", "rShldr"],
            ["lForeArm", "rForeArm"],
            ["lHand", "rHand"],
        ],
        18.0,
    );
    // The thighs hang from the buttocks, 4 cm below them, where the canonical hips are.
    for s in &mut legs_and_arms {
        if s.0.ends_with("Thigh") {
            s.1 = if s.0.starts_with('l') {
                "lButtock"
            } else {
                "rButtock"
            };
            s.2[1] = -4.0;
            s.2[0] = 0.0;
        }
    }
    spec.extend(legs_and_arms);
    for (hand, s) in [("lHand", -1.0f32), ("rHand", 1.0)] {
        let side = &hand[..1];
        let name = |n: &str| -> &'static str { format!("{side}{n}").leak() };
        spec.extend([
            (name("Thumb1"), hand, [s * 2.0, 0.0, -3.0]),
            (name("Index1"), hand, [s * 8.0, 0.0, -2.0]),
            (name("Index2"), name("Index1"), [s * 3.0, 0.0, 0.0]),
        ]);
    }
    let want = known_pose();
    let buttock = Quat::from_rotation_x(0.3) * Quat::from_rotation_z(0.2);
    let local = |name: &str| match name {
        "hip" => want[0],
        "abdomen" => want[3],
        "chest" => want[6] * want[9],
        "neck" => want[12],
        "head" => want[15],
        "lButtock" | "rButtock" => buttock,
        "lThigh" => buttock.inverse() * want[1],
        "rThigh" => buttock.inverse() * want[2],
        "lShin" => want[4],
        "rShin" => want[5],
        "lFoot" => want[7],
        "rFoot" => want[8],
        "lCollar" => want[13],
        "rCollar" => want[14],
        "lShldr" => want[16],
        "rShldr" => want[17],
        "lForeArm" => want[18],
        "rForeArm" => want[19],
        "lHand" => want[20],
        "rHand" => want[21],
        // Fingers and eyes move; nothing canonical may follow them.
        _ => Quat::from_rotation_y(0.5) * Quat::from_rotation_x(0.4),
    };
    // The toe ball where the canonical foot joint is; the eyes and fingers end 1 cm on.
    let end_site = |name: &str| match name {
        "lFoot" | "rFoot" => [0.0, -6.0, -13.0],
        _ => [0.0, 0.0, -1.0],
    };
    // The rest frame and the frame blended from it are dropped.
    let clip = import_posed("daz", &spec, &local, &end_site, 3, true);
    assert_known_pose("daz", &clip, 3);
    // The foot joint sits at the end site: 14.3 cm from the ankle, as the canonical foot.
    let rest = clip.skeleton.offsets;
    assert!((rest[10].length() - 0.143).abs() < 1e-3, "{}", rest[10]);
}

/// Four spine joints and a lower neck (Hips, LowerBack, Spine, Chest, Chest2, LowerNeck, Neck,
/// Head): the extra spine and neck joints' rotations fold into the canonical joints above.
#[test]
fn four_spine_joints_and_a_lower_neck() {
    let mut spec: Vec<Spec> = vec![
        ("Hips", "", [0.0, 0.0, 0.0]),
        ("LowerBack", "Hips", [0.0, 11.0, 0.0]),
        ("Spine", "LowerBack", [0.0, 6.5, 0.0]),
        ("Chest", "Spine", [0.0, 6.5, 0.0]),
        ("Chest2", "Chest", [0.0, 6.0, 0.0]),
        ("LowerNeck", "Chest2", [0.0, 10.5, 0.0]),
        ("Neck", "LowerNeck", [0.0, 10.5, 0.0]),
        ("Head", "Neck", [0.0, 9.0, 0.0]),
    ];
    spec.extend(limbs("Hips", "Chest2", MIXAMO_LIMBS, 12.0));
    spec.extend([
        ("LeftToeBase", "LeftFoot", [0.0, -6.0, -13.0]),
        ("RightToeBase", "RightFoot", [0.0, -6.0, -13.0]),
    ]);
    let want = known_pose();
    let (bend, nod) = (Quat::from_rotation_x(0.25), Quat::from_rotation_z(-0.2));
    let names = [
        "Hips",
        "LeftUpLeg",
        "RightUpLeg",
        "LowerBack",
        "LeftLeg",
        "RightLeg",
        "Chest",
        "LeftFoot",
        "RightFoot",
        "Chest2",
        "LeftToeBase",
        "RightToeBase",
        "LowerNeck",
        "LeftShoulder",
        "RightShoulder",
        "Head",
        "LeftArm",
        "RightArm",
        "LeftForeArm",
        "RightForeArm",
        "LeftHand",
        "RightHand",
    ];
    let local = |name: &str| match name {
        "Spine" => bend,
        "Chest" => bend.inverse() * want[6],
        "Neck" => nod,
        "Head" => nod.inverse() * want[15],
        n => names
            .iter()
            .position(|&c| c == n)
            .map_or(Quat::IDENTITY, |j| want[j]),
    };
    let clip = import_posed("four", &spec, &local, &|_| [0.0, 10.0, 0.0], 2, false);
    assert_known_pose("four", &clip, 2);
}

/// One spine joint and no neck (Hips, Spine, Head): the four canonical joints share the
/// spine's rotation equally.
#[test]
fn one_spine_joint_and_no_neck() {
    let mut spec: Vec<Spec> = vec![
        ("Hips", "", [0.0, 0.0, 0.0]),
        ("Spine", "Hips", [0.0, 11.0, 0.0]),
        ("Head", "Spine", [0.0, 40.0, 0.0]),
    ];
    spec.extend(limbs("Hips", "Spine", MIXAMO_LIMBS, 30.0));
    // A pose whose spine and neck joints all turn alike, as one spine joint can show.
    let share = Quat::from_rotation_x(0.1) * Quat::from_rotation_y(0.05);
    let mut want = known_pose();
    for j in [3, 6, 9, 12] {
        want[j] = share;
    }
    let local = |name: &str| match name {
        "Hips" => want[0],
        "Spine" => share * share * share * share,
        // The collars' parent is now the whole chain: undo what the canonical neck carries.
        "LeftShoulder" => share.inverse() * want[13],
        "RightShoulder" => share.inverse() * want[14],
        "Head" => want[15],
        _ => Quat::IDENTITY,
    };
    let clip = import_posed(
        "one",
        &spec,
        &local,
        &|n| {
            if n.ends_with("Foot") {
                [0.0, -6.0, -13.0]
            } else {
                [0.0, 10.0, 0.0]
            }
        },
        1,
        false,
    );
    assert_eq!(clip.frames(), 1);
    for j in [0, 3, 6, 9, 12, 13, 14, 15] {
        let err = clip.local[0][j].angle_between(want[j]).to_degrees();
        assert!(err < 1.0, "{} off by {err:.2}°", xrmbt_core::JOINT_NAMES[j]);
    }
}

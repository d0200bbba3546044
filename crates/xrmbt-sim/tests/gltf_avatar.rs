//! The avatar `.glb`: a valid container whose skin, skinned the way glTF loaders skin it
//! (joint world matrix × inverse bind matrix), puts the mesh where the body model's own
//! skinning puts it — at rest and in a pose. Skips without the Anny wheel.

use xrmbt_core::glam::{Mat4, Quat, Vec3};
use xrmbt_core::skeleton::NUM_JOINTS;
use xrmbt_core::{JOINT_NAMES, PARENTS};
use xrmbt_sim::anny::find_wheel;
use xrmbt_sim::body::{BodyModel, BodyShape};
use xrmbt_sim::gltf::body_glb;

fn u32_at(b: &[u8], at: usize) -> usize {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize
}

/// The JSON and binary chunks of a GLB, checking the header and the chunk framing.
fn chunks(glb: &[u8]) -> (serde_json::Value, &[u8]) {
    assert_eq!(&glb[0..4], b"glTF");
    assert_eq!(u32_at(glb, 4), 2);
    assert_eq!(u32_at(glb, 8), glb.len());
    let json_len = u32_at(glb, 12);
    assert_eq!(&glb[16..20], b"JSON");
    let json = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let at = 20 + json_len;
    assert_eq!(&glb[at + 4..at + 8], b"BIN\0");
    let bin = &glb[at + 8..at + 8 + u32_at(glb, at)];
    assert_eq!(at + 8 + bin.len(), glb.len());
    (json, bin)
}

/// An accessor's bytes, checking that it fits its view and its view fits the buffer.
fn accessor<'a>(doc: &serde_json::Value, bin: &'a [u8], index: usize, item: usize) -> &'a [u8] {
    let a = &doc["accessors"][index];
    let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
    let offset = v["byteOffset"].as_u64().unwrap() as usize;
    let length = v["byteLength"].as_u64().unwrap() as usize;
    assert_eq!(offset % 4, 0, "views are 4-byte aligned");
    assert!(offset + length <= bin.len());
    assert_eq!(a["count"].as_u64().unwrap() as usize * item, length);
    &bin[offset..offset + length]
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

#[test]
fn the_avatar_glb_skins_like_the_body_model() {
    let Some(wheel) = find_wheel() else {
        eprintln!("SKIPPED: no Anny wheel (run scripts/fetch-anny.sh or set XRMBT_ANNY_WHEEL)");
        return;
    };
    let body = BodyModel::load(&wheel)
        .unwrap()
        .body(&BodyShape::AVERAGE)
        .unwrap();
    let glb = body_glb(&body, [0.8, 0.6, 0.5]);
    let (doc, bin) = chunks(&glb);
    let prim = &doc["meshes"][0]["primitives"][0];
    let attr = |name: &str| prim["attributes"][name].as_u64().unwrap() as usize;
    let positions = f32s(accessor(&doc, bin, attr("POSITION"), 12));
    let normals = f32s(accessor(&doc, bin, attr("NORMAL"), 12));
    let joints = accessor(&doc, bin, attr("JOINTS_0"), 4);
    let weights = f32s(accessor(&doc, bin, attr("WEIGHTS_0"), 16));
    let indices = accessor(&doc, bin, prim["indices"].as_u64().unwrap() as usize, 4);
    let skin = &doc["skins"][0];
    let ibm = f32s(accessor(
        &doc,
        bin,
        skin["inverseBindMatrices"].as_u64().unwrap() as usize,
        64,
    ));
    let n = body.vertices.len();
    assert_eq!(positions.len(), 3 * n);
    assert!(normals
        .chunks(3)
        .all(|v| (Vec3::from_slice(v).length() - 1.0).abs() < 1e-4));
    assert!(weights
        .chunks(4)
        .all(|w| (w.iter().sum::<f32>() - 1.0).abs() < 1e-6));
    assert!(joints.iter().all(|&j| (j as usize) < NUM_JOINTS));
    assert!(indices
        .chunks(4)
        .all(|i| (u32::from_le_bytes(i.try_into().unwrap()) as usize) < n));

    // The joint nodes: canonical names, hierarchy and order.
    let nodes = doc["nodes"].as_array().unwrap();
    for j in 0..NUM_JOINTS {
        assert_eq!(nodes[j]["name"], JOINT_NAMES[j]);
        assert_eq!(skin["joints"][j], j);
        if let Some(p) = PARENTS[j] {
            let children = nodes[p]["children"].as_array().unwrap();
            assert!(
                children.iter().any(|c| c == j),
                "{} under {}",
                JOINT_NAMES[j],
                JOINT_NAMES[p]
            );
        }
    }

    // Pose the nodes as the demo does (local rotations = body.rotations, pelvis at the root)
    // and skin the file's mesh the glTF way; compare with the body model's skinning.
    let skin_file = |local: &[Quat; NUM_JOINTS], root: Vec3| -> Vec<Vec3> {
        let mut world = [Mat4::IDENTITY; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let t = if j == 0 {
                root
            } else {
                Vec3::from_slice(
                    &nodes[j]["translation"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap() as f32)
                        .collect::<Vec<_>>(),
                )
            };
            let m = Mat4::from_rotation_translation(local[j], t);
            world[j] = PARENTS[j].map_or(m, |p| world[p] * m);
        }
        let joint_matrix: Vec<Mat4> = (0..NUM_JOINTS)
            .map(|j| world[j] * Mat4::from_cols_slice(&ibm[16 * j..16 * j + 16]))
            .collect();
        (0..n)
            .map(|v| {
                let p = Vec3::from_slice(&positions[3 * v..3 * v + 3]);
                (0..4)
                    .map(|k| {
                        joint_matrix[joints[4 * v + k] as usize].transform_point3(p)
                            * weights[4 * v + k]
                    })
                    .sum()
            })
            .collect()
    };
    let root = body.bind.positions[0];
    let swing = Quat::from_rotation_x(0.6);
    let poses = [
        [Quat::IDENTITY; NUM_JOINTS],
        std::array::from_fn(|j| {
            if j % 3 == 1 {
                swing
            } else {
                Quat::from_rotation_y(0.1)
            }
        }),
    ];
    for local in &poses {
        let mut want = Vec::new();
        body.skin(&body.skeleton.forward(root, local), &mut want);
        let got = skin_file(local, root);
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-4,
            "glTF skinning differs from the body model by {worst} m"
        );
    }
}

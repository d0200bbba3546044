//! A body as a skinned binary glTF 2.0 (`.glb`) on the canonical skeleton: one node per joint,
//! named as `JOINT_NAMES`, at rest in the canonical T-pose (identity rotations, the body's own
//! bone offsets), so that `body.rotations` are these nodes' local rotations as they are. The
//! mesh is the body's bind pose with four influences per vertex; the inverse bind matrices
//! take it from that pose to the joints.

use crate::body::Body;
use glam::{Mat4, Vec3};
use serde_json::json;
use xrmbt_core::{JOINT_NAMES, NUM_JOINTS, PARENTS};

const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The binary chunk under construction and the views and accessors describing it.
#[derive(Default)]
struct Buffer {
    bytes: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl Buffer {
    /// Appends `data` as a new buffer view with one accessor; returns the accessor index.
    fn push(&mut self, data: &[u8], target: Option<u32>, accessor: serde_json::Value) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        let mut view =
            json!({ "buffer": 0, "byteOffset": self.bytes.len(), "byteLength": data.len() });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.bytes.extend_from_slice(data);
        self.views.push(view);
        let mut accessor = accessor;
        accessor["bufferView"] = json!(self.views.len() - 1);
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }
}

fn floats(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Area-weighted vertex normals of a triangle mesh.
fn vertex_normals(vertices: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; vertices.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        let n = (b - a).cross(c - a); // length = twice the area
        for &i in t {
            normals[i as usize] += n;
        }
    }
    normals
        .into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y))
        .collect()
}

/// The `.glb` bytes of `body`; `color` is the material's linear RGB base colour.
pub fn body_glb(body: &Body, color: [f32; 3]) -> Vec<u8> {
    let n = body.vertices.len();
    let mut buf = Buffer::default();
    let (min, max) = body.vertices.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), v| (lo.min(*v), hi.max(*v)),
    );
    let position = buf.push(
        &floats(body.vertices.iter().flat_map(|v| v.to_array())),
        Some(ARRAY_BUFFER),
        json!({ "componentType": FLOAT, "count": n, "type": "VEC3",
                "min": min.to_array(), "max": max.to_array() }),
    );
    let normal = buf.push(
        &floats(
            vertex_normals(&body.vertices, &body.triangles)
                .iter()
                .flat_map(|v| v.to_array()),
        ),
        Some(ARRAY_BUFFER),
        json!({ "componentType": FLOAT, "count": n, "type": "VEC3" }),
    );
    let joints: Vec<u8> = body
        .weights
        .iter()
        .flat_map(|w| w.map(|(j, _)| j))
        .collect();
    let joints = buf.push(
        &joints,
        Some(ARRAY_BUFFER),
        json!({ "componentType": UNSIGNED_BYTE, "count": n, "type": "VEC4" }),
    );
    // Renormalised in f32 here: the validator wants each sum within 2e-7 × 4 of one.
    let weights = buf.push(
        &floats(body.weights.iter().flat_map(|w| {
            let total: f32 = w.iter().map(|(_, x)| x).sum();
            w.map(|(_, x)| x / total)
        })),
        Some(ARRAY_BUFFER),
        json!({ "componentType": FLOAT, "count": n, "type": "VEC4" }),
    );
    let indices: Vec<u8> = body
        .triangles
        .iter()
        .flatten()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let indices = buf.push(
        &indices,
        Some(ELEMENT_ARRAY_BUFFER),
        json!({ "componentType": UNSIGNED_INT, "count": body.triangles.len() * 3, "type": "SCALAR" }),
    );
    let inverse_bind = buf.push(
        &floats((0..NUM_JOINTS).flat_map(|j| {
            Mat4::from_rotation_translation(body.bind.rotations[j], body.bind.positions[j])
                .inverse()
                .to_cols_array()
        })),
        None,
        json!({ "componentType": FLOAT, "count": NUM_JOINTS, "type": "MAT4" }),
    );

    // Nodes 0..22 are the joints; then the skinned mesh; then the root holding both.
    let mut nodes: Vec<serde_json::Value> = (0..NUM_JOINTS)
        .map(|j| {
            let t = if j == 0 {
                body.bind.positions[0]
            } else {
                body.skeleton.offsets[j]
            };
            let children: Vec<usize> = (0..NUM_JOINTS).filter(|&c| PARENTS[c] == Some(j)).collect();
            let mut node = json!({ "name": JOINT_NAMES[j], "translation": t.to_array() });
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            node
        })
        .collect();
    let mesh_node = nodes.len();
    nodes.push(json!({ "name": "body", "mesh": 0, "skin": 0 }));
    nodes.push(json!({ "name": "xr-mbt avatar", "children": [0, mesh_node] }));
    let root = nodes.len() - 1;

    let document = json!({
        "asset": { "version": "2.0", "generator": "xr-mbt (xrmbt data avatar), Anny body model (CC0)" },
        "scene": 0,
        "scenes": [{ "nodes": [root] }],
        "nodes": nodes,
        "meshes": [{ "name": "body", "primitives": [{
            "attributes": { "POSITION": position, "NORMAL": normal, "JOINTS_0": joints, "WEIGHTS_0": weights },
            "indices": indices, "material": 0 }] }],
        "materials": [{ "name": "skin", "pbrMetallicRoughness": {
            "baseColorFactor": [color[0], color[1], color[2], 1.0],
            "metallicFactor": 0.0, "roughnessFactor": 0.7 } }],
        "skins": [{ "name": "canonical", "joints": (0..NUM_JOINTS).collect::<Vec<_>>(),
                    "inverseBindMatrices": inverse_bind, "skeleton": 0 }],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{ "byteLength": buf.bytes.len().next_multiple_of(4) }],
    });
    glb(
        &serde_json::to_vec(&document).expect("a JSON value serialises"),
        buf.bytes,
    )
}

/// The GLB container: header, the JSON chunk (space-padded), the binary chunk (zero-padded).
fn glb(json: &[u8], mut bin: Vec<u8>) -> Vec<u8> {
    let mut json = json.to_vec();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

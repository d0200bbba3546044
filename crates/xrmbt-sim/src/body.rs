//! The body model: the Anny (MakeHuman) base mesh shaped by its macrodetails targets, its
//! `cmu_mb` skin weights folded onto the 22 canonical joints, joints that follow the shape
//! (the rig's joint-cube means), linear blend skinning, and a decimated mesh for speed.

use crate::anny::{AnnyAssets, RigBone, BODY_VERTICES};
use crate::retarget::{map_by_name, retarget, Attach, SourceMotion};
use crate::{Error, Result};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::skeleton::{Pose, Skeleton, NUM_JOINTS};
use xrmbt_core::Rng;

/// Skin influences per vertex.
pub const INFLUENCES: usize = 4;

/// MakeHuman macro parameters, each in [0, 1] (0.5 = the base mesh's average).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyShape {
    /// 0 = female, 1 = male.
    pub gender: f32,
    /// 0.1875 = 11 years, 0.5 = 25 years, 1 = 90 years (MakeHuman's age scale).
    pub age: f32,
    pub muscle: f32,
    pub weight: f32,
    pub height: f32,
    /// 0 = uncommon, 1 = ideal proportions.
    pub proportions: f32,
}

impl BodyShape {
    pub const AVERAGE: BodyShape = BodyShape {
        gender: 0.5,
        age: 0.5,
        muscle: 0.5,
        weight: 0.5,
        height: 0.5,
        proportions: 0.5,
    };

    /// A random adult (about 20 to 60 years) of any build within MakeHuman's normal range.
    pub fn random_adult(rng: &mut Rng) -> Self {
        BodyShape {
            gender: rng.uniform(),
            age: rng.range(0.45, 0.8),
            muscle: rng.range(0.25, 0.8),
            weight: rng.range(0.25, 0.8),
            height: rng.range(0.3, 0.75),
            proportions: rng.range(0.3, 0.9),
        }
    }

    pub fn is_valid(&self) -> bool {
        [
            self.gender,
            self.age,
            self.muscle,
            self.weight,
            self.height,
            self.proportions,
        ]
        .iter()
        .all(|v| (0.0..=1.0).contains(v))
    }

    /// The macrodetails targets and their weights for this shape (MakeHuman's macro rules).
    pub fn target_weights(&self) -> Vec<(String, f32)> {
        let gender = [("female", 1.0 - self.gender), ("male", self.gender)];
        let age = if self.age < 0.5 {
            let t = ((self.age - 0.1875) / 0.3125).clamp(0.0, 1.0);
            [("child", 1.0 - t), ("young", t)]
        } else {
            let t = ((self.age - 0.5) * 2.0).clamp(0.0, 1.0);
            [("young", 1.0 - t), ("old", t)]
        };
        let three = |v: f32, stem: &'static str| -> [(String, f32); 2] {
            if v < 0.5 {
                [
                    (format!("min{stem}"), 1.0 - 2.0 * v),
                    (format!("average{stem}"), 2.0 * v),
                ]
            } else {
                [
                    (format!("average{stem}"), 2.0 - 2.0 * v),
                    (format!("max{stem}"), 2.0 * v - 1.0),
                ]
            }
        };
        let muscle = three(self.muscle, "muscle");
        let weight = three(self.weight, "weight");
        let (height_name, height_w) = if self.height >= 0.5 {
            ("maxheight", 2.0 * self.height - 1.0)
        } else {
            ("minheight", 1.0 - 2.0 * self.height)
        };
        let (prop_name, prop_w) = if self.proportions >= 0.5 {
            ("idealproportions", 2.0 * self.proportions - 1.0)
        } else {
            ("uncommonproportions", 1.0 - 2.0 * self.proportions)
        };
        let mut out = Vec::new();
        for (g, gw) in gender {
            for (a, aw) in age {
                for race in ["african", "asian", "caucasian"] {
                    out.push((format!("{race}-{g}-{a}"), gw * aw / 3.0));
                }
                for (m, mw) in &muscle {
                    for (w, ww) in &weight {
                        let base = gw * aw * mw * ww;
                        out.push((format!("universal-{g}-{a}-{m}-{w}"), base));
                        out.push((
                            format!("height/{g}-{a}-{m}-{w}-{height_name}"),
                            base * height_w,
                        ));
                        out.push((
                            format!("proportions/{g}-{a}-{m}-{w}-{prop_name}"),
                            base * prop_w,
                        ));
                    }
                }
            }
        }
        out.retain(|(_, w)| *w > 1e-4);
        out
    }
}

/// The assets and the shape-independent parts (rig, folded skin weights), ready to make bodies.
pub struct BodyModel {
    assets: AnnyAssets,
    rig: Vec<RigBone>,
    attach: [Attach; NUM_JOINTS],
    /// Per body vertex: (canonical joint, weight), normalised, strongest first.
    weights: Vec<[(u8, f32); INFLUENCES]>,
}

/// A shaped, skinnable body in its bind pose (facing −Z, feet on the floor).
#[derive(Clone, Debug)]
pub struct Body {
    pub shape: BodyShape,
    pub skeleton: Skeleton,
    /// Standing height of the mesh, metres.
    pub height: f32,
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub weights: Vec<[(u8, f32); INFLUENCES]>,
    /// Local rotations of the bind pose (MakeHuman's A-pose) on the canonical skeleton.
    pub bind_local: [Quat; NUM_JOINTS],
    /// Global joint frames of the bind pose.
    pub bind: Pose,
}

impl BodyModel {
    pub fn load(wheel: &Path) -> Result<Self> {
        let mut assets = AnnyAssets::open(wheel)?;
        let rig = assets.rig()?;
        let names: Vec<String> = rig.iter().map(|b| b.name.clone()).collect();
        let attach =
            map_by_name(&names).map_err(|e| Error::parse(wheel, 0, format!("cmu_mb rig: {e}")))?;
        let canonical_of: HashMap<&str, usize> = attach
            .iter()
            .enumerate()
            .map(|(j, a)| (names[a.joint()].as_str(), j))
            .collect();
        // A rig bone folds onto the nearest mapped bone at or above it (LHipJoint → pelvis,
        // Neck1 → neck, fingers → wrist).
        let parent_of: HashMap<&str, Option<&str>> = rig
            .iter()
            .map(|b| (b.name.as_str(), b.parent.as_deref()))
            .collect();
        let fold = |bone: &str| -> Option<usize> {
            let mut cur = Some(bone);
            while let Some(b) = cur {
                if let Some(&j) = canonical_of.get(b) {
                    return Some(j);
                }
                cur = parent_of.get(b).copied().flatten();
            }
            None
        };
        let skin = assets.skin_weights()?;
        // Ordered maps and bones: the same sums in the same order in every process (a HashMap's
        // random order changed the weights in the last bits, and so every simulated frame).
        let mut accum: Vec<BTreeMap<u8, f32>> = vec![BTreeMap::new(); BODY_VERTICES];
        let mut bones: Vec<_> = skin.iter().collect();
        bones.sort_by(|a, b| a.0.cmp(b.0));
        for (bone, pairs) in bones {
            let Some(j) = fold(bone) else { continue };
            for &(v, w) in pairs {
                if v < BODY_VERTICES && w > 0.0 {
                    *accum[v].entry(j as u8).or_insert(0.0) += w;
                }
            }
        }
        let mut weights = Vec::with_capacity(BODY_VERTICES);
        for (v, a) in accum.iter().enumerate() {
            if a.is_empty() {
                return Err(Error::parse(
                    wheel,
                    0,
                    format!("body vertex {v} has no skin weight"),
                ));
            }
            weights.push(top_influences(a.iter().map(|(&j, &w)| (j, w))));
        }
        Ok(BodyModel {
            assets,
            rig,
            attach,
            weights,
        })
    }

    /// The body of one shape.
    pub fn body(&mut self, shape: &BodyShape) -> Result<Body> {
        if !shape.is_valid() {
            return Err(Error::Invalid(format!(
                "body shape parameters must lie in [0, 1]: {shape:?}"
            )));
        }
        let mut verts = self.assets.vertices.clone();
        for (name, w) in shape.target_weights() {
            for &(i, d) in self.assets.target(&name)? {
                if let Some(v) = verts.get_mut(i as usize) {
                    *v += d * w;
                }
            }
        }
        // MakeHuman faces +Z with its left at +X: turn to face −Z, put the soles on the floor.
        let floor = verts[..BODY_VERTICES]
            .iter()
            .map(|v| v.y)
            .fold(f32::MAX, f32::min);
        for v in &mut verts {
            *v = Vec3::new(-v.x, v.y - floor, -v.z);
        }
        let joints: Vec<RigidPose> = self
            .rig
            .iter()
            .map(|b| {
                let mean = b.head_vertices.iter().map(|&i| verts[i]).sum::<Vec3>()
                    / b.head_vertices.len() as f32;
                RigidPose::new(mean, Quat::IDENTITY)
            })
            .collect();
        let top = verts[..BODY_VERTICES]
            .iter()
            .map(|v| v.y)
            .fold(f32::MIN, f32::max);
        let head_joint =
            joints[self.attach[xrmbt_core::skeleton::Joint::Head.index()].joint()].position;
        let source = SourceMotion {
            names: self.rig.iter().map(|b| b.name.clone()).collect(),
            fps: 60.0,
            rest: joints.clone(),
            frames: vec![joints],
            head_top: Some(Vec3::new(head_joint.x, top, head_joint.z)),
        };
        let r = retarget(&source, &self.attach)?;
        let bind_local = r.local[0];
        let bind = r.skeleton.forward(r.root[0], &bind_local);
        verts.truncate(BODY_VERTICES);
        Ok(Body {
            shape: *shape,
            skeleton: r.skeleton,
            height: top,
            vertices: verts,
            triangles: self.assets.triangles.clone(),
            weights: self.weights.clone(),
            bind_local,
            bind,
        })
    }
}

impl BodyModel {
    /// The body of `shape` with its height parameter chosen (by bisection) to stand
    /// `height` metres tall, within a millimetre where the model reaches it; an error where
    /// this build cannot come within a centimetre.
    pub fn body_of_height(&mut self, shape: &BodyShape, height: f32) -> Result<Body> {
        if !height.is_finite() {
            return Err(Error::Invalid(format!(
                "body height {height} is not a number"
            )));
        }
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        let mut best = None;
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            let body = self.body(&BodyShape {
                height: mid,
                ..*shape
            })?;
            if body.height < height {
                lo = mid;
            } else {
                hi = mid;
            }
            let done = (body.height - height).abs() < 1e-3;
            best = Some(body);
            if done {
                break;
            }
        }
        let body = best.expect("bisection ran");
        if (body.height - height).abs() > 0.01 {
            return Err(Error::Invalid(format!(
                "the body model does not reach {height:.3} m with this build \
                 (closest {:.3} m)",
                body.height
            )));
        }
        Ok(body)
    }
}

fn top_influences(it: impl Iterator<Item = (u8, f32)>) -> [(u8, f32); INFLUENCES] {
    let mut all: Vec<(u8, f32)> = it.filter(|(_, w)| *w > 0.0).collect();
    all.sort_by(|a, b| b.1.total_cmp(&a.1));
    all.truncate(INFLUENCES);
    let total: f32 = all.iter().map(|x| x.1).sum::<f32>().max(1e-12);
    let mut out = [(0u8, 0.0f32); INFLUENCES];
    for (k, (j, w)) in all.into_iter().enumerate() {
        out[k] = (j, w / total);
    }
    out
}

impl Body {
    /// Per-joint skinning transforms (rotation, translation) taking bind-pose vertices to `pose`.
    pub fn skinning_transforms(&self, pose: &Pose) -> [(Quat, Vec3); NUM_JOINTS] {
        std::array::from_fn(|j| {
            let r = pose.rotations[j] * self.bind.rotations[j].inverse();
            (r, pose.positions[j] - r * self.bind.positions[j])
        })
    }

    /// Linear blend skinning of all vertices into `out` (reused buffer).
    pub fn skin(&self, pose: &Pose, out: &mut Vec<Vec3>) {
        let m = self.skinning_transforms(pose);
        out.clear();
        out.extend(self.vertices.iter().zip(&self.weights).map(|(v, w)| {
            w.iter()
                .filter(|(_, x)| *x > 0.0)
                .map(|&(j, x)| (m[j as usize].0 * *v + m[j as usize].1) * x)
                .sum::<Vec3>()
        }));
    }

    /// Fingertip to fingertip with the arms out in the canonical T-pose (metres).
    pub fn arm_span(&self) -> f32 {
        let pose = self
            .skeleton
            .forward(Vec3::ZERO, &[Quat::IDENTITY; NUM_JOINTS]);
        let mut skinned = Vec::new();
        self.skin(&pose, &mut skinned);
        let (lo, hi) = skinned.iter().fold((f32::MAX, f32::MIN), |(lo, hi), v| {
            (lo.min(v.x), hi.max(v.x))
        });
        hi - lo
    }

    /// Dominant joint of each vertex (its part label).
    pub fn vertex_joint(&self) -> Vec<u8> {
        self.weights.iter().map(|w| w[0].0).collect()
    }

    /// A lighter mesh by vertex clustering on a `cell`-metre grid: cluster positions and skin
    /// weights are averaged, triangles remapped, degenerate ones dropped.
    pub fn decimated(&self, cell: f32) -> Body {
        let mut cluster_of = Vec::with_capacity(self.vertices.len());
        let mut index: HashMap<(i32, i32, i32), u32> = HashMap::new();
        let mut sums: Vec<(Vec3, BTreeMap<u8, f32>, f32)> = Vec::new();
        for (v, w) in self.vertices.iter().zip(&self.weights) {
            // Keep the dominant joint in the key so clusters never straddle two body parts.
            let c = (*v / cell).floor();
            let key = ((c.x as i32) * 64 + w[0].0 as i32, c.y as i32, c.z as i32);
            let id = *index.entry(key).or_insert_with(|| {
                sums.push((Vec3::ZERO, BTreeMap::new(), 0.0));
                (sums.len() - 1) as u32
            });
            let s = &mut sums[id as usize];
            s.0 += *v;
            s.2 += 1.0;
            for &(j, x) in w {
                *s.1.entry(j).or_insert(0.0) += x;
            }
            cluster_of.push(id);
        }
        let vertices = sums.iter().map(|s| s.0 / s.2).collect();
        let weights = sums
            .iter()
            .map(|s| top_influences(s.1.iter().map(|(&j, &w)| (j, w))))
            .collect();
        let mut seen = std::collections::HashSet::new();
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|i| cluster_of[i as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .filter(|t| {
                let mut k = *t;
                k.sort();
                seen.insert(k)
            })
            .collect();
        Body {
            vertices,
            weights,
            triangles,
            ..self.clone()
        }
    }
}

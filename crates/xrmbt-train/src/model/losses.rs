//! The paper's losses: L_rot (6D MSE), L_pos (global joint positions through differentiable
//! forward kinematics), L_ce (per-point labels), L_spc (joint-to-centroid hinge) and the
//! PC-loss baseline (point-to-predicted-surface distance).

use burn::prelude::*;
use burn::tensor::activation::log_softmax;
use xrmbt_core::skeleton::{LOWER_BODY, NUM_JOINTS, PARENTS};

/// SPC-loss margin θ (10 cm).
pub const SPC_THETA: f32 = 0.10;
/// A joint takes part in the SPC-loss when its soft support exceeds this share of the points.
pub const SPC_SUPPORT: f32 = 0.05;

fn cols(t: Tensor<2>, start: usize) -> Tensor<2> {
    t.narrow(1, start, 3)
}

fn cross(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    let c = |t: &Tensor<2>, i: usize| t.clone().narrow(1, i, 1);
    Tensor::cat(
        vec![
            c(&a, 1) * c(&b, 2) - c(&a, 2) * c(&b, 1),
            c(&a, 2) * c(&b, 0) - c(&a, 0) * c(&b, 2),
            c(&a, 0) * c(&b, 1) - c(&a, 1) * c(&b, 0),
        ],
        1,
    )
}

fn normalize(v: Tensor<2>) -> Tensor<2> {
    let n = v.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-8);
    v / n
}

/// `[N, 6]` 6D rotations → `[N, 3, 3]` matrices (Gram–Schmidt; rows of the result are the
/// matrix rows, columns are the frame axes), the same maths as `xrmbt_core::rotation`.
pub fn rot6d_to_matrix(d: Tensor<2>) -> Tensor<3> {
    let n = d.dims()[0];
    let x = normalize(cols(d.clone(), 0));
    let b = cols(d, 3);
    let y = normalize(b.clone() - x.clone() * (x.clone() * b).sum_dim(1));
    let z = cross(x.clone(), y.clone());
    // Columns x, y, z → [N, 3 (row), 3 (column)].
    Tensor::cat(
        vec![
            x.reshape([n, 3, 1]),
            y.reshape([n, 3, 1]),
            z.reshape([n, 3, 1]),
        ],
        2,
    )
}

/// Joint positions `[N, 22, 3]` with the root at the origin and global joint rotations
/// `[N, 22, 3, 3]`, from local 6D rotations `[N, 132]` (the pelvis's global) and per-sample
/// bone offsets `[N, 22, 3]`.
pub fn forward_kinematics(local6d: Tensor<2>, offsets: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
    let n = local6d.dims()[0];
    let device = local6d.device();
    let local =
        rot6d_to_matrix(local6d.reshape([n * NUM_JOINTS, 6])).reshape([n, NUM_JOINTS, 3, 3]);
    let joint = |t: &Tensor<4>, j: usize| t.clone().narrow(1, j, 1).reshape([n, 3, 3]);
    let mut global: Vec<Tensor<3>> = Vec::with_capacity(NUM_JOINTS);
    let mut pos: Vec<Tensor<3>> = Vec::with_capacity(NUM_JOINTS);
    global.push(joint(&local, 0));
    pos.push(Tensor::zeros([n, 3, 1], &device));
    for j in 1..NUM_JOINTS {
        let p = PARENTS[j].expect("non-root");
        let offset = offsets.clone().narrow(1, j, 1).reshape([n, 3, 1]);
        pos.push(pos[p].clone() + global[p].clone().matmul(offset));
        global.push(global[p].clone().matmul(joint(&local, j)));
    }
    let rotations = Tensor::stack(global, 1);
    (Tensor::cat(pos, 2).swap_dims(1, 2), rotations)
}

/// A body surface moved rigidly with its dominant joint: per vertex the joint index and the
/// vertex in that joint's frame (a light stand-in for skinning, differentiable in the pose).
#[derive(Clone, Debug)]
pub struct RigidSurface {
    pub joint: Vec<usize>,
    pub local: Vec<[f32; 3]>,
}

impl RigidSurface {
    /// The surface of `body` (its bind pose and dominant skin joints).
    pub fn of(body: &xrmbt_sim::body::Body) -> Self {
        let joint: Vec<usize> = body.vertex_joint().into_iter().map(usize::from).collect();
        let local = body
            .vertices
            .iter()
            .zip(&joint)
            .map(|(v, &j)| {
                (body.bind.rotations[j].inverse() * (*v - body.bind.positions[j])).to_array()
            })
            .collect();
        Self { joint, local }
    }

    /// Vertices `[N, V, 3]` for joint positions `[N, 22, 3]` and global rotations
    /// `[N, 22, 3, 3]`: v = pos_j + R_j · local.
    pub fn place(&self, positions: Tensor<3>, rotations: Tensor<4>) -> Tensor<3> {
        let n = positions.dims()[0];
        let v = self.joint.len();
        let device = positions.device();
        let index: Tensor<1, Int> = Tensor::from_data(
            TensorData::new(self.joint.iter().map(|&j| j as i64).collect(), [v]),
            &device,
        );
        let local: Tensor<4> = Tensor::<3>::from_data(
            TensorData::new(self.local.iter().flatten().copied().collect(), [1, v, 3]),
            &device,
        )
        .repeat_dim(0, n)
        .reshape([n, v, 3, 1]);
        let r = rotations.select(1, index.clone()); // [N, V, 3, 3]
        positions.select(1, index) + r.matmul(local).reshape([n, v, 3])
    }
}

/// Mean squared error.
pub fn mse<const D: usize>(pred: Tensor<D>, target: Tensor<D>) -> Tensor<1> {
    (pred - target).powi_scalar(2).mean()
}

/// L_pos: squared error of global joint positions `[N, 22, 3]`, the prediction placed (as the
/// runtime places it) so that its head joint sits on the observed head `[N, 3]`.
pub fn position_loss(pred_rel: Tensor<3>, head: Tensor<2>, target: Tensor<3>) -> Tensor<1> {
    mse(place_on_head(pred_rel, head), target)
}

/// L_pos over the lower-body joints only (the ones 3-point input does not pin down).
pub fn lower_position_loss(pred_rel: Tensor<3>, head: Tensor<2>, target: Tensor<3>) -> Tensor<1> {
    let device = head.device();
    let mut mask = [0.0f32; NUM_JOINTS];
    LOWER_BODY.iter().for_each(|&j| mask[j] = 1.0);
    let mask = Tensor::<3>::from_data(TensorData::new(mask.to_vec(), [1, NUM_JOINTS, 1]), &device);
    let squared = (place_on_head(pred_rel, head) - target).powi_scalar(2) * mask;
    squared.mean() * (NUM_JOINTS as f32 / LOWER_BODY.len() as f32)
}

/// Within this distance (m) of its target a joint's distance term turns quadratic, so a
/// joint already on its target (the hands) is not pushed about by a unit gradient.
pub const DISTANCE_SOFTENING: f32 = 0.01;

/// L_pos as the metric measures it: the mean distance (m) of the joints `[N, 22, 3]` from
/// the truth, the prediction placed on the observed head. Where a pose is ambiguous (unseen
/// legs) the squared error pulls towards the mean of the possible poses, the distance towards
/// their median, which is what lowers MPJPE. Softened: √(d² + ε²) − ε.
pub fn position_distance_loss(
    pred_rel: Tensor<3>,
    head: Tensor<2>,
    target: Tensor<3>,
) -> Tensor<1> {
    let squared = (place_on_head(pred_rel, head) - target)
        .powi_scalar(2)
        .sum_dim(2);
    let eps = DISTANCE_SOFTENING;
    (squared + eps * eps).sqrt().mean() - eps
}

/// Joints `[N, 22, 3]` relative to the root, moved so the head joint sits on `head` `[N, 3]`.
pub fn place_on_head(pred_rel: Tensor<3>, head: Tensor<2>) -> Tensor<3> {
    let n = head.dims()[0];
    let pred_head = pred_rel.clone().narrow(1, 15, 1);
    pred_rel - pred_head + head.reshape([n, 1, 3])
}

/// L_ce over points `[N, P, 23]` with one-hot labels `[N, P, 23]`, frames weighted by
/// `mask` `[N]` (1 = the frame had depth).
pub fn cross_entropy(logits: Tensor<3>, one_hot: Tensor<3>, mask: Tensor<1>) -> Tensor<1> {
    let [n, p, _] = logits.dims();
    let nll = -(log_softmax(logits, 2) * one_hot)
        .sum_dim(2)
        .reshape([n, p])
        .mean_dim(1)
        .reshape([n]);
    (nll * mask.clone()).sum() / mask.sum().clamp_min(1.0)
}

/// L_spc: with soft labels `probs` `[N, P, 23]`, support_j = Σ_i l(i, j); for the joints
/// whose support exceeds 5 % of the points the centroid of their points `[N, P, 3]` is
/// cen_j = Σ_i p_i l(i, j) / support_j, and the loss is the mean over those joints and the
/// masked frames of max(0, ‖pos_j − cen_j‖ − θ) for predicted joints `[N, 22, 3]`.
pub fn spc_loss(
    probs: Tensor<3>,
    points: Tensor<3>,
    joints: Tensor<3>,
    mask: Tensor<1>,
) -> Tensor<1> {
    let [n, p, _] = probs.dims();
    let body = probs.narrow(2, 0, NUM_JOINTS); // background excluded
    let support = body.clone().sum_dim(1); // [N, 1, 22]
    let weighted = body.swap_dims(1, 2).matmul(points); // [N, 22, 3]
    let support_col = support.clone().swap_dims(1, 2); // [N, 22, 1]
    let centroid = weighted / support_col.clone().clamp_min(1e-6);
    let dist = (joints - centroid)
        .powi_scalar(2)
        .sum_dim(2)
        .clamp_min(1e-12)
        .sqrt(); // [N, 22, 1]
    let hinge = (dist - SPC_THETA).clamp_min(0.0);
    let active = support_col
        .detach()
        .greater_elem(SPC_SUPPORT * p as f32)
        .float()
        * mask.reshape([n, 1, 1]);
    (hinge * active.clone()).sum() / active.sum().clamp_min(1.0)
}

/// PC-loss: mean distance from each observed point `[N, P, 3]` to the closest vertex of the
/// predicted body surface `[N, V, 3]`, over masked frames.
pub fn pc_loss(points: Tensor<3>, vertices: Tensor<3>, mask: Tensor<1>) -> Tensor<1> {
    let [n, p, _] = points.dims();
    let v = vertices.dims()[1];
    let a = points.unsqueeze_dim::<4>(2).repeat_dim(2, v); // [N, P, V, 3]
    let b = vertices.unsqueeze_dim::<4>(1).repeat_dim(1, p);
    let d = (a - b).powi_scalar(2).sum_dim(3).clamp_min(1e-12).sqrt(); // [N, P, V, 1]
    let nearest = d.min_dim(2).reshape([n, p]).mean_dim(1).reshape([n]);
    (nearest * mask.clone()).sum() / mask.sum().clamp_min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layers::values;
    use xrmbt_core::glam::{Quat, Vec3};
    use xrmbt_core::rotation::quat_to_6d;
    use xrmbt_core::skeleton::Skeleton;

    fn t3(v: Vec<f32>, s: [usize; 3]) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, s), &Device::flex())
    }

    #[test]
    fn differentiable_fk_matches_the_core_fk() {
        let s = Skeleton::default();
        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[0] = Quat::from_rotation_y(0.8);
        local[18] = Quat::from_rotation_y(-1.2);
        local[4] = Quat::from_rotation_x(-0.7);
        let six: Vec<f32> = local.iter().flat_map(|q| quat_to_6d(*q)).collect();
        let offsets: Vec<f32> = s.offsets.iter().flat_map(|o| o.to_array()).collect();
        let pos = values(
            forward_kinematics(
                Tensor::from_data(TensorData::new(six, [1, 132]), &Device::flex()),
                t3(offsets, [1, NUM_JOINTS, 3]),
            )
            .0,
        );
        let want = s.forward(Vec3::ZERO, &local);
        for j in 0..NUM_JOINTS {
            let got = Vec3::from_slice(&pos[3 * j..]);
            assert!(
                (got - want.positions[j]).length() < 1e-5,
                "joint {j}: {got} vs {}",
                want.positions[j]
            );
        }
    }

    /// Hand-computed: the head sits on the observation; a 0.3 m error on the left knee (4)
    /// and 0.6 m on the left shoulder (16, upper body) give L_pos = (0.09 + 0.36) / 66 and a
    /// lower-body L_pos of 0.09 / 27.
    #[test]
    fn position_losses_hand_computed() {
        let rel: Vec<f32> = (0..NUM_JOINTS * 3).map(|i| i as f32 * 0.01).collect();
        let head = [1.0f32, 2.0, 3.0];
        let mut target: Vec<f32> = (0..NUM_JOINTS * 3)
            .map(|i| rel[i] - rel[15 * 3 + i % 3] + head[i % 3])
            .collect();
        target[4 * 3] += 0.3;
        target[16 * 3 + 1] -= 0.6;
        let args = || {
            (
                t3(rel.clone(), [1, NUM_JOINTS, 3]),
                Tensor::from_data(TensorData::new(head.to_vec(), [1, 3]), &Device::flex()),
                t3(target.clone(), [1, NUM_JOINTS, 3]),
            )
        };
        let (r, h, t) = args();
        let all = values(position_loss(r, h, t))[0];
        assert!((all - 0.45 / 66.0).abs() < 1e-6, "{all}");
        let (r, h, t) = args();
        let lower = values(lower_position_loss(r, h, t))[0];
        assert!((lower - 0.09 / 27.0).abs() < 1e-6, "{lower}");
        // Distances 0.3 and 0.6 m, softened by ε, over 22 joints; the 20 on target add 0.
        let (r, h, t) = args();
        let distance = values(position_distance_loss(r, h, t))[0];
        let eps = DISTANCE_SOFTENING;
        let soft = |d: f32| (d * d + eps * eps).sqrt() - eps;
        let want = (soft(0.3) + soft(0.6)) / 22.0;
        assert!((distance - want).abs() < 1e-5, "{distance} vs {want}");
    }

    #[test]
    fn spc_loss_support_threshold_and_hinge_hand_computed() {
        let p = 10;
        // All points at (1, 0, 0), all labelled joint 3 with probability 1.
        let mut probs = vec![0.0f32; p * 23];
        for i in 0..p {
            probs[i * 23 + 3] = 1.0;
        }
        let points: Vec<f32> = (0..p).flat_map(|_| [1.0, 0.0, 0.0]).collect();
        let mut joints = vec![0.0f32; NUM_JOINTS * 3];
        joints[9] = 1.3; // joint 3 at (1.3, 0, 0): 30 cm from its centroid
        let mask = Tensor::<1>::from_data(TensorData::new(vec![1.0f32], [1]), &Device::flex());
        let loss = values(spc_loss(
            t3(probs.clone(), [1, p, 23]),
            t3(points.clone(), [1, p, 3]),
            t3(joints.clone(), [1, NUM_JOINTS, 3]),
            mask.clone(),
        ));
        assert!(
            (loss[0] - 0.2).abs() < 1e-5,
            "hinge 0.3 − 0.1 = 0.2, got {}",
            loss[0]
        );
        // Within θ: no loss.
        joints[9] = 1.05;
        let loss = values(spc_loss(
            t3(probs.clone(), [1, p, 23]),
            t3(points.clone(), [1, p, 3]),
            t3(joints.clone(), [1, NUM_JOINTS, 3]),
            mask.clone(),
        ));
        assert!(loss[0].abs() < 1e-6);
        // Support 0.4 of 10 points (< 5 % · P = 0.5): the joint does not count.
        joints[9] = 1.3;
        let mut weak = vec![0.0f32; p * 23];
        weak[3] = 0.4;
        weak[22] = 0.6;
        for i in 1..p {
            weak[i * 23 + 22] = 1.0;
        }
        let loss = values(spc_loss(
            t3(weak, [1, p, 23]),
            t3(points, [1, p, 3]),
            t3(joints, [1, NUM_JOINTS, 3]),
            mask,
        ));
        assert_eq!(loss[0], 0.0);
    }

    #[test]
    fn rigid_surface_follows_its_joints_hand_computed() {
        let surface = RigidSurface {
            joint: vec![0, 1],
            local: vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        };
        let mut positions = vec![0.0f32; NUM_JOINTS * 3];
        positions[5] = 2.0; // joint 1 at (0, 0, 2)
        let mut rotations: Vec<f32> = (0..NUM_JOINTS)
            .flat_map(|_| [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        // Joint 1 turned 90° about z: x → y, y → −x.
        rotations[9..18].copy_from_slice(&[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let r = Tensor::<4>::from_data(
            TensorData::new(rotations, [1, NUM_JOINTS, 3, 3]),
            &Device::flex(),
        );
        let v = values(surface.place(t3(positions, [1, NUM_JOINTS, 3]), r));
        let want = [1.0, 0.0, 0.0, -1.0, 0.0, 2.0];
        for (g, w) in v.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{v:?} vs {want:?}");
        }
    }

    /// In the bind pose the rigid surface is the mesh itself (so its joint frames are right).
    #[test]
    fn rigid_surface_in_the_bind_pose_is_the_mesh() {
        let Some(wheel) = xrmbt_sim::anny::find_wheel() else {
            eprintln!("skipped: no Anny wheel (scripts/fetch-anny.sh)");
            return;
        };
        let mut model = xrmbt_sim::body::BodyModel::load(&wheel).unwrap();
        let body = model
            .body(&xrmbt_sim::body::BodyShape::AVERAGE)
            .unwrap()
            .decimated(0.06);
        let surface = RigidSurface::of(&body);
        let positions: Vec<f32> = body
            .bind
            .positions
            .iter()
            .flat_map(|p| p.to_array())
            .collect();
        let rotations: Vec<f32> = body
            .bind
            .rotations
            .iter()
            .flat_map(|q| {
                let m = xrmbt_core::glam::Mat3::from_quat(*q).transpose(); // rows
                m.to_cols_array()
            })
            .collect();
        let r = Tensor::<4>::from_data(
            TensorData::new(rotations, [1, NUM_JOINTS, 3, 3]),
            &Device::flex(),
        );
        let v = values(surface.place(t3(positions, [1, NUM_JOINTS, 3]), r));
        for (i, want) in body.vertices.iter().enumerate() {
            let got = Vec3::from_slice(&v[3 * i..]);
            assert!((got - *want).length() < 1e-4, "vertex {i}: {got} vs {want}");
        }
    }

    #[test]
    fn pc_loss_and_cross_entropy_hand_computed() {
        let mask = Tensor::<1>::from_data(TensorData::new(vec![1.0f32], [1]), &Device::flex());
        // Points at distances 0.1 and 0.3 from the nearest of two vertices.
        let points = t3(vec![0.1, 0.0, 0.0, 0.0, 2.3, 0.0], [1, 2, 3]);
        let verts = t3(vec![0.0, 0.0, 0.0, 0.0, 2.0, 0.0], [1, 2, 3]);
        let l = values(pc_loss(points, verts, mask.clone()));
        assert!((l[0] - 0.2).abs() < 1e-5, "{}", l[0]);
        // Uniform logits: −log(1/23) per point.
        let logits = t3(vec![0.0; 2 * 23], [1, 2, 23]);
        let mut onehot = vec![0.0; 2 * 23];
        onehot[5] = 1.0;
        onehot[23 + 22] = 1.0;
        let ce = values(cross_entropy(logits, t3(onehot, [1, 2, 23]), mask));
        assert!((ce[0] - (23f32).ln()).abs() < 1e-5);
    }
}

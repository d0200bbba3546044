//! AGRoL's metrics (`utils/metrics.py`): MPJRE, MPJPE and its joint groups, MPJVE and jitter,
//! averaged over the frames of a sequence; `SequenceMetrics::mean` averages over sequences.

use crate::rotation::{quat_to_axis_angle, wrap_angle};
use crate::skeleton::{Joint, FOOT_CLEARANCE, HANDS, LOWER_BODY, NUM_JOINTS, ROOT, UPPER_BODY};
use glam::{Quat, Vec3};

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SequenceMetrics {
    /// Mean absolute axis-angle difference of local rotations, joints 1–21, degrees.
    pub mpjre_deg: f32,
    /// Mean per-joint position error over all 22 joints, cm.
    pub mpjpe_cm: f32,
    pub upper_pe_cm: f32,
    pub lower_pe_cm: f32,
    pub hand_pe_cm: f32,
    pub root_pe_cm: f32,
    /// Mean per-joint velocity error, cm/s.
    pub mpjve_cms: f32,
    /// Mean norm of the third derivative of positions (m/s³), predicted and ground truth.
    pub jitter_pred: f32,
    pub jitter_gt: f32,
    /// How far the toe-ball joints go below their standing clearance, mean over frames and
    /// feet, cm.
    pub floor_penetration_cm: f32,
    /// Mean horizontal speed of a foot while the ground truth's is planted, cm/s.
    pub foot_skating_cms: f32,
    /// Median height of the lower foot (toe-ball joint) over the frames, cm, and its mean
    /// absolute error per frame.
    pub lowest_foot_cm: f32,
    pub lowest_foot_error_cm: f32,
    /// Mean position error of each joint, cm (SMPL order): where the error is.
    pub joint_pe_cm: [f32; NUM_JOINTS],
}

impl SequenceMetrics {
    /// Predicted jitter over ground-truth jitter, the paper's ratio.
    pub fn jitter_ratio(&self) -> f32 {
        if self.jitter_gt > 0.0 {
            self.jitter_pred / self.jitter_gt
        } else {
            f32::NAN
        }
    }

    /// Average over sequences (AGRoL averages per sequence, then over sequences).
    pub fn mean(all: &[SequenceMetrics]) -> SequenceMetrics {
        let n = all.len().max(1) as f32;
        let sum = |f: fn(&SequenceMetrics) -> f32| all.iter().map(f).sum::<f32>() / n;
        SequenceMetrics {
            mpjre_deg: sum(|m| m.mpjre_deg),
            mpjpe_cm: sum(|m| m.mpjpe_cm),
            upper_pe_cm: sum(|m| m.upper_pe_cm),
            lower_pe_cm: sum(|m| m.lower_pe_cm),
            hand_pe_cm: sum(|m| m.hand_pe_cm),
            root_pe_cm: sum(|m| m.root_pe_cm),
            mpjve_cms: sum(|m| m.mpjve_cms),
            jitter_pred: sum(|m| m.jitter_pred),
            jitter_gt: sum(|m| m.jitter_gt),
            floor_penetration_cm: sum(|m| m.floor_penetration_cm),
            foot_skating_cms: sum(|m| m.foot_skating_cms),
            lowest_foot_cm: sum(|m| m.lowest_foot_cm),
            lowest_foot_error_cm: sum(|m| m.lowest_foot_error_cm),
            joint_pe_cm: std::array::from_fn(|j| {
                all.iter().map(|m| m.joint_pe_cm[j]).sum::<f32>() / n
            }),
        }
    }
}

#[derive(Debug, PartialEq)]
pub enum MetricsError {
    LengthMismatch {
        predicted: usize,
        ground_truth: usize,
    },
    Empty,
}

impl std::fmt::Display for MetricsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MetricsError::LengthMismatch {
                predicted,
                ground_truth,
            } => write!(
                f,
                "predicted sequence has {predicted} frames, ground truth has {ground_truth}"
            ),
            MetricsError::Empty => write!(f, "cannot evaluate an empty sequence"),
        }
    }
}

impl std::error::Error for MetricsError {}

fn position_error(pred: &[[Vec3; NUM_JOINTS]], gt: &[[Vec3; NUM_JOINTS]], joints: &[usize]) -> f32 {
    let (sum, count) = position_error_sum(pred, gt, joints, &vec![true; pred.len()]);
    (sum / count.max(1) as f64) as f32
}

/// The summed position error (metres) of `joints` over the frames where `keep` holds, and how
/// many joint-frames it sums: several clips' sums over their counts give the frame-weighted
/// mean of a subset of frames (the ones where the depth saw the legs, say).
pub fn position_error_sum(
    pred: &[[Vec3; NUM_JOINTS]],
    gt: &[[Vec3; NUM_JOINTS]],
    joints: &[usize],
    keep: &[bool],
) -> (f64, usize) {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for ((p, g), _) in pred.iter().zip(gt).zip(keep).filter(|(_, k)| **k) {
        for &j in joints {
            sum += (p[j] - g[j]).length() as f64;
            count += 1;
        }
    }
    (sum, count)
}

fn jitter(pos: &[[Vec3; NUM_JOINTS]], fps: f32) -> f32 {
    if pos.len() < 4 {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for t in 3..pos.len() {
        for j in 0..NUM_JOINTS {
            let d = pos[t][j] - 3.0 * pos[t - 1][j] + 3.0 * pos[t - 2][j] - pos[t - 3][j];
            sum += (d * fps.powi(3)).length() as f64;
        }
    }
    (sum / ((pos.len() - 3) * NUM_JOINTS) as f64) as f32
}

/// Metrics of one sequence: global joint positions and local rotations per frame.
pub fn evaluate_sequence(
    pred_positions: &[[Vec3; NUM_JOINTS]],
    gt_positions: &[[Vec3; NUM_JOINTS]],
    pred_local: &[[Quat; NUM_JOINTS]],
    gt_local: &[[Quat; NUM_JOINTS]],
    fps: f32,
) -> Result<SequenceMetrics, MetricsError> {
    let n = gt_positions.len();
    for len in [pred_positions.len(), pred_local.len(), gt_local.len()] {
        if len != n {
            return Err(MetricsError::LengthMismatch {
                predicted: len,
                ground_truth: n,
            });
        }
    }
    if n == 0 {
        return Err(MetricsError::Empty);
    }
    let all: Vec<usize> = (0..NUM_JOINTS).collect();

    let mut rot_sum = 0.0f64;
    for (p, g) in pred_local.iter().zip(gt_local) {
        for j in 1..NUM_JOINTS {
            let d = quat_to_axis_angle(g[j]) - quat_to_axis_angle(p[j]);
            rot_sum +=
                (wrap_angle(d.x).abs() + wrap_angle(d.y).abs() + wrap_angle(d.z).abs()) as f64;
        }
    }
    let mpjre = rot_sum / (n * (NUM_JOINTS - 1) * 3) as f64;

    let mut vel_sum = 0.0f64;
    for t in 1..n {
        for j in 0..NUM_JOINTS {
            let vp = (pred_positions[t][j] - pred_positions[t - 1][j]) * fps;
            let vg = (gt_positions[t][j] - gt_positions[t - 1][j]) * fps;
            vel_sum += (vp - vg).length() as f64;
        }
    }
    let mpjve = if n > 1 {
        vel_sum / ((n - 1) * NUM_JOINTS) as f64
    } else {
        0.0
    };

    let feet = foot_metrics(pred_positions, gt_positions, fps);
    Ok(SequenceMetrics {
        floor_penetration_cm: feet.floor_penetration_cm,
        foot_skating_cms: feet.foot_skating_cms,
        lowest_foot_cm: feet.lowest_foot_cm,
        lowest_foot_error_cm: feet.lowest_foot_error_cm,
        mpjre_deg: mpjre.to_degrees() as f32,
        mpjpe_cm: 100.0 * position_error(pred_positions, gt_positions, &all),
        upper_pe_cm: 100.0 * position_error(pred_positions, gt_positions, &UPPER_BODY),
        lower_pe_cm: 100.0 * position_error(pred_positions, gt_positions, &LOWER_BODY),
        hand_pe_cm: 100.0 * position_error(pred_positions, gt_positions, &HANDS),
        root_pe_cm: 100.0 * position_error(pred_positions, gt_positions, &ROOT),
        mpjve_cms: 100.0 * mpjve as f32,
        jitter_pred: jitter(pred_positions, fps),
        jitter_gt: jitter(gt_positions, fps),
        joint_pe_cm: std::array::from_fn(|j| {
            100.0 * position_error(pred_positions, gt_positions, &[j])
        }),
    })
}

/// A ground-truth foot is planted when its toe-ball joint is within this of its lowest height
/// in the sequence…
pub const PLANTED_HEIGHT_M: f32 = 0.05;
/// …and moves slower than this (horizontally).
pub const PLANTED_SPEED_MS: f32 = 0.2;

/// The foot metrics of a sequence (the other fields zero): what a user sees of the feet —
/// in the floor, skating while the real foot stands, hovering or sunk.
pub fn foot_metrics(
    pred_positions: &[[Vec3; NUM_JOINTS]],
    gt_positions: &[[Vec3; NUM_JOINTS]],
    fps: f32,
) -> SequenceMetrics {
    let n = gt_positions.len().min(pred_positions.len());
    if n == 0 {
        return SequenceMetrics::default();
    }
    let feet = [Joint::LFoot.index(), Joint::RFoot.index()];
    let lowest = |p: &[Vec3; NUM_JOINTS]| p[feet[0]].y.min(p[feet[1]].y);
    let gt_floor = gt_positions[..n]
        .iter()
        .map(lowest)
        .fold(f32::MAX, f32::min);
    let horizontal_speed = |seq: &[[Vec3; NUM_JOINTS]], t: usize, j: usize| {
        let d = seq[t][j] - seq[t - 1][j];
        fps * Vec3::new(d.x, 0.0, d.z).length()
    };
    let (mut skate, mut planted) = (0.0f64, 0usize);
    for t in 1..n {
        for &j in &feet {
            let low = gt_positions[t][j].y < gt_floor + PLANTED_HEIGHT_M;
            if low && horizontal_speed(gt_positions, t, j) < PLANTED_SPEED_MS {
                skate += horizontal_speed(pred_positions, t, j) as f64;
                planted += 1;
            }
        }
    }
    let penetration: f32 = pred_positions[..n]
        .iter()
        .flat_map(|p| feet.map(|j| (FOOT_CLEARANCE - p[j].y).max(0.0)))
        .sum::<f32>()
        / (2 * n) as f32;
    let mut heights: Vec<f32> = pred_positions[..n].iter().map(lowest).collect();
    heights.sort_by(f32::total_cmp);
    let error: f32 = pred_positions[..n]
        .iter()
        .zip(gt_positions)
        .map(|(p, g)| (lowest(p) - lowest(g)).abs())
        .sum::<f32>()
        / n as f32;
    SequenceMetrics {
        floor_penetration_cm: 100.0 * penetration,
        foot_skating_cms: if planted > 0 {
            100.0 * (skate / planted as f64) as f32
        } else {
            0.0
        },
        lowest_foot_cm: 100.0 * heights[n / 2],
        lowest_foot_error_cm: 100.0 * error,
        ..Default::default()
    }
}

/// The legs below the hips (knees, ankles, toe balls): the joints depth should track when the
/// networks cannot.
pub const LOWER_LEGS: [Joint; 6] = [
    Joint::LKnee,
    Joint::RKnee,
    Joint::LAnkle,
    Joint::RAnkle,
    Joint::LFoot,
    Joint::RFoot,
];

/// Whether a point label (a joint's index, or background) is one of [`LOWER_LEGS`].
pub fn is_lower_leg(label: usize) -> bool {
    LOWER_LEGS.iter().any(|j| j.index() == label)
}

/// Shares of the true lower-leg points by what they were labelled as (they sum to 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegConfusion {
    pub own: f32,
    pub other_lower_leg: f32,
    pub hips: f32,
    pub rest_of_body: f32,
    pub background: f32,
}

/// How well the SPC network labels a frame's points, summed over frames: each point's most
/// likely class against its true one (the closest joint, or background).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointLabelScore {
    pub frames: usize,
    pub points: usize,
    pub correct: usize,
    /// Points whose true label is a lower-leg joint, and how many of them are labelled so.
    pub leg_points: usize,
    pub leg_correct: usize,
    /// What those points are labelled as: a count per class (the joints, then background).
    pub leg_labelled_as: [usize; NUM_JOINTS + 1],
}

impl PointLabelScore {
    /// One frame: `truth` per point (class index), `labels` the network's
    /// `truth.len()` × `classes` scores.
    pub fn add(&mut self, truth: &[u8], labels: &[f32], classes: usize) {
        self.frames += 1;
        for (t, row) in truth.iter().zip(labels.chunks_exact(classes)) {
            let best = (0..classes).max_by(|a, b| row[*a].total_cmp(&row[*b]));
            let hit = best == Some(*t as usize);
            self.points += 1;
            self.correct += hit as usize;
            if is_lower_leg(*t as usize) {
                self.leg_points += 1;
                self.leg_correct += hit as usize;
                if let Some(b) = best.filter(|b| *b < self.leg_labelled_as.len()) {
                    self.leg_labelled_as[b] += 1;
                }
            }
        }
    }

    pub fn accuracy(&self) -> f32 {
        self.correct as f32 / self.points.max(1) as f32
    }

    /// The share of true lower-leg points labelled with their own joint.
    pub fn leg_recall(&self) -> f32 {
        self.leg_correct as f32 / self.leg_points.max(1) as f32
    }

    /// Where the true lower-leg points went: the share labelled as their own joint, as the
    /// other lower-leg joints, as the hips (thighs), as another body joint, and as background.
    pub fn leg_confusion(&self) -> LegConfusion {
        let share = |n: usize| n as f32 / self.leg_points.max(1) as f32;
        let count = |js: &[Joint]| js.iter().map(|j| self.leg_labelled_as[j.index()]).sum();
        let lower: usize = count(&LOWER_LEGS);
        let hips: usize = count(&[Joint::LHip, Joint::RHip]);
        let background = self.leg_labelled_as[NUM_JOINTS];
        let all: usize = self.leg_labelled_as.iter().sum();
        LegConfusion {
            own: share(self.leg_correct),
            other_lower_leg: share(lower.saturating_sub(self.leg_correct)),
            hips: share(hips),
            rest_of_body: share(all - lower - hips - background),
            background: share(background),
        }
    }

    /// True lower-leg points per labelled frame.
    pub fn leg_points_per_frame(&self) -> f32 {
        self.leg_points as f32 / self.frames.max(1) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(n: usize) -> Vec<[Vec3; NUM_JOINTS]> {
        vec![[Vec3::ZERO; NUM_JOINTS]; n]
    }

    #[test]
    fn position_error_sum_counts_only_the_kept_frames() {
        let gt = still(3);
        let mut pred = still(3);
        pred[0][4] = Vec3::new(0.0, 0.3, 0.0); // dropped
        pred[1][4] = Vec3::new(0.1, 0.0, 0.0);
        pred[2][20] = Vec3::new(0.0, 0.0, 0.2); // not a lower-body joint
        let (sum, count) = position_error_sum(&pred, &gt, &LOWER_BODY, &[false, true, true]);
        assert_eq!(count, 2 * LOWER_BODY.len());
        assert!((sum - 0.1).abs() < 1e-6);
        assert_eq!(
            position_error_sum(&pred, &gt, &LOWER_BODY, &[false; 3]),
            (0.0, 0)
        );
    }

    #[test]
    fn position_errors_by_group_hand_computed() {
        let gt = still(2);
        let mut pred = still(2);
        // Frame 0: left wrist 10 cm off; frame 1: left knee 30 cm off.
        pred[0][20] = Vec3::new(0.1, 0.0, 0.0);
        pred[1][4] = Vec3::new(0.0, 0.3, 0.0);
        let rot = vec![[Quat::IDENTITY; NUM_JOINTS]; 2];
        let m = evaluate_sequence(&pred, &gt, &rot, &rot, 60.0).unwrap();
        assert!((m.mpjpe_cm - 40.0 / 44.0).abs() < 1e-4); // (10 + 30) / (2 × 22)
        assert!((m.hand_pe_cm - 10.0 / 4.0).abs() < 1e-4); // 10 / (2 × 2)
        assert!((m.lower_pe_cm - 30.0 / 18.0).abs() < 1e-4); // 30 / (2 × 9)
        assert!((m.upper_pe_cm - 10.0 / 26.0).abs() < 1e-4); // 10 / (2 × 13)
        assert_eq!(m.root_pe_cm, 0.0);
        assert!((m.joint_pe_cm[20] - 5.0).abs() < 1e-4 && (m.joint_pe_cm[4] - 15.0).abs() < 1e-4);
        assert_eq!(m.joint_pe_cm.iter().filter(|&&e| e > 0.0).count(), 2);
        // Velocity: between the frames the wrist moves back 0.1 m and the knee 0.3 m, in 1/60 s.
        let expected = (0.1 * 60.0 + 0.3 * 60.0) / 22.0 * 100.0;
        assert!((m.mpjve_cms - expected).abs() < 1e-2);
        assert_eq!(m.mpjre_deg, 0.0);
    }

    #[test]
    fn rotation_error_hand_computed_with_wrapping() {
        let pos = still(1);
        let gt = [[Quat::IDENTITY; NUM_JOINTS]];
        let mut pred = gt;
        // 30° about X on one joint: |Δ| = (30°, 0, 0) → mean over 21 joints × 3 components.
        pred[0][5] = Quat::from_rotation_x(30f32.to_radians());
        let m = evaluate_sequence(&pos, &pos, &pred, &gt, 60.0).unwrap();
        assert!((m.mpjre_deg - 30.0 / 63.0).abs() < 1e-4);
        // The root (joint 0) is not part of MPJRE.
        let mut pred = gt;
        pred[0][0] = Quat::from_rotation_x(1.0);
        let m = evaluate_sequence(&pos, &pos, &pred, &gt, 60.0).unwrap();
        assert_eq!(m.mpjre_deg, 0.0);
        use std::f32::consts::PI;
        assert!((wrap_angle(1.9 * PI) + 0.1 * PI).abs() < 1e-5);
    }

    #[test]
    fn jitter_of_a_cubic_path_is_its_third_derivative() {
        // x(t) = t³ has x''' = 6 everywhere; with 60 fps finite differences this is exact.
        let fps = 60.0;
        let pos: Vec<[Vec3; NUM_JOINTS]> = (0..10)
            .map(|i| {
                let t = i as f32 / fps;
                [Vec3::new(t * t * t, 0.0, 0.0); NUM_JOINTS]
            })
            .collect();
        let rot = vec![[Quat::IDENTITY; NUM_JOINTS]; 10];
        let still = still(10);
        let m = evaluate_sequence(&pos, &still, &rot, &rot, fps).unwrap();
        assert!((m.jitter_pred - 6.0).abs() < 1e-2, "{}", m.jitter_pred);
        assert_eq!(m.jitter_gt, 0.0);
        assert!(m.jitter_ratio().is_nan());
    }

    #[test]
    fn mismatched_or_empty_sequences_are_errors() {
        let rot = vec![[Quat::IDENTITY; NUM_JOINTS]; 2];
        assert_eq!(
            evaluate_sequence(&still(2), &still(3), &rot, &rot, 60.0),
            Err(MetricsError::LengthMismatch {
                predicted: 2,
                ground_truth: 3
            })
        );
        assert_eq!(
            evaluate_sequence(&[], &[], &[], &[], 60.0),
            Err(MetricsError::Empty)
        );
    }

    #[test]
    fn foot_metrics_hand_computed() {
        // Ground truth: both feet planted at the clearance for 60 frames. Prediction: the left
        // foot slides at 30 cm/s, 1 cm into the floor; the right hovers 4 cm up, still.
        let fps = 60.0;
        let mut gt = vec![[Vec3::ZERO; NUM_JOINTS]; 60];
        let mut pred = gt.clone();
        for t in 0..60 {
            for j in [Joint::LFoot.index(), Joint::RFoot.index()] {
                gt[t][j] = Vec3::new(0.0, FOOT_CLEARANCE, 0.0);
            }
            pred[t][Joint::LFoot.index()] =
                Vec3::new(0.3 * t as f32 / fps, FOOT_CLEARANCE - 0.01, 0.0);
            pred[t][Joint::RFoot.index()] = Vec3::new(0.5, FOOT_CLEARANCE + 0.04, 0.0);
        }
        let m = foot_metrics(&pred, &gt, fps);
        assert!((m.floor_penetration_cm - 0.5).abs() < 1e-3, "{m:?}");
        assert!((m.foot_skating_cms - 15.0).abs() < 1e-2, "{m:?}");
        assert!((m.lowest_foot_cm - 100.0 * (FOOT_CLEARANCE - 0.01)).abs() < 1e-3);
        assert!((m.lowest_foot_error_cm - 1.0).abs() < 1e-3);
        // A ground-truth foot in the air is not planted: nothing counts as skating.
        for g in &mut gt {
            g[Joint::LFoot.index()].y = 0.5;
            g[Joint::RFoot.index()].y = 0.5;
        }
        let lifted: Vec<_> = (0..60)
            .map(|t| {
                let mut g = gt[t];
                g[Joint::LFoot.index()].x = t as f32;
                g[Joint::RFoot.index()].x = t as f32;
                g
            })
            .collect();
        assert_eq!(foot_metrics(&pred, &lifted, fps).foot_skating_cms, 0.0);
        let full = evaluate_sequence(
            &pred,
            &gt,
            &vec![[Quat::IDENTITY; NUM_JOINTS]; 60],
            &vec![[Quat::IDENTITY; NUM_JOINTS]; 60],
            fps,
        )
        .unwrap();
        assert_eq!(full.floor_penetration_cm, m.floor_penetration_cm);
    }

    #[test]
    fn mean_over_sequences() {
        let a = SequenceMetrics {
            mpjpe_cm: 2.0,
            jitter_pred: 1.0,
            jitter_gt: 2.0,
            ..Default::default()
        };
        let b = SequenceMetrics {
            mpjpe_cm: 4.0,
            jitter_pred: 3.0,
            jitter_gt: 2.0,
            ..Default::default()
        };
        let m = SequenceMetrics::mean(&[a, b]);
        assert_eq!(m.mpjpe_cm, 3.0);
        assert_eq!(m.jitter_ratio(), 1.0);
    }

    #[test]
    fn point_labels_are_scored_by_their_most_likely_class() {
        let classes = NUM_JOINTS + 1;
        let mut labels = vec![0.0; 3 * classes];
        labels[Joint::LAnkle.index()] = 0.9; // a left ankle point, labelled so
        labels[classes + Joint::LAnkle.index()] = 0.6; // a right knee point, labelled left ankle
        labels[classes + Joint::RKnee.index()] = 0.4;
        labels[2 * classes + NUM_JOINTS] = 1.0; // background, labelled so
        let truth = [
            Joint::LAnkle.index() as u8,
            Joint::RKnee.index() as u8,
            NUM_JOINTS as u8,
        ];
        let mut score = PointLabelScore::default();
        score.add(&truth, &labels, classes);
        assert_eq!((score.points, score.correct), (3, 2));
        assert_eq!((score.leg_points, score.leg_correct), (2, 1));
        assert!((score.leg_recall() - 0.5).abs() < 1e-6);
        assert!((score.leg_points_per_frame() - 2.0).abs() < 1e-6);
        // Two more lower-leg points: one labelled as a thigh, one as background.
        let mut more = vec![0.0; 2 * classes];
        more[Joint::LHip.index()] = 1.0;
        more[classes + NUM_JOINTS] = 1.0;
        let truth = [Joint::LKnee.index() as u8, Joint::RFoot.index() as u8];
        score.add(&truth, &more, classes);
        let c = score.leg_confusion();
        let expected = LegConfusion {
            own: 0.25,
            other_lower_leg: 0.25,
            hips: 0.25,
            rest_of_body: 0.0,
            background: 0.25,
        };
        assert_eq!(c, expected);
    }
}

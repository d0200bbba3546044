//! Training windows from a dataset split: W consecutive frames of one sequence, expressed in
//! the heading frame of the window's last frame (what the runtime sees at that frame).

use crate::error::Result;
use crate::recording::Recording;
use xrmbt_core::devices::{DeviceConfig, DevicePoses};
use xrmbt_core::features::{
    scale_positions, three_point_features, RigidPose, ThreePoint, FEATURE_DIM,
};
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::heading::HeadingFrame;
use xrmbt_core::ik::{leg_features, IkBaseline, LEG_FEATURE_DIM};
use xrmbt_core::metrics::is_lower_leg;
use xrmbt_core::points::NUM_POINTS;
use xrmbt_core::proportions::{standing_head_height, ProportionMap, SizeEstimator};
use xrmbt_core::rotation::{quat_from_6d, quat_to_6d};
use xrmbt_core::skeleton::{Skeleton, NUM_JOINTS};
use xrmbt_core::{Rng, MODEL_RATE_HZ};
use xrmbt_nn::config::{MOTION_DIM, NUM_CLASSES};
use xrmbt_sim::dataset::{field_offset, read_split, FRAME_FLOATS};

pub struct Split {
    values: Vec<f32>,
    /// (first frame, frame count) of every sequence.
    ranges: Vec<(usize, usize)>,
    /// Bone offsets (22 × 3) of every sequence's body.
    skeletons: Vec<Vec<f32>>,
    /// Every sequence's subject (empty for recordings: nobody is named).
    subjects: Vec<String>,
    /// The 3-point IK baseline's legs per frame (`LEG_FEATURE_DIM` each), run over each
    /// sequence from its first frame as the runtime runs it over a session.
    ik_legs: Vec<f32>,
    /// Where set, every batch's 3-point positions are scaled to this standing head height
    /// ([`Batch::scale_positions_to`]): what a size-invariant synthesis reads.
    position_reference: Option<f32>,
}

fn offset_of(name: &str) -> usize {
    field_offset(name).expect("a dataset field")
}

/// The start frames of a sequence's windows of `w` frames (none if it is shorter).
fn sequence_starts(first: usize, frames: usize, w: usize) -> std::ops::Range<usize> {
    if w == 0 || frames < w {
        first..first
    } else {
        first..first + frames + 1 - w
    }
}

/// Draws window starts from a split's sequences. With `balance` 0 every window is equally
/// likely, so the long captures (cmu_01's climbing is over half the training frames) take most
/// of the steps; with 1 every sequence is, as the eval weights its clips; in between, a
/// sequence is drawn with probability ∝ (its window count)^(1 − balance).
pub struct WindowSampler {
    starts: Vec<usize>,
    /// Where each sequence's windows begin in `starts` (one more entry at the end).
    bounds: Vec<usize>,
    /// Running sum of the sequences' weights.
    cumulative: Vec<f64>,
    balance: f32,
}

impl WindowSampler {
    /// The trainer checks `--balance` with this before it writes the run's config.
    pub fn check_balance(balance: f32) -> Result<()> {
        if (0.0..=1.0).contains(&balance) {
            Ok(())
        } else {
            Err(format!("--balance {balance} is not in [0, 1]").into())
        }
    }

    /// `ranges` are (first frame, frame count) per sequence; shorter ones than `w` are skipped.
    pub fn new(ranges: &[(usize, usize)], w: usize, balance: f32) -> Result<Self> {
        Self::check_balance(balance)?;
        let (mut starts, mut bounds, mut cumulative) = (Vec::new(), vec![0], Vec::new());
        let mut total = 0.0f64;
        for &(s, n) in ranges {
            let windows = sequence_starts(s, n, w);
            if windows.is_empty() {
                continue;
            }
            total += (windows.len() as f64).powf(1.0 - balance as f64);
            starts.extend(windows);
            bounds.push(starts.len());
            cumulative.push(total);
        }
        if starts.is_empty() {
            return Err(format!("no sequence has a window of {w} frames").into());
        }
        Ok(Self {
            starts,
            bounds,
            cumulative,
            balance,
        })
    }

    /// Every window start, in order.
    pub fn starts(&self) -> &[usize] {
        &self.starts
    }

    pub fn draw(&self, rng: &mut Rng) -> usize {
        if self.balance == 0.0 {
            // One draw over all windows: the runs from before `balance` existed draw the same.
            return self.starts[rng.below(self.starts.len())];
        }
        let total = self.cumulative[self.cumulative.len() - 1];
        let u = rng.below(1 << 30) as f64 / (1u64 << 30) as f64 * total;
        let seq = self
            .cumulative
            .partition_point(|&c| c <= u)
            .min(self.cumulative.len() - 1);
        let (lo, hi) = (self.bounds[seq], self.bounds[seq + 1]);
        self.starts[lo + rng.below(hi - lo)]
    }
}

/// A batch of windows, row-major: `[B × W × …]`.
/// A batch of windows with depth, row-major. `points` are in the window's heading frame (for
/// the losses). SPC is a per-frame network, so its inputs are in each frame's own heading
/// frame — points relative to the sensor (`points_rel`) and the frame's 3-point features
/// (`frame_features`) — which lets the runtime cache the features of past frames.
pub struct DepthBatch {
    pub base: Batch,
    pub points_rel: Vec<f32>,
    pub frame_features: Vec<f32>,
    pub points: Vec<f32>,
    pub one_hot: Vec<f32>,
    /// 1 where the frame had depth.
    pub mask: Vec<f32>,
    /// `[B × W × LEG_FEATURE_DIM]` the IK baseline's legs per frame.
    pub ik_legs: Vec<f32>,
}

pub struct Batch {
    pub size: usize,
    pub window: usize,
    pub sparse: Vec<f32>,
    pub motion: Vec<f32>,
    pub positions: Vec<f32>,
    /// `[B × 22 × 3]` bone offsets of each window's body.
    pub offsets: Vec<f32>,
    /// `[B × W × 3]` the observed head per frame, heading frame (where the losses place the
    /// predicted head joint, as the runtime does).
    pub head: Vec<f32>,
}

impl Batch {
    /// Each window's body as a skeleton.
    pub fn skeleton(&self, b: usize) -> Skeleton {
        Skeleton {
            offsets: std::array::from_fn(|j| {
                Vec3::from_slice(&self.offsets[(b * NUM_JOINTS + j) * 3..])
            }),
        }
    }

    /// Scales every window's 3-point positions and deltas by `reference` over its body's
    /// standing head height, as the runtime scales a size-invariant synthesis's input.
    pub fn scale_positions_to(&mut self, reference: f32) {
        let per_window = self.window * FEATURE_DIM;
        for b in 0..self.size {
            let factor = reference / standing_head_height(&self.skeleton(b));
            scale_positions(
                &mut self.sparse[b * per_window..(b + 1) * per_window],
                factor,
            );
        }
    }
}

impl Split {
    pub fn open(path: &std::path::Path) -> Result<Self> {
        let (header, values) = read_split(path)?;
        let ranges = header
            .sequences
            .iter()
            .map(|s| (s.start, s.frames))
            .collect();
        let skeletons = header
            .sequences
            .iter()
            .map(|s| s.skeleton.iter().flatten().copied().collect())
            .collect();
        let subjects = header.sequences.iter().map(|s| s.subject.clone()).collect();
        let mut split = Self {
            values,
            ranges,
            skeletons,
            subjects,
            ik_legs: Vec::new(),
            position_reference: None,
        };
        split.ik_legs = split.run_ik();
        Ok(split)
    }

    /// Unlabeled windows from headset recordings (the fine-tuning's "real" data): each
    /// recording resampled to the model rate (the latest recorded frame at each model tick),
    /// its grip poses turned into wrist joints by `devices`, the head pose as the depth sensor
    /// (WebXR aligns depth with the view) and its skeleton the size the runtime estimates from
    /// the whole recording through `proportions`. Frames without exactly P points have no
    /// depth. Rotations, positions and point labels are zero: only the SPC-loss may use them.
    pub fn from_recordings(
        recordings: &[Recording],
        devices: &DeviceConfig,
        proportions: &ProportionMap,
    ) -> Self {
        let mut split = Self {
            values: Vec::new(),
            ranges: Vec::new(),
            skeletons: Vec::new(),
            subjects: Vec::new(),
            ik_legs: Vec::new(),
            position_reference: None,
        };
        let (feat, tp_at) = (offset_of("features"), offset_of("three_point_world"));
        let (sen, pts, cnt) = (
            offset_of("sensor_pose"),
            offset_of("points"),
            offset_of("num_points"),
        );
        for recording in recordings {
            let frames = &recording.frames;
            let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
                continue;
            };
            let ticks = ((last.time - first.time) * MODEL_RATE_HZ as f64).floor() as usize + 1;
            let start = split.values.len() / FRAME_FLOATS;
            let mut size = SizeEstimator::default();
            let (mut k, mut previous) = (0, None);
            let (mut left, mut right) = (None, None);
            for tick in 0..ticks {
                let time = first.time + tick as f64 / MODEL_RATE_HZ as f64;
                while k + 1 < frames.len() && frames[k + 1].time <= time + 1e-9 {
                    k += 1;
                }
                let f = &frames[k];
                let pose = |p: &crate::recording::RecordedPose| {
                    RigidPose::new(p.position, p.orientation.normalize())
                };
                let head = pose(&f.head);
                // An untracked grip keeps its last pose (the head's before the first).
                left = f.left.as_ref().map(pose).or(left);
                right = f.right.as_ref().map(pose).or(right);
                let tp = devices.three_point(&DevicePoses {
                    headset: head,
                    left: left.unwrap_or(head),
                    right: right.unwrap_or(head),
                });
                size.observe(&tp, proportions);
                let prev = previous.unwrap_or(tp);
                previous = Some(tp);
                let mut row = vec![0.0; FRAME_FLOATS];
                for (i, p) in tp.points().iter().enumerate() {
                    row[tp_at + 7 * i..][..3].copy_from_slice(&p.position.to_array());
                    row[tp_at + 7 * i + 3..][..4].copy_from_slice(&p.rotation.to_array());
                }
                let heading = HeadingFrame::from_head(tp.head.position, tp.head.rotation);
                row[feat..feat + FEATURE_DIM]
                    .copy_from_slice(&three_point_features(&prev, &tp, &heading));
                row[sen..sen + 3].copy_from_slice(&head.position.to_array());
                row[sen + 3..sen + 7].copy_from_slice(&head.rotation.to_array());
                if f.points.len() == NUM_POINTS {
                    for (i, p) in f.points.iter().enumerate() {
                        row[pts + 3 * i..][..3].copy_from_slice(&p.to_array());
                    }
                    row[cnt] = NUM_POINTS as f32;
                }
                split.values.extend_from_slice(&row);
            }
            let skeleton = proportions.skeleton(size.estimate(proportions).size);
            split.ranges.push((start, ticks));
            split
                .skeletons
                .push(skeleton.offsets.iter().flat_map(|o| o.to_array()).collect());
        }
        split.ik_legs = split.run_ik();
        split
    }

    /// The IK baseline over every sequence on its own body, from a fresh start each.
    fn run_ik(&self) -> Vec<f32> {
        let frames = self.values.len() / FRAME_FLOATS;
        let mut out = vec![0.0; frames * LEG_FEATURE_DIM];
        for (&(start, n), bones) in self.ranges.iter().zip(&self.skeletons) {
            let mut skeleton = Skeleton::default();
            for (o, b) in skeleton.offsets.iter_mut().zip(bones.chunks_exact(3)) {
                *o = Vec3::from_slice(b);
            }
            let mut ik = IkBaseline::new(skeleton);
            for i in start..start + n {
                let legs = leg_features(&ik.solve(&self.three_point(i)).0);
                out[i * LEG_FEATURE_DIM..(i + 1) * LEG_FEATURE_DIM].copy_from_slice(&legs);
            }
        }
        out
    }

    fn frame(&self, i: usize) -> &[f32] {
        &self.values[i * FRAME_FLOATS..(i + 1) * FRAME_FLOATS]
    }

    fn three_point(&self, i: usize) -> ThreePoint {
        let f = &self.frame(i)[offset_of("three_point_world")..];
        let pose = |k: usize| {
            let p = &f[k * 7..k * 7 + 7];
            RigidPose::new(
                Vec3::new(p[0], p[1], p[2]),
                Quat::from_xyzw(p[3], p[4], p[5], p[6]),
            )
        };
        ThreePoint {
            head: pose(0),
            left: pose(1),
            right: pose(2),
        }
    }

    /// How many of frame `i`'s depth points lie on a lower leg (knees, ankles, feet).
    pub fn leg_points(&self, i: usize) -> usize {
        let f = self.frame(i);
        let (lab, cnt) = (offset_of("labels"), offset_of("num_points"));
        let n = (f[cnt].max(0.0) as usize).min(NUM_POINTS);
        f[lab..lab + n]
            .iter()
            .filter(|&&l| is_lower_leg(l as usize))
            .count()
    }

    /// The starts among `starts` of the windows of `w` frames whose last frame (the one the
    /// networks pose) has at least `min_points` depth points on a lower leg.
    pub fn legs_in_view(&self, starts: &[usize], w: usize, min_points: usize) -> Vec<usize> {
        starts
            .iter()
            .copied()
            .filter(|&s| self.leg_points(s + w - 1) >= min_points)
            .collect()
    }

    /// All window start frames for windows of `w` frames (sequences shorter than `w` are skipped).
    pub fn window_starts(&self, w: usize) -> Vec<usize> {
        self.ranges
            .iter()
            .flat_map(|&(s, n)| sequence_starts(s, n, w))
            .collect()
    }

    /// Draws training windows of `w` frames, weighting sequences by `balance` (see
    /// [`WindowSampler`]).
    pub fn sampler(&self, w: usize, balance: f32) -> Result<WindowSampler> {
        WindowSampler::new(&self.ranges, w, balance)
    }

    /// Write the window starting at `start` into `out` at row `b`.
    fn fill(&self, start: usize, w: usize, b: usize, out: &mut Batch) {
        let last = self.three_point(start + w - 1);
        let heading = HeadingFrame::from_head(last.head.position, last.head.rotation);
        let seq_start = self
            .ranges
            .iter()
            .find(|&&(s, n)| start >= s && start < s + n)
            .map_or(start, |r| r.0);
        let (rot, pos) = (offset_of("local_rot6d"), offset_of("joint_positions"));
        for k in 0..w {
            let i = start + k;
            let prev = if i > seq_start {
                self.three_point(i - 1)
            } else {
                self.three_point(i)
            };
            let now = self.three_point(i);
            let feats = three_point_features(&prev, &now, &heading);
            let row = b * w + k;
            let head = heading.point_to_local(now.head.position);
            out.head[row * 3..row * 3 + 3].copy_from_slice(&head.to_array());
            out.sparse[row * FEATURE_DIM..(row + 1) * FEATURE_DIM].copy_from_slice(&feats);
            let f = self.frame(i);
            let m = &mut out.motion[row * MOTION_DIM..(row + 1) * MOTION_DIM];
            m.copy_from_slice(&f[rot..rot + MOTION_DIM]);
            // The pelvis rotation is global: turn it into the heading frame.
            let root = heading.rotation_to_local(quat_from_6d(&f[rot..rot + 6]));
            m[..6].copy_from_slice(&quat_to_6d(root));
            for j in 0..NUM_JOINTS {
                let p = Vec3::from_slice(&f[pos + 3 * j..]);
                let q = heading.point_to_local(p);
                out.positions[row * NUM_JOINTS * 3 + 3 * j..][..3].copy_from_slice(&q.to_array());
            }
        }
    }

    /// Batches from now on have their 3-point positions scaled to a body of this standing
    /// head height (`None`: as measured).
    pub fn scale_positions_to(&mut self, reference: Option<f32>) {
        self.position_reference = reference;
    }

    pub fn batch(&self, starts: &[usize], w: usize) -> Batch {
        let n = starts.len();
        let mut out = Batch {
            size: n,
            window: w,
            sparse: vec![0.0; n * w * FEATURE_DIM],
            motion: vec![0.0; n * w * MOTION_DIM],
            positions: vec![0.0; n * w * NUM_JOINTS * 3],
            offsets: Vec::with_capacity(n * NUM_JOINTS * 3),
            head: vec![0.0; n * w * 3],
        };
        for (b, &s) in starts.iter().enumerate() {
            out.offsets
                .extend_from_slice(&self.skeletons[self.sequence_of(s)]);
            self.fill(s, w, b, &mut out);
        }
        if let Some(reference) = self.position_reference {
            out.scale_positions_to(reference);
        }
        out
    }

    /// Every sequence's subject, in order.
    pub fn subjects(&self) -> &[String] {
        &self.subjects
    }

    /// The index of the sequence a window starting at `frame` lies in.
    pub fn sequence_of(&self, frame: usize) -> usize {
        self.ranges
            .iter()
            .position(|&(s, n)| frame >= s && frame < s + n)
            .unwrap_or(0)
    }

    /// Windows with their depth: points, labels, depth mask, body offsets, observed head.
    pub fn depth_batch(&self, starts: &[usize], w: usize) -> DepthBatch {
        let n = starts.len();
        let base = self.batch(starts, w);
        let p = NUM_POINTS;
        let mut d = DepthBatch {
            points_rel: vec![0.0; n * w * p * 3],
            frame_features: vec![0.0; n * w * FEATURE_DIM],
            points: vec![0.0; n * w * p * 3],
            one_hot: vec![0.0; n * w * p * NUM_CLASSES],
            mask: vec![0.0; n * w],
            ik_legs: Vec::with_capacity(n * w * LEG_FEATURE_DIM),
            base,
        };
        let feat = offset_of("features");
        let (pts, lab, cnt, sen) = (
            offset_of("points"),
            offset_of("labels"),
            offset_of("num_points"),
            offset_of("sensor_pose"),
        );
        for (b, &start) in starts.iter().enumerate() {
            d.ik_legs.extend_from_slice(
                &self.ik_legs[start * LEG_FEATURE_DIM..(start + w) * LEG_FEATURE_DIM],
            );
            let last = self.three_point(start + w - 1);
            let heading = HeadingFrame::from_head(last.head.position, last.head.rotation);
            for k in 0..w {
                let row = b * w + k;
                let f = self.frame(start + k);
                d.frame_features[row * FEATURE_DIM..(row + 1) * FEATURE_DIM]
                    .copy_from_slice(&f[feat..feat + FEATURE_DIM]);
                let own = self.three_point(start + k).head;
                let own_heading = HeadingFrame::from_head(own.position, own.rotation);
                if f[cnt] < 1.0 {
                    continue;
                }
                d.mask[row] = 1.0;
                let sensor = Vec3::from_slice(&f[sen..]);
                for i in 0..p {
                    let world = Vec3::from_slice(&f[pts + 3 * i..]);
                    let q = heading.point_to_local(world);
                    d.points[(row * p + i) * 3..][..3].copy_from_slice(&q.to_array());
                    let rel = own_heading.vector_to_local(world - sensor);
                    d.points_rel[(row * p + i) * 3..][..3].copy_from_slice(&rel.to_array());
                    let l = (f[lab + i] as usize).min(NUM_CLASSES - 1);
                    d.one_hot[(row * p + i) * NUM_CLASSES + l] = 1.0;
                }
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xrmbt_core::features::POSITION_FEATURES;
    use xrmbt_sim::body::{BodyModel, BodyShape};
    use xrmbt_sim::dataset::{simulate_sequence, write_split};

    /// Balance 0 draws the windows uniformly (so sequences in proportion to their length), 1 the
    /// sequences uniformly, 0.5 in proportion to the square root of their window count.
    #[test]
    fn sampler_weights_sequences_by_balance() {
        // Window counts 991, 11 and 91 for w = 10; the 5-frame sequence has none.
        let ranges = [(0, 1000), (1000, 20), (1020, 5), (1025, 100)];
        let share = |balance: f32| {
            let sampler = WindowSampler::new(&ranges, 10, balance).unwrap();
            assert_eq!(sampler.starts().len(), 991 + 11 + 91);
            let mut rng = Rng::new(3);
            let mut counts = [0usize; 3];
            for _ in 0..60_000 {
                let s = sampler.draw(&mut rng);
                assert!(s + 10 <= 1020 || (1025..=1115).contains(&s), "{s}");
                counts[match s {
                    0..1000 => 0,
                    1000..1020 => 1,
                    _ => 2,
                }] += 1;
            }
            counts.map(|c| c as f64 / 60_000.0)
        };
        let close = |got: [f64; 3], want: [f64; 3]| {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 0.01, "{got:?} vs {want:?}");
            }
        };
        close(share(0.0), [991.0 / 1093.0, 11.0 / 1093.0, 91.0 / 1093.0]);
        close(share(1.0), [1.0 / 3.0; 3]);
        let r = [991f64.sqrt(), 11f64.sqrt(), 91f64.sqrt()];
        let t: f64 = r.iter().sum();
        close(share(0.5), r.map(|x| x / t));
        // Balance 0 is the frame-uniform draw the trainer made before the option existed.
        let sampler = WindowSampler::new(&ranges, 10, 0.0).unwrap();
        let (mut a, mut b) = (Rng::new(9), Rng::new(9));
        for _ in 0..100 {
            assert_eq!(sampler.draw(&mut a), sampler.starts()[b.below(1093)]);
        }
        assert!(WindowSampler::new(&ranges, 10, 1.5).is_err());
        assert!(WindowSampler::new(&ranges, 10, f32::NAN).is_err());
        assert!(WindowSampler::new(&ranges, 2000, 0.5).is_err());
    }

    /// A DeepMimic clip played on the average body through the default headset and written as
    /// a one-sequence split, with its body's skeleton and its frame count; `None` (saying so)
    /// without ../shared/data/mocap and the Anny wheel.
    fn simulated_split(clip: &str) -> Option<(Split, Skeleton, usize)> {
        let (Some(wheel), Some(mocap)) = (
            xrmbt_sim::anny::find_wheel(),
            xrmbt_sim::motion::shared_mocap_dir(),
        ) else {
            eprintln!("SKIPPED: needs ../shared/data/mocap and the Anny wheel");
            return None;
        };
        let clip = xrmbt_sim::load_clip(&mocap.join(format!("deepmimic/{clip}.txt"))).unwrap();
        let mut model = BodyModel::load(&wheel).unwrap();
        let seq = simulate_sequence(
            &clip,
            &mut model,
            &BodyShape::AVERAGE,
            &Default::default(),
            &Default::default(),
            &mut Rng::new(1),
        )
        .unwrap();
        let skeleton = Skeleton {
            offsets: std::array::from_fn(|j| Vec3::from_array(seq.0.skeleton[j])),
        };
        let name = clip.name.replace(['/', ' '], "_");
        let path = std::env::temp_dir().join(format!("xrmbt-{name}-{}.bin", std::process::id()));
        write_split(&path, vec![seq]).unwrap();
        let split = Split::open(&path).unwrap();
        std::fs::remove_file(&path).ok();
        Some((split, skeleton, clip.frames()))
    }

    /// Windows are expressed under the last frame's head and FK of their rotations reproduces
    /// their joint positions (so the pelvis rotation was turned with everything else).
    #[test]
    fn windows_are_heading_normalised_and_consistent() {
        let Some((split, skeleton, frames)) = simulated_split("humanoid3d_walk") else {
            return;
        };
        let w = 20;
        let starts = split.window_starts(w);
        assert_eq!(starts.len(), frames - w + 1);
        let b = split.batch(&[starts[0], starts[starts.len() / 2]], w);
        for k in 0..2 {
            let last = (k * w + w - 1) * FEATURE_DIM;
            let head = &b.sparse[last + 36..last + 39];
            assert!(
                head[0].abs() < 1e-4 && head[2].abs() < 1e-4,
                "head at {head:?}"
            );
            let rot = quat_from_6d(&b.sparse[last..last + 6]);
            assert!(xrmbt_core::rotation::yaw_of(rot).abs() < 1e-3);
            for f in 0..w {
                let row = k * w + f;
                let m = &b.motion[row * MOTION_DIM..(row + 1) * MOTION_DIM];
                let local: [Quat; NUM_JOINTS] =
                    std::array::from_fn(|j| quat_from_6d(&m[6 * j..6 * j + 6]));
                let p = &b.positions[row * NUM_JOINTS * 3..(row + 1) * NUM_JOINTS * 3];
                let pose = skeleton.forward(Vec3::from_slice(p), &local);
                for j in 0..NUM_JOINTS {
                    assert!(
                        (pose.positions[j] - Vec3::from_slice(&p[3 * j..])).length() < 1e-3,
                        "joint {j}"
                    );
                }
            }
        }
        // The IK legs of a window are those of the IK baseline run from the sequence's first
        // frame on the sequence's body, as the runtime runs it over a session.
        let mid = starts[starts.len() / 2];
        let d = split.depth_batch(&[mid], w);
        let mut ik = IkBaseline::new(skeleton.clone());
        let legs: Vec<_> = (0..mid + w)
            .map(|i| leg_features(&ik.solve(&split.three_point(i)).0))
            .collect();
        for k in 0..w {
            assert_eq!(
                &d.ik_legs[k * LEG_FEATURE_DIM..(k + 1) * LEG_FEATURE_DIM],
                &legs[mid + k]
            );
        }
        assert_ne!(legs[mid], legs[mid + w / 2], "the walk moves the IK legs");
        // A size-invariant synthesis's batches: positions and deltas scaled to the reference
        // head height over the body's, rotations as they were.
        let mut scaled_split = split;
        scaled_split.scale_positions_to(Some(1.2));
        let scaled = scaled_split.batch(&[starts[0], starts[starts.len() / 2]], w);
        let factor = 1.2 / standing_head_height(&skeleton);
        assert!(
            (factor - 1.0).abs() > 0.1,
            "the test body is not the reference size"
        );
        for (i, (a, s)) in b.sparse.iter().zip(&scaled.sparse).enumerate() {
            let want = match POSITION_FEATURES.contains(&(i % FEATURE_DIM)) {
                true => a * factor,
                false => *a,
            };
            assert!((s - want).abs() < 1e-5, "feature {i}: {s} against {want}");
        }
        assert_eq!(scaled.motion, b.motion);
    }

    /// A frame's leg points are the lower-leg labels its depth batch one-hot encodes, and the
    /// legs-in-view windows are those whose last frame has enough of them (a kick, so that the
    /// headset sees a leg; a walk looking ahead shows none).
    #[test]
    fn leg_points_are_the_depth_batchs_lower_leg_labels() {
        let Some((split, _, _)) = simulated_split("humanoid3d_kick") else {
            return;
        };
        let w = 20;
        let starts = split.window_starts(w);
        let mut seen = 0;
        for &start in &starts {
            let d = split.depth_batch(&[start], w);
            let row = w - 1;
            let one_hot_legs = (0..NUM_POINTS)
                .filter(|i| {
                    let c = &d.one_hot[(row * NUM_POINTS + i) * NUM_CLASSES..][..NUM_CLASSES];
                    (0..NUM_CLASSES).any(|l| c[l] == 1.0 && is_lower_leg(l))
                })
                .count();
            assert_eq!(
                split.leg_points(start + w - 1),
                one_hot_legs,
                "window at {start}"
            );
            seen += one_hot_legs;
        }
        assert!(seen > 0, "the kick's depth never shows a leg");
        let shown = split.legs_in_view(&starts, w, 1);
        assert!(!shown.is_empty() && shown.len() < starts.len());
        assert!(shown.iter().all(|&s| split.leg_points(s + w - 1) >= 1));
    }
}

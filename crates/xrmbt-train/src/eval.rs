//! `xrmbt eval`: every clip under a folder through the simulated headset, controllers and depth
//! sensor, tracked by the IK baseline, AGRoL (3-point only) and XR-MBT, scored with AGRoL's
//! metrics overall and per action.

use crate::cli_data::flag;
use crate::error::{self, Error, Result};
use crate::plot::{Axes, BLACK};
use crate::render::Image;
use crate::train::number;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use xrmbt_core::depth_legs::{DepthLegs, DepthLegsConfig};
use xrmbt_core::feet::{FootLock, FootLockConfig};
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::ik::IkBaseline;
use xrmbt_core::lead::{LegLead, LegLeadConfig};
use xrmbt_core::metrics::{
    evaluate_sequence, foot_metrics, is_lower_leg, position_error_sum, PointLabelScore,
    SequenceMetrics,
};
use xrmbt_core::points::{BodyFilter, NUM_CLASSES};
use xrmbt_core::proportions::BodySize;
use xrmbt_core::skeleton::{Pose, Skeleton, JOINT_NAMES, LOWER_BODY, NUM_JOINTS};
use xrmbt_core::Rng;
use xrmbt_nn::model::load_networks_dir;
use xrmbt_nn::pipeline::{FrameInput, MirrorTwin, Pipeline};
use xrmbt_sim::anny::find_wheel;
use xrmbt_sim::body::{BodyModel, BodyShape};
use xrmbt_sim::devices::DeviceConfig;
use xrmbt_sim::labels::label_for;
use xrmbt_sim::motion::{find_clips, load_clip};
use xrmbt_sim::sensor::{DepthSensor, Room};
use xrmbt_sim::split::{Part, SubjectSplit};

/// FNV-1a of a clip's name: its body's seed.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The metrics of one method, as `results.json` writes them.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct MethodMetrics {
    pub mpjpe_cm: f32,
    pub mpjpe_upper_cm: f32,
    pub mpjpe_lower_cm: f32,
    pub hand_pe_cm: f32,
    pub mpjre_deg: f32,
    pub mpjve_cms: f32,
    pub jitter_ratio: f32,
    pub pc_loss_cm: f32,
    pub floor_penetration_cm: f32,
    pub foot_skating_cms: f32,
    pub lowest_foot_cm: f32,
    pub lowest_foot_error_cm: f32,
    /// Mean position error of each joint, cm, by name.
    pub joint_pe_cm: BTreeMap<String, f32>,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub by_action: BTreeMap<String, MethodMetrics>,
}

struct ClipResult {
    action: String,
    metrics: SequenceMetrics,
    pc_loss_cm: f32,
}

/// The mean, NaN when there is nothing to average (a clip or split without depth).
fn mean_or_nan(values: &[f32]) -> f32 {
    if values.is_empty() {
        f32::NAN
    } else {
        values.iter().sum::<f32>() / values.len() as f32
    }
}

fn summarise(results: &[&ClipResult]) -> MethodMetrics {
    let m = SequenceMetrics::mean(&results.iter().map(|r| r.metrics).collect::<Vec<_>>());
    let pcs: Vec<f32> = results
        .iter()
        .map(|r| r.pc_loss_cm)
        .filter(|v| v.is_finite())
        .collect();
    MethodMetrics {
        mpjpe_cm: m.mpjpe_cm,
        mpjpe_upper_cm: m.upper_pe_cm,
        mpjpe_lower_cm: m.lower_pe_cm,
        hand_pe_cm: m.hand_pe_cm,
        mpjre_deg: m.mpjre_deg,
        mpjve_cms: m.mpjve_cms,
        jitter_ratio: m.jitter_ratio(),
        pc_loss_cm: mean_or_nan(&pcs),
        floor_penetration_cm: m.floor_penetration_cm,
        foot_skating_cms: m.foot_skating_cms,
        lowest_foot_cm: m.lowest_foot_cm,
        lowest_foot_error_cm: m.lowest_foot_error_cm,
        joint_pe_cm: JOINT_NAMES
            .iter()
            .zip(m.joint_pe_cm)
            .map(|(n, e)| (n.to_string(), e))
            .collect(),
        by_action: BTreeMap::new(),
    }
}

/// The oldest depth frame (in model frames) whose moment the PC-loss finds the pose of; the
/// quest3 sensor's are 3–4 frames old.
const MAX_DEPTH_AGE: usize = 8;

fn pc_loss(points: &[Vec3], vertices: &[Vec3]) -> f32 {
    let total: f32 = points
        .iter()
        .map(|p| {
            vertices
                .iter()
                .map(|v| (*v - *p).length_squared())
                .fold(f32::MAX, f32::min)
                .sqrt()
        })
        .sum();
    total / points.len().max(1) as f32
}

/// The lower body's error over the frames whose depth points show the legs: at least so many
/// points on a lower leg (knees, ankles, feet; the simulator's own labels), for each of these
/// counts (0: every frame). Where the depth cannot see the legs, no network can read them
/// from it.
const LEGS_IN_VIEW_POINTS: [usize; 4] = [0, 1, 10, 25];

/// Per count of [`LEGS_IN_VIEW_POINTS`]: the frames that show that many leg points, and per
/// method the lower body's summed error and joint-frames over them.
#[derive(Default)]
struct LegsInView {
    frames: [usize; LEGS_IN_VIEW_POINTS.len()],
    errors: BTreeMap<String, [(f64, usize); LEGS_IN_VIEW_POINTS.len()]>,
}

impl LegsInView {
    /// One clip: each frame's leg-point count, each method's and the truth's joint positions.
    fn add_clip(
        &mut self,
        leg_points: &[usize],
        methods: &[&str],
        pred: &[Vec<[Vec3; NUM_JOINTS]>],
        gt: &[[Vec3; NUM_JOINTS]],
    ) {
        for (k, &min) in LEGS_IN_VIEW_POINTS.iter().enumerate() {
            let keep: Vec<bool> = leg_points.iter().map(|&c| c >= min).collect();
            self.frames[k] += keep.iter().filter(|s| **s).count();
            for (name, p) in methods.iter().zip(pred) {
                let (sum, count) = position_error_sum(p, gt, &LOWER_BODY, &keep);
                let e = &mut self.errors.entry(name.to_string()).or_default()[k];
                e.0 += sum;
                e.1 += count;
            }
        }
    }

    fn lower_pe_cm(&self, k: usize) -> BTreeMap<&str, f64> {
        self.errors
            .iter()
            .map(|(name, e)| (name.as_str(), 100.0 * e[k].0 / e[k].1.max(1) as f64))
            .collect()
    }

    fn json(&self) -> serde_json::Value {
        let rows: Vec<_> = (0..LEGS_IN_VIEW_POINTS.len())
            .map(|k| {
                serde_json::json!({
                    "min_leg_points": LEGS_IN_VIEW_POINTS[k],
                    "frames": self.frames[k],
                    "lower_pe_cm": self.lower_pe_cm(k),
                })
            })
            .collect();
        serde_json::Value::Array(rows)
    }

    fn print(&self) {
        println!("lower body (cm, frame-weighted) where the depth shows the legs:");
        for (k, min) in LEGS_IN_VIEW_POINTS.iter().enumerate() {
            let rows: Vec<String> = self
                .lower_pe_cm(k)
                .iter()
                .map(|(name, v)| format!("{name} {v:.2}"))
                .collect();
            let share = 100.0 * self.frames[k] as f32 / self.frames[0].max(1) as f32;
            println!(
                "  ≥ {min:>2} leg points: {:>6} frames ({share:5.1} %)  {}",
                self.frames[k],
                rows.join(", ")
            );
        }
    }
}

pub fn eval(args: &[&str]) -> Result<()> {
    let weights = PathBuf::from(flag(args, "--weights").ok_or("eval needs --weights DIR")?);
    let mocap = PathBuf::from(flag(args, "--mocap").ok_or("eval needs --mocap DIR")?);
    let out = PathBuf::from(flag(args, "--out").ok_or("eval needs --out results.json")?);
    let seed: u64 = number(args, "--seed", 1)?;
    let skeleton_mode = match flag(args, "--skeleton").unwrap_or("estimated") {
        "true" => SkeletonMode::True,
        "size" => SkeletonMode::Size,
        "estimated" => SkeletonMode::Estimated,
        "canonical" => SkeletonMode::Canonical,
        other => {
            return Err(format!(
                "--skeleton: `{other}`, expected estimated, size, true or canonical"
            )
            .into())
        }
    };
    // `--heights LO,HI`: each clip's body is drawn this tall (metres, uniformly).
    let heights: Vec<f32> = flag(args, "--heights")
        .unwrap_or("1.45,2.0")
        .split(',')
        .map(|v| {
            v.parse()
                .map_err(|_| format!("--heights: `{v}` is not a number"))
        })
        .collect::<std::result::Result<_, _>>()?;
    let [min_height, max_height] = heights[..] else {
        return Err("--heights expects LO,HI (metres)".into());
    };
    let max_frames: usize = number(args, "--max-frames", usize::MAX)?;
    // `--no-depth`: the sensor runs (the PC-loss and the legs-in-view frames are scored as
    // usual) but the networks are given no points: what the depth is worth to them.
    let withhold_depth = args.contains(&"--no-depth");
    let foot_lock = foot_lock_config(flag(args, "--foot-lock"))?;
    let depth_legs_setting = depth_legs_config(flag(args, "--depth-legs"))?;
    // `--split train|validation|test` (split.json) and/or `--subjects a,b`: the clips scored.
    let part = flag(args, "--split")
        .map(|p| Part::parse(p).map_err(|e| format!("--split: {e}")))
        .transpose()?;
    let split = SubjectSplit::standard();
    let subjects: Option<Vec<String>> =
        flag(args, "--subjects").map(|s| s.split(',').map(str::to_string).collect());
    let scored = |subject: &str| {
        part.is_none_or(|p| split.contains(p, subject))
            && subjects
                .as_ref()
                .is_none_or(|s| s.iter().any(|x| x == subject))
    };
    // Networks only (as published); the product pipeline's hand alignment is applied below to
    // give the `xrmbt` row, with `xrmbt_raw` showing the networks alone.
    let mut synth_only = Pipeline::new(
        load_networks_dir(&weights, false)?,
        Default::default(),
        seed,
    );
    synth_only.align_hands = false;
    synth_only.plant_feet = false;
    let full_nets = load_networks_dir(&weights, true)?;
    let mut full = full_nets
        .spc
        .is_some()
        .then(|| Pipeline::new(full_nets, Default::default(), seed));
    let smoothing: f32 = number(
        args,
        "--residual-smoothing",
        xrmbt_nn::pipeline::DEFAULT_RESIDUAL_SMOOTHING,
    )?;
    let output_smoothing: f32 = number(
        args,
        "--output-smoothing",
        xrmbt_nn::pipeline::DEFAULT_OUTPUT_SMOOTHING,
    )?;
    synth_only.output_smoothing = output_smoothing;
    // `--leg-lead FRAMES[,TURN_SMOOTHING]`: how far the legs are carried ahead (0: off).
    let leg_lead = leg_lead_config(flag(args, "--leg-lead"))?;
    synth_only.leg_lead = LegLead::new(leg_lead);
    // `--one-euro MIN_CUTOFF_HZ,BETA[,LEAD] | off`: the root filter on both pipelines.
    let one_euro = match flag(args, "--one-euro") {
        None => Some(xrmbt_nn::pipeline::DEFAULT_ONE_EURO),
        Some("off") => None,
        Some(v) => {
            let parts: Vec<f32> = v.split(',').filter_map(|x| x.parse().ok()).collect();
            let (min_cutoff_hz, beta, lead) = match parts[..] {
                [m, b] => (m, b, xrmbt_nn::pipeline::DEFAULT_ONE_EURO.lead),
                [m, b, l] => (m, b, l),
                _ => {
                    return Err(
                        format!("--one-euro: `{v}` is not MIN_CUTOFF_HZ,BETA[,LEAD]").into(),
                    )
                }
            };
            Some(xrmbt_nn::pipeline::OneEuro {
                min_cutoff_hz,
                beta,
                lead,
            })
        }
    };
    synth_only.one_euro = one_euro;
    // `--mirror-twin off|depth|all` (default: the SDK's): the XR-MBT pipelines also run
    // networks on the mirrored user, the poses averaged (`Pipeline::set_mirror_twin`); the
    // synthesis-only one too with `all`. `--mirror-tta` (older commands) is `all`.
    let mirror_twin = match args.contains(&"--mirror-tta") {
        true => MirrorTwin::AllNetworks,
        false => mirror_twin_flag(args)?,
    };
    synth_only.set_mirror_twin(mirror_twin);
    // Every XR-MBT pipeline runs the networks alone (hands are aligned below) with the
    // evaluation's filters.
    let configure = |p: &mut Pipeline| {
        p.align_hands = false;
        p.plant_feet = false;
        // (The eval places the `xrmbt` row's legs itself, `--depth-legs`.)
        p.follow_seen_legs = false;
        p.residual_smoothing = smoothing;
        p.output_smoothing = output_smoothing;
        p.leg_lead = LegLead::new(leg_lead);
        p.one_euro = one_euro;
    };
    if let Some(p) = &mut full {
        configure(p);
        p.set_mirror_twin(mirror_twin);
    }
    // `--ensemble DIR,…`: more SPC + MPE draws run beside `--weights` on the same input, their
    // poses averaged (the `xrmbt_ensemble` row), to measure what an ensemble would buy.
    let mut extras: Vec<Pipeline> = Vec::new();
    for dir in flag(args, "--ensemble")
        .into_iter()
        .flat_map(|v| v.split(','))
    {
        let mut p = Pipeline::new(
            load_networks_dir(Path::new(dir), true)?,
            Default::default(),
            seed,
        );
        if full.is_none() || !p.has_depth_networks() {
            return Err(format!("--ensemble {dir}: needs SPC + MPE here and in --weights").into());
        }
        configure(&mut p);
        extras.push(p);
    }
    if full.as_ref().is_some_and(|p| !p.has_depth_networks()) {
        return Err(format!(
            "{}: spc found without mpe (or the reverse)",
            weights.display()
        )
        .into());
    }
    let wheel = find_wheel().ok_or("no Anny wheel: run scripts/fetch-anny.sh")?;
    let mut model = BodyModel::load(&wheel)?;
    let devices = DeviceConfig::default();
    let sensor_name = flag(args, "--sensor").unwrap_or("default");
    // The points are kept as the networks were trained to see them (`--body-radius` overrides).
    let radius = full
        .as_ref()
        .map_or(BodyFilter::default().radius, |p| p.body_filter().radius);
    let mut sensor = DepthSensor::new(crate::cli_data::sensor_config(args, radius)?);

    let mut paths = find_clips(&mocap)?;
    let mut results: BTreeMap<&str, Vec<ClipResult>> = BTreeMap::new();
    let mut frames_total = 0;
    let (mut ground_truth_feet, mut height_errors) = (Vec::new(), Vec::new());
    // The true body's own PC-loss per clip: what the sensor's noise, holes and bias leave
    // however right the pose (the floor under every method's PC-loss).
    let mut ground_truth_pcs = Vec::new();
    let mut clips_done = 0;
    // The SPC labels of the `xrmbt` pipeline's points, and how often its legs were fitted to
    // the points (leg-frames).
    let mut label_score = PointLabelScore::default();
    let (mut legs_fitted, mut legs_frames) = (0usize, 0usize);
    let mut legs_in_view = LegsInView::default();
    let started = std::time::Instant::now();
    paths.retain(|p| p.exists() && scored(&label_for(p).subject));
    for path in &paths {
        let clip = load_clip(path)?;
        // The body is drawn from the clip's name, so adding clips to the folder changes no
        // other clip's body.
        let mut rng = Rng::new(seed ^ name_hash(&clip.name).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let height = rng.range(min_height, max_height);
        // A build that cannot be this tall (a short, slight one at 2 m) is drawn again.
        let mut body = None;
        for _ in 0..20 {
            if let Ok(b) = model.body_of_height(&BodyShape::random_adult(&mut rng), height) {
                body = Some(b.decimated(0.02));
                break;
            }
        }
        let body = body.ok_or(format!("no build of the body model is {height:.2} m tall"))?;
        let clip = clip.on_skeleton(&body.skeleton);
        let parts = body.vertex_joint();
        let room = Room::around(&clip);
        let n = clip.frames().min(max_frames);
        let given = match skeleton_mode {
            SkeletonMode::True => Some(body.skeleton.clone()),
            SkeletonMode::Canonical => Some(Skeleton::default()),
            SkeletonMode::Estimated | SkeletonMode::Size => None,
        };
        let known_size = (skeleton_mode == SkeletonMode::Size).then_some(BodySize {
            height: body.height,
            arm_span: body.arm_span(),
        });
        let mut ik = IkBaseline::new(given.clone().unwrap_or_default());
        sensor.reset();
        let mut feet = FootLock::new(foot_lock);
        let mut depth_legs = depth_legs_setting.map(DepthLegs::new);
        for p in std::iter::once(&mut synth_only)
            .chain(full.iter_mut())
            .chain(extras.iter_mut())
        {
            p.estimate_size = given.is_none();
            if let Some(s) = &given {
                p.skeleton = s.clone();
            }
            if known_size.is_some() {
                // (`set_body_size` also turns the estimate on: not for a given skeleton.)
                p.set_body_size(known_size);
            }
            p.forget_size();
            p.reset();
        }
        let mut methods: Vec<&str> = if full.is_some() {
            vec!["ik", "synthesis", "xrmbt_raw", "xrmbt"]
        } else {
            vec!["ik", "synthesis"]
        };
        if !extras.is_empty() {
            methods.push("xrmbt_ensemble");
        }
        let mut pred_pos = vec![Vec::with_capacity(n); methods.len()];
        let mut pred_rot = vec![Vec::with_capacity(n); methods.len()];
        let mut pcs = vec![Vec::new(); methods.len()];
        let mut gt_pcs = Vec::new();
        // The last few frames' true pose and each method's: the PC-loss compares a depth frame
        // with the pose of the moment it shows (a lagging sensor's points are not where the
        // body is now, and the current pose would be scored for lagging).
        let mut gt_poses: VecDeque<Pose> = VecDeque::new();
        let mut poses: Vec<VecDeque<Pose>> = vec![VecDeque::new(); methods.len()];
        let (mut gt_pos, mut gt_rot) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut leg_points = Vec::with_capacity(n);
        let mut skinned = Vec::new();
        // (The skin a PC-loss is scored on: a method's pose or the truth's.)
        let mut scored_skin = Vec::new();
        for t in 0..n {
            let pose = clip.pose(t);
            body.skin(&pose, &mut skinned);
            let d = devices.devices(&pose, Some(&mut rng));
            let tp = devices.three_point(&d);
            let sensed = sensor.simulate(&body, &skinned, &parts, &room, &d, &mut rng);
            leg_points.push(
                sensed
                    .labels
                    .iter()
                    .filter(|&&l| is_lower_leg(l as usize))
                    .count(),
            );
            gt_poses.push_back(pose);
            while gt_poses.len() > MAX_DEPTH_AGE + 1 {
                gt_poses.pop_front();
            }
            let depth = (!sensed.points.is_empty()).then(|| {
                (
                    sensed.points.as_slice(),
                    sensed.sensor.map_or(Vec3::ZERO, |s| s.position),
                )
            });
            let s = synth_only.step(&FrameInput {
                three_point: tp,
                depth: None,
            });
            // Every method poses on the same skeleton: the body's, the canonical or the one
            // estimated from the 3 points so far (the synthesis pipeline's).
            let skeleton = synth_only.skeleton.clone();
            ik.skeleton.clone_from(&skeleton);
            let (ik_local, ik_root) = ik.solve(&tp);
            let mut outs: Vec<([Quat; NUM_JOINTS], Vec3)> = vec![(ik_local, ik_root)];
            outs.push((s.local, s.root));
            if let Some(p) = &mut full {
                let network_depth = depth.filter(|_| !withhold_depth);
                let x = p.step(&FrameInput {
                    three_point: tp,
                    depth: network_depth,
                });
                outs.push((x.local, x.root));
                // The product's output: planted feet, hands on the controllers (in the
                // pipeline's order).
                let mut aligned = x.local;
                if let Some((_, _, labels)) = p.labelled_points() {
                    label_score.add(&sensed.labels, labels, NUM_CLASSES);
                }
                if let Some(d) = &mut depth_legs {
                    let depth = p
                        .labelled_points()
                        .map(|(points, sensor, _)| (points, sensor));
                    d.apply(
                        &skeleton,
                        &mut aligned,
                        x.root,
                        depth,
                        [tp.left.position, tp.right.position],
                    );
                    legs_fitted += d.seen().iter().filter(|s| **s).count();
                    legs_frames += 2;
                }
                feet.apply(&skeleton, &mut aligned, x.root, &tp);
                xrmbt_core::ik::reach_arms(
                    &skeleton,
                    &mut aligned,
                    x.root,
                    &tp.left,
                    &tp.right,
                    None,
                );
                outs.push((aligned, x.root));
                if !extras.is_empty() {
                    // Sum the members' joint rotations (signs aligned), normalise, and hang the
                    // average under the first member's head.
                    let mut sum = x.local;
                    for e in &mut extras {
                        let y = e.step(&FrameInput {
                            three_point: tp,
                            depth: network_depth,
                        });
                        for (s, q) in sum.iter_mut().zip(y.local) {
                            *s += if s.dot(q) < 0.0 { -q } else { q };
                        }
                    }
                    let mut local = sum.map(|q| q.normalize());
                    let head = skeleton.forward(x.root, &x.local).positions[15];
                    let root = head - skeleton.forward(Vec3::ZERO, &local).positions[15];
                    xrmbt_core::ik::reach_arms(
                        &skeleton, &mut local, root, &tp.left, &tp.right, None,
                    );
                    outs.push((local, root));
                }
            }
            // (How many frames back the depth shows, within what is kept.)
            let age = sensed.age.min(gt_poses.len() - 1);
            for (m, (local, root)) in outs.into_iter().enumerate() {
                let predicted = skeleton.forward(root, &local);
                poses[m].push_back(predicted);
                while poses[m].len() > MAX_DEPTH_AGE + 1 {
                    poses[m].pop_front();
                }
                if let (Some((pts, _)), true) = (depth, t % 10 == 0) {
                    body.skin(&poses[m][poses[m].len() - 1 - age], &mut scored_skin);
                    pcs[m].push(100.0 * pc_loss(pts, &scored_skin));
                }
                pred_pos[m].push(predicted.positions);
                pred_rot[m].push(local);
            }
            if let (Some((pts, _)), true) = (depth, t % 10 == 0) {
                body.skin(&gt_poses[gt_poses.len() - 1 - age], &mut scored_skin);
                gt_pcs.push(100.0 * pc_loss(pts, &scored_skin));
            }
            gt_pos.push(pose.positions);
            gt_rot.push(clip.local[t]);
        }
        ground_truth_feet.push(foot_metrics(&gt_pos, &gt_pos, clip.fps));
        if !gt_pcs.is_empty() {
            ground_truth_pcs.push(mean_or_nan(&gt_pcs));
        }
        let estimated = synth_only.size_estimate().size.height;
        height_errors.push(100.0 * (estimated - body.height).abs());
        legs_in_view.add_clip(&leg_points, &methods, &pred_pos, &gt_pos);
        for (m, name) in methods.iter().enumerate() {
            let metrics = evaluate_sequence(&pred_pos[m], &gt_pos, &pred_rot[m], &gt_rot, clip.fps)
                .map_err(|e| Error::content(path, format!("{name}: {e}")))?;
            results.entry(name).or_default().push(ClipResult {
                action: clip.action.clone(),
                metrics,
                pc_loss_cm: mean_or_nan(&pcs[m]),
            });
        }
        frames_total += n;
        clips_done += 1;
        eprintln!(
            "[{clips_done}] {:<24} {:>5} frames  {:>6.1} s  height {:.2} m for {:.2}  synthesis lower {:.1} cm{}",
            clip.name,
            n,
            started.elapsed().as_secs_f32(),
            estimated,
            body.height,
            results["synthesis"]
                .last()
                .map_or(0.0, |r| r.metrics.lower_pe_cm),
            results
                .get("xrmbt")
                .and_then(|v| v.last())
                .map_or(String::new(), |r| format!(
                    ", xrmbt lower {:.1} cm, skating {:.1} cm/s",
                    r.metrics.lower_pe_cm, r.metrics.foot_skating_cms
                ))
        );
    }
    if clips_done == 0 {
        return Err(format!("no clips to evaluate under {}", mocap.display()).into());
    }
    let mut methods = BTreeMap::new();
    for (name, list) in &results {
        let all: Vec<&ClipResult> = list.iter().collect();
        let mut m = summarise(&all);
        let mut actions: Vec<&str> = list.iter().map(|r| r.action.as_str()).collect();
        actions.sort();
        actions.dedup();
        for a in actions {
            let subset: Vec<&ClipResult> = list.iter().filter(|r| r.action == a).collect();
            m.by_action.insert(a.to_string(), summarise(&subset));
        }
        methods.insert(name.to_string(), m);
    }
    let gt = SequenceMetrics::mean(&ground_truth_feet);
    let ground_truth_pc = mean_or_nan(&ground_truth_pcs);
    let mean_height_error = height_errors.iter().sum::<f32>() / height_errors.len() as f32;
    let leg_confusion = label_score.leg_confusion();
    let json = serde_json::json!({
        "split": part.map_or("all", Part::name),
        "subjects": subjects,
        "clips": clips_done,
        "frames": frames_total,
        "skeleton": flag(args, "--skeleton").unwrap_or("estimated"),
        "heights_m": [min_height, max_height],
        "sensor": sensor_name,
        "depth_given": !withhold_depth,
        "foot_lock": format!("{foot_lock:?}"),
        "depth_legs": format!("{depth_legs_setting:?}"),
        "mirror_twin": mirror_twin.name(),
        "legs_fitted": legs_fitted as f32 / legs_frames.max(1) as f32,
        "point_labels": {
            "frames": label_score.frames,
            "accuracy": label_score.accuracy(),
            "leg_recall": label_score.leg_recall(),
            "leg_points_per_frame": label_score.leg_points_per_frame(),
            "leg_labelled_as": {
                "own_joint": leg_confusion.own,
                "other_lower_leg_joint": leg_confusion.other_lower_leg,
                "hips": leg_confusion.hips,
                "rest_of_body": leg_confusion.rest_of_body,
                "background": leg_confusion.background,
            },
        },
        // The size estimate at each clip's end against the body's height (`estimated` only).
        "height_error_cm": if given_skeleton(skeleton_mode) { f32::NAN } else { mean_height_error },
        "ground_truth": {
            "floor_penetration_cm": gt.floor_penetration_cm,
            "foot_skating_cms": gt.foot_skating_cms,
            "lowest_foot_cm": gt.lowest_foot_cm,
            "pc_loss_cm": ground_truth_pc,
        },
        // Where the depth saw the legs: the lower body's error over those frames only.
        "legs_in_view": legs_in_view.json(),
        "methods": methods,
    });
    error::write_json(&out, &json)?;
    print_tables(
        &methods,
        args.contains(&"--action-table"),
        args.contains(&"--joint-table"),
    );
    println!(
        "\nground truth: floor penetration {:.2} cm, foot skating {:.1} cm/s, lowest foot {:.2} cm, \
         PC-loss {:.2} cm{}",
        gt.floor_penetration_cm,
        gt.foot_skating_cms,
        gt.lowest_foot_cm,
        ground_truth_pc,
        if given_skeleton(skeleton_mode) {
            String::new()
        } else {
            format!("; estimated height off by {mean_height_error:.2} cm")
        }
    );
    legs_in_view.print();
    if label_score.frames > 0 {
        println!(
            "SPC point labels ({} depth frames): {:.1} % right; lower-leg points {:.1} % right \
             ({:.2} per frame; labelled as another lower-leg joint {:.1} %, a hip {:.1} %, the \
             rest of the body {:.1} %, background {:.1} %)",
            label_score.frames,
            100.0 * label_score.accuracy(),
            100.0 * label_score.leg_recall(),
            label_score.leg_points_per_frame(),
            100.0 * leg_confusion.other_lower_leg,
            100.0 * leg_confusion.hips,
            100.0 * leg_confusion.rest_of_body,
            100.0 * leg_confusion.background,
        );
    }
    if legs_frames > 0 {
        println!(
            "legs fitted to the points below the hips in {:.1} % of leg-frames",
            100.0 * legs_fitted as f32 / legs_frames as f32
        );
    }
    let plot = out.with_extension("png");
    box_plot(&results, &plot)?;
    eprintln!(
        "wrote {} and {} ({clips_done} clips, {frames_total} frames)",
        out.display(),
        plot.display()
    );
    Ok(())
}

/// `--foot-lock name=value,…`: the `xrmbt` row's foot lock, fields of [`FootLockConfig`]
/// (metres, m/s, model frames) changed from their defaults.
pub fn foot_lock_config(spec: Option<&str>) -> Result<FootLockConfig> {
    let mut c = FootLockConfig::default();
    for (name, v) in name_values("--foot-lock", spec)? {
        let switch = match name {
            "enabled" => Some(&mut c.enabled),
            "arms_cue" => Some(&mut c.arms_cue),
            "stance_drag" => Some(&mut c.stance_drag),
            "scale_with_size" => Some(&mut c.scale_with_size),
            _ => None,
        };
        if let Some(on) = switch {
            *on = v != 0.0; // (1: on, 0: off)
            continue;
        }
        if name == "cue_lead_window" {
            // Frames over which the arms' lead is measured (0: their cue is never delayed).
            if !(0.0..=3600.0).contains(&v) {
                return Err(
                    format!("--foot-lock cue_lead_window={v}: expected 0–3600 frames").into(),
                );
            }
            c.gait.lead.window = v as usize;
            continue;
        }
        let field = match name {
            "contact_height" => &mut c.contact_height,
            "contact_speed" => &mut c.contact_speed,
            "still_speed" => &mut c.still_speed,
            "still_contact_height" => &mut c.still_contact_height,
            "release_height" => &mut c.release_height,
            "release_rise" => &mut c.release_rise,
            "release_distance" => &mut c.release_distance,
            "release_reach" => &mut c.release_reach,
            "release_turn" => &mut c.release_turn,
            "step_frames" => &mut c.step_frames,
            "step_height" => &mut c.step_height,
            "flatten_frames" => &mut c.flatten_frames,
            "drift_speed" => &mut c.drift_speed,
            "stance_contact_height" => &mut c.stance_contact_height,
            "swing_release_frames" => &mut c.swing_release_frames,
            "land_ahead" => &mut c.land_ahead,
            "toe_in" => &mut c.toe_in,
            "walk_speed" => &mut c.gait.walk_speed,
            "hands_below_head" => &mut c.gait.hands_below_head,
            "max_rise_speed" => &mut c.gait.max_rise_speed,
            "swing_speed" => &mut c.gait.swing_speed,
            _ => return Err(format!("--foot-lock: no field `{name}`").into()),
        };
        *field = v;
    }
    Ok(c)
}

/// `--leg-lead FRAMES[,TURN_SMOOTHING]`: [`LegLeadConfig`] (the default when not given).
fn leg_lead_config(spec: Option<&str>) -> Result<LegLeadConfig> {
    let Some(spec) = spec else {
        return Ok(LegLeadConfig::default());
    };
    let values: Vec<f32> = spec
        .split(',')
        .map(|v| v.parse::<f32>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .ok_or(format!(
            "--leg-lead: `{spec}` is not FRAMES[,TURN_SMOOTHING]"
        ))?;
    match values[..] {
        [frames] => Ok(LegLeadConfig {
            frames,
            ..Default::default()
        }),
        [frames, turn_smoothing] => Ok(LegLeadConfig {
            frames,
            turn_smoothing,
        }),
        _ => Err(format!("--leg-lead: `{spec}` is not FRAMES[,TURN_SMOOTHING]").into()),
    }
}

/// `--mirror-twin off | depth | all` ([`MirrorTwin`]'s names); without it, the SDK's default.
pub fn mirror_twin_flag(args: &[&str]) -> Result<MirrorTwin> {
    match flag(args, "--mirror-twin") {
        None => Ok(MirrorTwin::default()),
        Some(name) => MirrorTwin::from_name(name)
            .ok_or_else(|| format!("--mirror-twin: `{name}` is not one of off, depth, all").into()),
    }
}

/// `--depth-legs on | off | name=value,…`: the `xrmbt` row's legs fitted to the points below
/// the hips (on, the runtime's default; off gives `None`), fields of [`DepthLegsConfig`]
/// changed from their defaults.
fn depth_legs_config(spec: Option<&str>) -> Result<Option<DepthLegsConfig>> {
    let spec = match spec {
        Some("off") => return Ok(None),
        None | Some("on") => None,
        other => other,
    };
    let mut c = DepthLegsConfig::default();
    for (name, v) in name_values("--depth-legs", spec)? {
        let count = match name {
            "min_points" => Some(&mut c.min_points),
            "iterations" => Some(&mut c.iterations),
            _ => None,
        };
        if let Some(count) = count {
            *count = v as usize;
            continue;
        }
        if name == "raised_follow" {
            c.raised_follow = Some(v);
            continue;
        }
        let field = match name {
            "thigh_radius" => &mut c.thigh_radius,
            "shin_radius" => &mut c.shin_radius,
            "foot_radius" => &mut c.foot_radius,
            "below_hips" => &mut c.below_hips,
            "above_hips" => &mut c.above_hips,
            "torso_clearance" => &mut c.torso_clearance,
            "arm_clearance" => &mut c.arm_clearance,
            "hand_clearance" => &mut c.hand_clearance,
            "max_distance" => &mut c.max_distance,
            "midline" => &mut c.midline,
            "damping" => &mut c.damping,
            "follow" => &mut c.follow,
            "raised_height" => &mut c.raised_height,
            "max_correction" => &mut c.max_correction,
            _ => return Err(format!("--depth-legs: no field `{name}`").into()),
        };
        *field = v;
    }
    Ok(Some(c))
}

/// A `name=value,…` flag's pairs, each value a number.
fn name_values<'a>(flag: &str, spec: Option<&'a str>) -> Result<Vec<(&'a str, f32)>> {
    spec.into_iter()
        .flat_map(|s| s.split(','))
        .filter(|s| !s.is_empty())
        .map(|item| {
            let (name, value) = item
                .split_once('=')
                .ok_or(format!("{flag}: `{item}` is not name=value"))?;
            let v: f32 = value
                .parse()
                .map_err(|_| format!("{flag}: `{value}` is not a number"))?;
            Ok((name, v))
        })
        .collect()
}

/// The skeleton every method poses on (`--skeleton`).
#[derive(Clone, Copy, PartialEq)]
enum SkeletonMode {
    /// The evaluated body's own: what the networks alone can do.
    True,
    /// Estimated online from the 3 points, as the runtime does: what a user gets.
    Estimated,
    /// The body's own height and arm span through the model's proportion map: what an app
    /// that sets them gets (`createBodyTracker({ height, armSpan })`).
    Size,
    /// The one fixed skeleton for everyone (before the size estimate).
    Canonical,
}

fn given_skeleton(mode: SkeletonMode) -> bool {
    matches!(mode, SkeletonMode::True | SkeletonMode::Canonical)
}

fn print_tables(methods: &BTreeMap<String, MethodMetrics>, by_action: bool, by_joint: bool) {
    println!("| method | MPJRE ° | MPJPE cm | MPJVE cm/s | jitter × GT | upper PE cm | lower PE cm | hand PE cm | PC-loss cm | in floor cm | skating cm/s | lowest foot cm | lowest foot err cm |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, m) in methods {
        println!(
            "| {name} | {:.2} | {:.2} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} | {:.2} |",
            m.mpjre_deg,
            m.mpjpe_cm,
            m.mpjve_cms,
            m.jitter_ratio,
            m.mpjpe_upper_cm,
            m.mpjpe_lower_cm,
            m.hand_pe_cm,
            m.pc_loss_cm,
            m.floor_penetration_cm,
            m.foot_skating_cms,
            m.lowest_foot_cm,
            m.lowest_foot_error_cm
        );
    }
    if by_joint {
        joint_table(methods);
    }
    if by_action {
        action_table("Lower-body MPJPE (cm)", methods, |m| m.mpjpe_lower_cm);
        // The paper's Table 3 columns (— where an action's clips have no depth frame with points).
        action_table("PC-loss (cm)", methods, |m| m.pc_loss_cm);
    }
}

/// One row per joint, one column per method, of its mean position error (cm).
fn joint_table(methods: &BTreeMap<String, MethodMetrics>) {
    method_table(
        "Position error (cm) by joint",
        "joint",
        &JOINT_NAMES,
        methods,
        |m, joint| m.joint_pe_cm[joint],
    );
}

/// One row per action, one column per method, of `value`.
fn action_table(
    title: &str,
    methods: &BTreeMap<String, MethodMetrics>,
    value: impl Fn(&MethodMetrics) -> f32,
) {
    let actions: Vec<&str> = methods
        .values()
        .next()
        .map(|m| m.by_action.keys().map(|a| a.as_str()).collect())
        .unwrap_or_default();
    method_table(
        &format!("{title} by action"),
        "action",
        &actions,
        methods,
        |m, a| value(&m.by_action[a]),
    );
}

/// A markdown table: one row per `rows` entry, one column per method, of `value` (— where
/// it is NaN).
fn method_table(
    title: &str,
    row_name: &str,
    rows: &[&str],
    methods: &BTreeMap<String, MethodMetrics>,
    value: impl Fn(&MethodMetrics, &str) -> f32,
) {
    let names: Vec<&str> = methods.keys().map(|s| s.as_str()).collect();
    println!("\n{title}:\n");
    println!("| {row_name} | {} |", names.join(" | "));
    println!("|---|{}", "---|".repeat(names.len()));
    for row in rows {
        let cells: Vec<String> = names
            .iter()
            .map(|n| match value(&methods[*n], row) {
                v if v.is_nan() => "—".to_string(),
                v => format!("{v:.2}"),
            })
            .collect();
        println!("| {row} | {} |", cells.join(" | "));
    }
}

/// Lower-body MPJPE per clip, boxes per action (x) and method (colour): the paper's Fig. 6.
/// Boxes span the quartiles, whiskers the extremes; the y axis runs from 0 to the largest value.
fn box_plot(results: &BTreeMap<&str, Vec<ClipResult>>, path: &Path) -> Result<()> {
    const COLORS: [[u8; 3]; 4] = [[150, 150, 150], [30, 90, 230], [230, 60, 30], [40, 160, 60]];
    let mut actions: Vec<&str> = results
        .values()
        .flatten()
        .map(|r| r.action.as_str())
        .collect();
    actions.sort();
    actions.dedup();
    let top = results
        .values()
        .flatten()
        .map(|r| r.metrics.lower_pe_cm)
        .fold(1.0f32, f32::max);
    let group = 30.0 * results.len().max(1) as f32 + 40.0;
    let w = (group as usize * actions.len().max(1) + 100).max(640);
    let mut img = Image::new(w, 460, [255, 255, 255]);
    let axes = Axes::in_image(
        &img,
        (0.0, actions.len().max(1) as f64),
        (0.0, top as f64),
        false,
    );
    axes.draw(
        &mut img,
        "Lower-body MPJPE per clip (boxes: quartiles, whiskers: range)",
        "action",
        "lower-body MPJPE (cm)",
        false,
    );
    let y_of = |v: f32| axes.px(0.0, v as f64).1;
    let slot = axes.width / actions.len().max(1) as f32;
    for (ai, action) in actions.iter().enumerate() {
        let centre = axes.left + (ai as f32 + 0.5) * slot;
        let label_x = centre as i32 - 4 * action.chars().count() as i32;
        img.text(
            label_x,
            (axes.top + axes.height) as i32 + 8,
            action,
            1,
            BLACK,
        );
        let first = centre - 15.0 * results.len() as f32;
        for (mi, list) in results.values().enumerate() {
            let mut v: Vec<f32> = list
                .iter()
                .filter(|r| r.action == *action)
                .map(|r| r.metrics.lower_pe_cm)
                .collect();
            if v.is_empty() {
                continue;
            }
            v.sort_by(f32::total_cmp);
            let q = |f: f32| v[((v.len() - 1) as f32 * f).round() as usize];
            let x = first + mi as f32 * 30.0 + 4.0;
            let c = COLORS[mi % COLORS.len()];
            img.line(
                (x + 10.0, y_of(v[0])),
                (x + 10.0, y_of(*v.last().expect("non-empty"))),
                c,
            );
            for yy in y_of(q(0.75)) as i32..=y_of(q(0.25)) as i32 {
                img.line((x, yy as f32), (x + 20.0, yy as f32), c);
            }
            img.line((x - 2.0, y_of(q(0.5))), (x + 22.0, y_of(q(0.5))), BLACK);
        }
    }
    let entries: Vec<(&str, [u8; 3])> = results
        .keys()
        .enumerate()
        .map(|(i, name)| (*name, COLORS[i % COLORS.len()]))
        .collect();
    axes.legend(&mut img, &entries);
    img.save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foot_lock_flags_switch_and_set_fields() {
        let c = foot_lock_config(Some("enabled=0,arms_cue=0,release_reach=1.2")).unwrap();
        assert!(!c.enabled && !c.arms_cue && c.stance_drag);
        assert_eq!(c.release_reach, 1.2);
        assert_eq!(foot_lock_config(None).unwrap(), FootLockConfig::default());
        let err = foot_lock_config(Some("bogus=1")).unwrap_err().to_string();
        assert!(err.contains("no field `bogus`"), "{err}");
    }
}

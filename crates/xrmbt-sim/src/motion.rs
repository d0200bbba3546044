//! A motion clip on the canonical skeleton at the model rate (60 fps), with its labels.

use crate::retarget::Retargeted;
use crate::{labels, Error, Result};
use std::path::Path;
use xrmbt_core::glam::{DVec3, Quat, Vec3};
use xrmbt_core::skeleton::{mirror_local_rotations, Joint, Pose, Skeleton, NUM_JOINTS};

/// Height of the toe-ball joint at ground contact, measured on the CMU ASF walks whose
/// capture floor is real (2nd percentile of the lower foot joint: −2.0 and 1.3 cm for 02_01,
/// 02_02) and DeepMimic's walk (1.9 cm). Used to ground files without a reliable floor.
pub const FOOT_CONTACT_HEIGHT: f32 = 0.01;

/// The model rate (AGRoL's).
pub const MODEL_FPS: f32 = xrmbt_core::MODEL_RATE_HZ;

/// Height of the toe-ball ("foot") joint above the sole, added to the rest-pose skeleton
/// height to get a standing height.
pub const FOOT_JOINT_ABOVE_SOLE: f32 = xrmbt_core::skeleton::FOOT_CLEARANCE;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceFormat {
    AsfAmc,
    Bvh,
    DeepMimic,
}

impl SourceFormat {
    pub fn name(self) -> &'static str {
        match self {
            SourceFormat::AsfAmc => "asf/amc",
            SourceFormat::Bvh => "bvh",
            SourceFormat::DeepMimic => "deepmimic",
        }
    }
}

#[derive(Clone, Debug)]
pub struct MotionClip {
    /// File stem, e.g. `02_01`.
    pub name: String,
    /// Subject id used for the train/val split (`cmu_02`, `deepmimic`, …).
    pub subject: String,
    /// The source's own description (CMU's motion description or the DeepMimic file name).
    pub description: String,
    /// Coarse action class for tables (walking, running, dance, …).
    pub action: String,
    pub format: SourceFormat,
    pub fps: f32,
    pub skeleton: Skeleton,
    /// Top of the head relative to the head joint, in the head's rest frame.
    pub head_top: Vec3,
    pub root: Vec<Vec3>,
    pub local: Vec<[Quat; NUM_JOINTS]>,
    pub mirrored: bool,
    /// Frames rebuilt by [`repair_glitches`] (mocap marker swaps, splices).
    pub repaired_frames: usize,
    /// The capture floor's tilt [`MotionClip::level_floor`] removed, degrees.
    pub floor_tilt_deg: f32,
}

impl MotionClip {
    pub fn from_retargeted(r: Retargeted, format: SourceFormat, path: &Path) -> Result<Self> {
        let (root, local) = resample(&r.root, &r.local, r.fps, MODEL_FPS);
        if root.is_empty() {
            return Err(Error::Invalid(format!("{}: no frames", path.display())));
        }
        let info = labels::label_for(path);
        let mut clip = MotionClip {
            name: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            subject: info.subject,
            description: info.description.clone(),
            action: labels::action_class(&info.description).to_string(),
            format,
            fps: MODEL_FPS,
            skeleton: r.skeleton,
            head_top: r.head_top,
            root,
            local,
            mirrored: false,
            repaired_frames: 0,
            floor_tilt_deg: 0.0,
        };
        clip.repaired_frames = repair_glitches(&mut clip);
        clip.floor_tilt_deg = clip.level_floor();
        if format == SourceFormat::Bvh {
            clip.ground();
        }
        Ok(clip)
    }

    /// Level a tilted capture floor: fit a plane to the planted foot (the lower foot joint
    /// where it moves under [`PLANTED_SPEED_MPS`]) and turn the whole motion about the
    /// plane's centre so that the plane is horizontal. Some CMU sessions are about 1° off
    /// (02_01, subject 8's walks: the planted feet rise 1.6–1.9 cm per metre walked). Only a
    /// clean fit is used — samples spread over at least [`LEVEL_MIN_SPAN_M`], residuals under
    /// [`LEVEL_MAX_RMS_M`], a tilt between [`LEVEL_MIN_TILT_DEG`] and [`LEVEL_MAX_TILT_DEG`] — so climbing, terrain and standing
    /// clips stay as captured. Returns the tilt removed, in degrees (0 when none).
    pub fn level_floor(&mut self) -> f32 {
        let Some((normal, centre)) = self.floor_plane() else {
            return 0.0;
        };
        let tilt = normal.angle_between(Vec3::Y).to_degrees();
        if !(LEVEL_MIN_TILT_DEG..=LEVEL_MAX_TILT_DEG).contains(&tilt) {
            return 0.0;
        }
        let turn = xrmbt_core::rotation::rotation_between(normal, Vec3::Y);
        for (root, local) in self.root.iter_mut().zip(self.local.iter_mut()) {
            *root = centre + turn * (*root - centre);
            local[0] = (turn * local[0]).normalize();
        }
        tilt
    }

    /// The plane through the planted-foot samples (its upward normal and centre), where the
    /// samples fit one.
    fn floor_plane(&self) -> Option<(Vec3, Vec3)> {
        let feet = [Joint::LFoot.index(), Joint::RFoot.index()];
        let poses: Vec<Pose> = (0..self.frames()).map(|t| self.pose(t)).collect();
        let mut samples = Vec::new();
        for w in poses.windows(2) {
            let lower = feet
                .into_iter()
                .min_by(|&a, &b| w[1].positions[a].y.total_cmp(&w[1].positions[b].y))
                .expect("two feet");
            let speed = (w[1].positions[lower] - w[0].positions[lower]).length() * self.fps;
            if speed < PLANTED_SPEED_MPS {
                samples.push(w[1].positions[lower].as_dvec3());
            }
        }
        if samples.len() < 10 {
            return None;
        }
        // The slope is measured only along horizontal directions the samples spread over:
        // a straight walk shows its slope along the walk, not across the 20 cm between feet.
        let n = samples.len() as f64;
        let mean = samples.iter().copied().sum::<DVec3>() / n;
        let (mut sxx, mut sxz, mut szz) = (0.0, 0.0, 0.0);
        for p in &samples {
            let d = *p - mean;
            sxx += d.x * d.x;
            sxz += d.x * d.z;
            szz += d.z * d.z;
        }
        let angle = 0.5 * (2.0 * sxz).atan2(sxx - szz);
        let axes = [
            DVec3::new(angle.cos(), 0.0, angle.sin()),
            DVec3::new(-angle.sin(), 0.0, angle.cos()),
        ];
        let mut slope = DVec3::ZERO;
        for axis in axes {
            let along: Vec<f64> = samples.iter().map(|p| (*p - mean).dot(axis)).collect();
            let span = along.iter().fold(f64::MIN, |a, &b| a.max(b))
                - along.iter().fold(f64::MAX, |a, &b| a.min(b));
            if span >= LEVEL_MIN_SPAN_M as f64 {
                let cov: f64 = along
                    .iter()
                    .zip(&samples)
                    .map(|(u, p)| u * (p.y - mean.y))
                    .sum();
                let var: f64 = along.iter().map(|u| u * u).sum();
                slope += axis * (cov / var);
            }
        }
        if slope == DVec3::ZERO {
            return None;
        }
        let rms = (samples
            .iter()
            .map(|p| {
                let d = *p - mean;
                (d.y - slope.x * d.x - slope.z * d.z).powi(2)
            })
            .sum::<f64>()
            / n)
            .sqrt();
        (rms < LEVEL_MAX_RMS_M as f64).then(|| {
            (
                Vec3::new(-slope.x as f32, 1.0, -slope.z as f32).normalize(),
                mean.as_vec3(),
            )
        })
    }

    /// Put the floor under the feet: the 2nd percentile of the lower foot joint's height
    /// goes to [`FOOT_CONTACT_HEIGHT`]. For BVH, whose files carry no reliable floor (the
    /// iClone conversions place the root at different heights from file to file).
    pub fn ground(&mut self) {
        let mut lowest: Vec<f32> = (0..self.frames())
            .map(|t| {
                let p = self.pose(t).positions;
                p[Joint::LFoot.index()].y.min(p[Joint::RFoot.index()].y)
            })
            .collect();
        lowest.sort_by(f32::total_cmp);
        let floor = lowest[lowest.len() * 2 / 100] - FOOT_CONTACT_HEIGHT;
        for r in &mut self.root {
            r.y -= floor;
        }
    }

    pub fn frames(&self) -> usize {
        self.root.len()
    }

    pub fn duration(&self) -> f32 {
        (self.frames().saturating_sub(1)) as f32 / self.fps
    }

    pub fn pose(&self, frame: usize) -> Pose {
        self.skeleton.forward(self.root[frame], &self.local[frame])
    }

    /// Standing height: head top above the sole in the rest T-pose.
    pub fn height(&self) -> f32 {
        let rest = self.skeleton.rest_positions(Vec3::ZERO);
        let top = rest[Joint::Head.index()].y + self.head_top.y;
        top + self.skeleton.leg_length() + FOOT_JOINT_ABOVE_SOLE
    }

    /// The left/right mirror image (an augmentation).
    pub fn mirrored(&self) -> MotionClip {
        let mut m = self.clone();
        m.skeleton = self.skeleton.mirrored();
        m.head_top = Vec3::new(-self.head_top.x, self.head_top.y, self.head_top.z);
        m.root = self
            .root
            .iter()
            .map(|r| Vec3::new(-r.x, r.y, r.z))
            .collect();
        m.local = self.local.iter().map(mirror_local_rotations).collect();
        m.mirrored = !self.mirrored;
        m.name = format!("{}_mirror", self.name);
        m
    }

    /// The same motion played `speed` times as fast (an augmentation: a slower or brisker walk
    /// by the same person), at the same frame rate. `speed` must be positive and finite.
    pub fn played_at(&self, speed: f32) -> Result<MotionClip> {
        if !(speed.is_finite() && speed > 0.0) {
            return Err(crate::Error::Invalid(format!(
                "playback speed must be positive, got {speed}"
            )));
        }
        let mut m = self.clone();
        (m.root, m.local) = resample(&self.root, &self.local, self.fps * speed, self.fps);
        if m.root.is_empty() {
            return Err(crate::Error::Invalid(format!(
                "{}: no frames left at {speed}× speed",
                self.name
            )));
        }
        if speed != 1.0 {
            m.name = format!("{}_x{speed}", self.name);
        }
        Ok(m)
    }

    /// The same motion played on another skeleton (a body shape): rotations unchanged, root
    /// translation scaled by the leg-length ratio so the feet stay on the floor.
    pub fn on_skeleton(&self, skeleton: &Skeleton) -> MotionClip {
        let scale = skeleton.leg_length() / self.skeleton.leg_length().max(1e-3);
        let mut m = self.clone();
        m.skeleton = skeleton.clone();
        m.root = self.root.iter().map(|r| *r * scale).collect();
        m
    }
}

/// A foot joint slower than this is planted (a walking foot's swing is over 2 m/s).
pub const PLANTED_SPEED_MPS: f32 = 0.25;
/// The planted feet must spread this far for a floor tilt to be measured.
pub const LEVEL_MIN_SPAN_M: f32 = 1.5;
/// Planted feet further than this (RMS) from one plane are not on one floor.
pub const LEVEL_MAX_RMS_M: f32 = 0.015;
/// Smaller tilts are within the fit's noise (0.3–0.6° on DeepMimic's synthetic floors).
pub const LEVEL_MIN_TILT_DEG: f32 = 0.75;
/// Larger ones are a slope the subject walked on, not a capture frame off level.
pub const LEVEL_MAX_TILT_DEG: f32 = 3.0;

/// Joint speeds above this are mocap glitches, not motion (a sprinter's foot peaks near 15 m/s).
pub const GLITCH_SPEED_MPS: f32 = 18.0;

/// Rebuild frames around impossible joint jumps by interpolating between the good frames on
/// either side (±3 frames of margin, so a step discontinuity becomes a 0.1 s transition).
/// Returns how many frames were rebuilt.
pub fn repair_glitches(clip: &mut MotionClip) -> usize {
    const MARGIN: usize = 3;
    let n = clip.frames();
    let mut bad = vec![false; n];
    for _pass in 0..4 {
        let poses: Vec<Pose> = (0..n).map(|t| clip.pose(t)).collect();
        let mut found = false;
        for t in 1..n {
            let jump = (0..NUM_JOINTS)
                .map(|j| (poses[t].positions[j] - poses[t - 1].positions[j]).length() * clip.fps)
                .fold(0.0, f32::max);
            if jump > GLITCH_SPEED_MPS {
                found = true;
                for b in bad
                    .iter_mut()
                    .take((t + MARGIN).min(n - 1) + 1)
                    .skip(t.saturating_sub(MARGIN))
                {
                    *b = true;
                }
            }
        }
        if !found {
            break;
        }
        let mut t = 0;
        while t < n {
            if !bad[t] {
                t += 1;
                continue;
            }
            let start = t;
            while t < n && bad[t] {
                t += 1;
            }
            let before = start.checked_sub(1);
            let after = (t < n).then_some(t);
            for k in start..t {
                let (a, b, w) = match (before, after) {
                    (Some(a), Some(b)) => (a, b, (k - a) as f32 / (b - a) as f32),
                    (Some(a), None) => (a, a, 0.0),
                    (None, Some(b)) => (b, b, 0.0),
                    (None, None) => return 0,
                };
                clip.root[k] = clip.root[a].lerp(clip.root[b], w);
                clip.local[k] = std::array::from_fn(|j| {
                    clip.local[a][j].slerp(clip.local[b][j], w).normalize()
                });
            }
        }
    }
    bad.iter().filter(|b| **b).count()
}

/// Resample root positions (lerp) and local rotations (slerp) from `src_fps` to `dst_fps`.
pub fn resample(
    root: &[Vec3],
    local: &[[Quat; NUM_JOINTS]],
    src_fps: f32,
    dst_fps: f32,
) -> (Vec<Vec3>, Vec<[Quat; NUM_JOINTS]>) {
    if root.is_empty() || root.len() != local.len() {
        return (Vec::new(), Vec::new());
    }
    if (src_fps - dst_fps).abs() < 1e-3 {
        return (root.to_vec(), local.to_vec());
    }
    let duration = (root.len() - 1) as f64 / src_fps as f64;
    let count = (duration * dst_fps as f64 + 1e-6).floor() as usize + 1;
    let mut out_root = Vec::with_capacity(count);
    let mut out_local = Vec::with_capacity(count);
    for k in 0..count {
        let f = (k as f64 / dst_fps as f64 * src_fps as f64).min((root.len() - 1) as f64);
        let i = f.floor() as usize;
        let j = (i + 1).min(root.len() - 1);
        let a = (f - i as f64) as f32;
        out_root.push(root[i].lerp(root[j], a));
        out_local.push(std::array::from_fn(|n| {
            local[i][n].slerp(local[j][n], a).normalize()
        }));
    }
    (out_root, out_local)
}

/// Load any supported clip: `.amc` (with the `.asf` beside it), `.bvh`, DeepMimic `.txt`/`.json`.
pub fn load_clip(path: &Path) -> Result<MotionClip> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "amc" => crate::asf::load(path),
        "bvh" => crate::bvh::load(path),
        "txt" | "json" => crate::deepmimic::load(path),
        _ => Err(Error::Invalid(format!(
            "{}: unknown motion format (expected .amc, .bvh or a DeepMimic .txt/.json)",
            path.display()
        ))),
    }
}

/// The shared motion capture: `$XRMBT_MOCAP_DIR`, else `../shared/data/mocap` beside the
/// checkout; `None` where it is absent (data-dependent tests then skip).
pub fn shared_mocap_dir() -> Option<std::path::PathBuf> {
    let dir = std::env::var("XRMBT_MOCAP_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/mocap")
        });
    dir.is_dir().then_some(dir)
}

/// Every clip file under `dir`, recursively, sorted (`.asf` skeletons are not clips).
pub fn find_clips(dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))?;
        for entry in entries {
            let path = entry.map_err(|e| Error::io(&d, e))?.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let ext = path
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase());
                let stem = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                match ext.as_deref() {
                    Some("amc") | Some("bvh") => out.push(path),
                    Some("txt") | Some("json") if stem.starts_with("humanoid3d_") => out.push(path),
                    _ => {}
                }
            }
        }
    }
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_halves_120_fps_and_interpolates_30_fps() {
        let root: Vec<Vec3> = (0..5).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let local: Vec<[Quat; NUM_JOINTS]> = (0..5)
            .map(|i| [Quat::from_rotation_y(0.1 * i as f32); NUM_JOINTS])
            .collect();
        let (r, l) = resample(&root, &local, 120.0, 60.0);
        assert_eq!(r.len(), 3);
        assert_eq!(r[1].x, 2.0);
        let (r, l2) = resample(&root, &local, 30.0, 60.0);
        assert_eq!(r.len(), 9);
        assert!((r[1].x - 0.5).abs() < 1e-6);
        assert!(l2[1][3].abs_diff_eq(Quat::from_rotation_y(0.05), 1e-5));
        assert!(l[2][0].abs_diff_eq(Quat::from_rotation_y(0.4), 1e-5));
    }

    /// A T-posed body stepping 30 cm at a time along −Z on a floor rising 2 cm per metre
    /// (1.15°): levelling removes the tilt and leaves the planted feet at one height; the
    /// same steps on a level floor, or in place, are left alone.
    #[test]
    fn a_tilted_floor_is_levelled_and_a_level_one_kept() {
        let steps = |rise: f32, stride: f32| {
            let root: Vec<Vec3> = (0..120)
                .map(|t| {
                    let z = -stride * (t / 10) as f32;
                    Vec3::new(0.0, 0.97 - rise * z, z)
                })
                .collect();
            MotionClip {
                name: "steps".into(),
                subject: "test".into(),
                description: String::new(),
                action: "walking".into(),
                format: SourceFormat::Bvh,
                fps: MODEL_FPS,
                skeleton: Skeleton::default(),
                head_top: Vec3::Y,
                local: vec![[Quat::IDENTITY; NUM_JOINTS]; root.len()],
                root,
                mirrored: false,
                repaired_frames: 0,
                floor_tilt_deg: 0.0,
            }
        };
        let mut tilted = steps(0.02, 0.3);
        let tilt = tilted.level_floor();
        assert!((tilt - 0.02f32.atan().to_degrees()).abs() < 0.05, "{tilt}");
        let feet: Vec<f32> = (0..tilted.frames())
            .map(|t| tilted.pose(t).positions[Joint::LFoot.index()].y)
            .collect();
        let (lo, hi) = feet
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &y| (a.min(y), b.max(y)));
        assert!(hi - lo < 2e-3, "planted feet span {} cm", 100.0 * (hi - lo));
        assert_eq!(steps(0.0, 0.3).level_floor(), 0.0);
        assert_eq!(steps(0.02, 0.0).level_floor(), 0.0, "no spread, no fit");
        assert_eq!(
            steps(0.1, 0.3).level_floor(),
            0.0,
            "5.7° is a slope, not a tilt"
        );
    }

    /// Twice as fast: every other frame, the same path; half as fast: twice the frames.
    #[test]
    fn playback_speed_resamples_in_time() {
        let clip = MotionClip {
            name: "line".into(),
            subject: "test".into(),
            description: String::new(),
            action: "walking".into(),
            format: SourceFormat::Bvh,
            fps: MODEL_FPS,
            skeleton: Skeleton::default(),
            head_top: Vec3::Y,
            root: (0..9).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect(),
            local: (0..9)
                .map(|i| [Quat::from_rotation_y(0.1 * i as f32); NUM_JOINTS])
                .collect(),
            mirrored: false,
            repaired_frames: 0,
            floor_tilt_deg: 0.0,
        };
        let fast = clip.played_at(2.0).unwrap();
        assert_eq!(fast.frames(), 5);
        assert_eq!(fast.root[2].x, 4.0);
        assert!(fast.local[2][5].abs_diff_eq(Quat::from_rotation_y(0.4), 1e-5));
        assert_eq!(fast.fps, clip.fps);
        assert!(fast.name.ends_with("_x2"));
        let slow = clip.played_at(0.5).unwrap();
        assert_eq!(slow.frames(), 17);
        assert!((slow.root[1].x - 0.5).abs() < 1e-6);
        assert_eq!(clip.played_at(1.0).unwrap().name, clip.name);
        assert!(clip.played_at(0.0).is_err() && clip.played_at(f32::NAN).is_err());
    }
}

/// The numeric checks of an imported clip (`xrmbt data inspect`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ClipStats {
    pub name: String,
    pub subject: String,
    pub format: &'static str,
    pub frames: usize,
    pub fps: f32,
    pub duration_s: f32,
    pub joints: usize,
    pub height_m: f32,
    pub foot_floor_median_cm: f32,
    /// How fast the toe-ball joints move (horizontally, frame to frame, the median) while
    /// within 2 cm of their lowest: a standing foot's slide or capture noise (walks: 0.06–0.12
    /// m/s in ASF/AMC, iClone and DeepMimic, 0.2–0.45 in the Daz-friendly conversion, whose
    /// feet jitter a few millimetres a frame; docs/DATA.md).
    pub stance_foot_speed_mps: f32,
    pub max_joint_speed_mps: f32,
    pub bone_length_cv_max: f32,
    pub repaired_frames: usize,
    pub floor_tilt_deg: f32,
    pub action: String,
    pub description: String,
}

impl MotionClip {
    pub fn stats(&self) -> ClipStats {
        let poses: Vec<Pose> = (0..self.frames()).map(|t| self.pose(t)).collect();
        let mut lowest_foot: Vec<f32> = poses
            .iter()
            .map(|p| {
                p.positions[Joint::LFoot.index()]
                    .y
                    .min(p.positions[Joint::RFoot.index()].y)
            })
            .collect();
        lowest_foot.sort_by(f32::total_cmp);
        let median = lowest_foot[lowest_foot.len() / 2];
        let mut stance_speeds = Vec::new();
        for foot in [Joint::LFoot.index(), Joint::RFoot.index()] {
            let floor = poses
                .iter()
                .map(|p| p.positions[foot].y)
                .fold(f32::MAX, f32::min);
            for w in poses.windows(2) {
                if w[1].positions[foot].y < floor + 0.02 {
                    let d = w[1].positions[foot] - w[0].positions[foot];
                    stance_speeds.push(self.fps * Vec3::new(d.x, 0.0, d.z).length());
                }
            }
        }
        stance_speeds.sort_by(f32::total_cmp);
        let stance_foot_speed = stance_speeds
            .get(stance_speeds.len() / 2)
            .copied()
            .unwrap_or(0.0);
        let mut max_speed = 0.0f32;
        for w in poses.windows(2) {
            for j in 0..NUM_JOINTS {
                max_speed =
                    max_speed.max((w[1].positions[j] - w[0].positions[j]).length() * self.fps);
            }
        }
        let mut cv_max = 0.0f32;
        for j in 1..NUM_JOINTS {
            let parent = xrmbt_core::PARENTS[j].expect("non-root");
            let lengths: Vec<f64> = poses
                .iter()
                .map(|p| (p.positions[j] - p.positions[parent]).length() as f64)
                .collect();
            let mean = lengths.iter().sum::<f64>() / lengths.len() as f64;
            if mean > 1e-4 {
                let var =
                    lengths.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lengths.len() as f64;
                cv_max = cv_max.max((var.sqrt() / mean) as f32);
            }
        }
        ClipStats {
            name: self.name.clone(),
            subject: self.subject.clone(),
            format: self.format.name(),
            frames: self.frames(),
            fps: self.fps,
            duration_s: self.duration(),
            joints: NUM_JOINTS,
            height_m: self.height(),
            foot_floor_median_cm: 100.0 * median,
            stance_foot_speed_mps: stance_foot_speed,
            max_joint_speed_mps: max_speed,
            bone_length_cv_max: cv_max,
            repaired_frames: self.repaired_frames,
            floor_tilt_deg: self.floor_tilt_deg,
            action: self.action.clone(),
            description: self.description.clone(),
        }
    }
}

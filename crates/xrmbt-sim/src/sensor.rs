//! The egocentric depth sensor: a pinhole camera on the headset that rasterises the skinned
//! body, the floor and a simple room with a z-buffer (so self-occlusion and the field of view
//! cut the cloud as on a real headset), then back-projects, adds noise and outliers, labels
//! every point, filters the body and samples P points. The paper's plain surface sampling is
//! the [`DepthMode::Surface`] option. [`SensorConfig::quest3`] is a second sensor, the stand-in
//! for real headset depth: stereo noise, holes and flying pixels at depth edges, smoothing,
//! a lower frame rate with latency, calibration bias and the hands cut out ([`StereoEffects`]).

use crate::body::Body;
use crate::raster::DepthTarget;
use std::collections::VecDeque;
use xrmbt_core::devices::DevicePoses;
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::points::{BodyFilter, BodyPoints, Intrinsics};
use xrmbt_core::Rng;

/// Label of points that are not on the body (room, floor, outliers): class 22 of 23.
pub const BACKGROUND: u8 = 22;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthMode {
    /// Rendered from the headset (partial, self-occluded), the default.
    Rendered,
    /// Points sampled uniformly over the whole body surface, as in the paper.
    Surface { count: usize },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorConfig {
    /// Depth image size. Quest 3's depth maps are coarse (Meta calls them low resolution);
    /// 160 × 160 is what reaches a WebXR page after the runtime's downsampling.
    pub width: usize,
    pub height: usize,
    /// Fields of view (radians). Quest 3's depth covers about the display's ≈ 110° × 96°;
    /// WebXR reports it aligned with the view.
    pub fov_x: f32,
    pub fov_y: f32,
    /// Downward pitch of the sensor relative to the headset (radians); WebXR depth is
    /// aligned with the view, so 0.
    pub tilt: f32,
    /// Valid range (m): Meta advises using the depth map out to 4 m only.
    pub near: f32,
    pub far: f32,
    /// The paper's noise: σ = 2 cm on every point, 2 % outliers with σ = 20 cm.
    pub noise: f32,
    pub outlier_rate: f32,
    pub outlier_noise: f32,
    /// Points farther than this from the body surface are background (10 cm).
    pub background_distance: f32,
    pub mode: DepthMode,
    /// Fewer body points than this → no depth this frame.
    pub min_points: usize,
    pub filter: BodyFilter,
    /// What a stereo depth sensor does to its image (rendered mode only); `None`: the
    /// default sensor, an exact z-buffer with the paper's point noise.
    pub stereo: Option<StereoEffects>,
}

/// A stereo depth sensor's faults, applied to the depth image before back-projection
/// (metres, radians, model frames). docs/DATA.md says where each number comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereoEffects {
    /// Depth noise along the ray, σ at 1 m; it grows with depth² (a disparity error).
    pub noise_at_1m: f32,
    /// A pixel whose depth differs from a 4-neighbour's by more than this is on an edge…
    pub edge_jump: f32,
    /// …where it is missing with this probability (a hole), or else with `flying_rate` lies
    /// between the two surfaces (a flying pixel).
    pub hole_rate: f32,
    pub flying_rate: f32,
    /// Edge-preserving smoothing: each pixel becomes the mean of its 3 × 3 neighbours within
    /// this depth of it (0: none).
    pub smoothing_range: f32,
    /// A new depth frame every `frame_interval` model frames, showing the scene
    /// `latency_frames` model frames ago; the frames between repeat the last one.
    pub frame_interval: usize,
    pub latency_frames: usize,
    /// The depth camera's calibration error against the headset: rotation (radians, about x,
    /// y, z of the sensor), translation (sensor frame) and depth scale.
    pub extrinsic_rotation: Vec3,
    pub extrinsic_translation: Vec3,
    pub depth_scale: f32,
    /// Points within this of a controller are removed (the runtime's hand removal; 0: kept).
    pub hand_cutout: f32,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            width: 160,
            height: 160,
            fov_x: 110f32.to_radians(),
            fov_y: 96f32.to_radians(),
            tilt: 0.0,
            near: 0.1,
            far: 4.0,
            noise: 0.02,
            outlier_rate: 0.02,
            outlier_noise: 0.2,
            background_distance: 0.10,
            mode: DepthMode::Rendered,
            min_points: 20,
            filter: BodyFilter::default(),
            stereo: None,
        }
    }
}

impl StereoEffects {
    /// Quest 3's depth as this project guesses it (docs/DATA.md, "The quest3 sensor").
    pub const QUEST3: StereoEffects = StereoEffects {
        noise_at_1m: 0.01,
        edge_jump: 0.1,
        hole_rate: 0.5,
        flying_rate: 0.3,
        smoothing_range: 0.05,
        frame_interval: 2,
        latency_frames: 3,
        extrinsic_rotation: Vec3::new(0.005, -0.003, 0.002),
        extrinsic_translation: Vec3::new(0.004, -0.003, 0.002),
        depth_scale: 1.01,
        hand_cutout: 0.0,
    };
}

/// One simulated depth frame.
#[derive(Clone, Debug, Default)]
pub struct SensorFrame {
    pub sensor: Option<RigidPose>,
    /// View depth per pixel, 0 = no reading (rendered mode only).
    pub depth: Vec<f32>,
    /// The back-projected (noisy) points near the user (within the body filter's radius plus
    /// 2.5 outlier σ) and their labels.
    pub all_points: Vec<Vec3>,
    pub all_labels: Vec<u8>,
    /// The P sampled points (world) and their labels; empty when there was not enough body.
    pub points: Vec<Vec3>,
    pub labels: Vec<u8>,
    /// How many frames ago the scene it shows was (0 without stereo effects; with them the
    /// latency, plus one for each frame that repeats it).
    pub age: usize,
}

/// The room: floor at y = 0 and four walls, tessellated so that tiles crossing the near plane
/// only drop a little geometry.
pub struct Room {
    triangles: Vec<[Vec3; 3]>,
}

impl Room {
    /// A room centred on where the clip happens, 1.5 m of floor beyond its farthest root
    /// position (at least 5 m across).
    pub fn around(clip: &crate::MotionClip) -> Self {
        let center = clip.root.iter().sum::<Vec3>() / clip.frames().max(1) as f32;
        let extent = clip
            .root
            .iter()
            .map(|r| (*r - center).length())
            .fold(0.0, f32::max);
        Room::new(
            Vec3::new(center.x, 0.0, center.z),
            (extent + 1.5).max(2.5),
            2.6,
        )
    }

    pub fn new(center: Vec3, half_size: f32, height: f32) -> Self {
        let tile = 0.5;
        let n = (2.0 * half_size / tile).ceil() as usize;
        let mut triangles = Vec::new();
        let mut quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| {
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        };
        let (x0, z0) = (center.x - half_size, center.z - half_size);
        for i in 0..n {
            for k in 0..n {
                let (x, z) = (x0 + i as f32 * tile, z0 + k as f32 * tile);
                quad(
                    Vec3::new(x, 0.0, z),
                    Vec3::new(x + tile, 0.0, z),
                    Vec3::new(x + tile, 0.0, z + tile),
                    Vec3::new(x, 0.0, z + tile),
                );
            }
        }
        let rows = (height / tile).ceil() as usize;
        for i in 0..n {
            for r in 0..rows {
                let (a, b) = (i as f32 * tile, (i + 1) as f32 * tile);
                let (y0, y1) = (r as f32 * tile, (r + 1) as f32 * tile);
                let s = 2.0 * half_size;
                for (p, q) in [
                    (Vec3::new(x0 + a, 0.0, z0), Vec3::new(x0 + b, 0.0, z0)),
                    (
                        Vec3::new(x0 + a, 0.0, z0 + s),
                        Vec3::new(x0 + b, 0.0, z0 + s),
                    ),
                    (Vec3::new(x0, 0.0, z0 + a), Vec3::new(x0, 0.0, z0 + b)),
                    (
                        Vec3::new(x0 + s, 0.0, z0 + a),
                        Vec3::new(x0 + s, 0.0, z0 + b),
                    ),
                ] {
                    let up = |v: Vec3, y: f32| Vec3::new(v.x, y, v.z);
                    quad(up(p, y0), up(q, y0), up(q, y1), up(p, y1));
                }
            }
        }
        Room { triangles }
    }
}

impl SensorConfig {
    /// The Quest-like stereo sensor: the default camera with [`StereoEffects::QUEST3`], its
    /// noise in the image instead of on the points (a few outliers stay).
    pub fn quest3() -> Self {
        Self {
            noise: 0.0,
            outlier_rate: 0.005,
            stereo: Some(StereoEffects::QUEST3),
            ..Self::default()
        }
    }

    /// A sensor by its command-line name: `default` or `quest3`, the latter with `hands` cut
    /// out of the depth within `hand_cutout` metres of the controllers when given.
    pub fn profile(name: &str, hand_cutout: Option<f32>) -> Result<Self, String> {
        let mut config = match name {
            "default" => Self::default(),
            "quest3" => Self::quest3(),
            other => return Err(format!("sensor `{other}`: expected default or quest3")),
        };
        if let Some(r) = hand_cutout {
            let stereo = config
                .stereo
                .as_mut()
                .ok_or("the hands are only cut out of the quest3 sensor's depth")?;
            stereo.hand_cutout = r.max(0.0);
        }
        Ok(config)
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_fov(self.width, self.height, self.fov_x, self.fov_y)
    }

    /// The sensor pose for a headset pose.
    pub fn sensor_pose(&self, headset: &RigidPose) -> RigidPose {
        headset.compose(&RigidPose::new(
            Vec3::ZERO,
            Quat::from_rotation_x(-self.tilt),
        ))
    }
}

/// A depth sensor: its configuration and its z-buffer, reused from frame to frame.
pub struct DepthSensor {
    pub config: SensorConfig,
    target: DepthTarget,
    body_points: BodyPoints,
    /// With stereo effects: the scene of the last `latency_frames` frames (skinned vertices
    /// and devices, oldest first), the last depth frame and the frames simulated so far.
    past: VecDeque<(Vec<Vec3>, DevicePoses)>,
    held: Option<SensorFrame>,
    frames: usize,
}

impl DepthSensor {
    pub fn new(config: SensorConfig) -> Self {
        Self {
            target: DepthTarget::new(config.intrinsics()),
            body_points: BodyPoints::new(config.filter, config.min_points),
            config,
            past: VecDeque::new(),
            held: None,
            frames: 0,
        }
    }

    /// Forget earlier frames (a new clip): the next frame is a new depth frame.
    pub fn reset(&mut self) {
        self.past.clear();
        self.held = None;
        self.frames = 0;
    }

    /// Simulate one frame. `skinned` are the body's vertices in this pose; `part` the
    /// dominant joint of each vertex; `devices` the headset and controllers of this frame.
    /// With stereo effects the frame may show an earlier moment, or repeat the last one.
    pub fn simulate(
        &mut self,
        body: &Body,
        skinned: &[Vec3],
        part: &[u8],
        room: &Room,
        devices: &DevicePoses,
        rng: &mut Rng,
    ) -> SensorFrame {
        let Some(stereo) = self.config.stereo else {
            return self.capture(body, skinned, part, room, devices, rng);
        };
        self.past.push_back((skinned.to_vec(), *devices));
        while self.past.len() > stereo.latency_frames + 1 {
            self.past.pop_front();
        }
        let new_frame = self.frames.is_multiple_of(stereo.frame_interval.max(1));
        self.frames += 1;
        if let (false, Some(held)) = (new_frame, &mut self.held) {
            held.age += 1;
            return held.clone();
        }
        let (then_skinned, then_devices) = self.past.front().cloned().expect("pushed above");
        let mut frame = self.capture(body, &then_skinned, part, room, &then_devices, rng);
        frame.age = self.past.len() - 1;
        self.held = Some(frame.clone());
        frame
    }

    /// One depth frame of the scene as it is in `skinned` and `devices`.
    fn capture(
        &mut self,
        body: &Body,
        skinned: &[Vec3],
        part: &[u8],
        room: &Room,
        devices: &DevicePoses,
        rng: &mut Rng,
    ) -> SensorFrame {
        let target = &mut self.target;
        let cfg = &self.config;
        let headset = &devices.headset;
        let sensor = cfg.sensor_pose(headset);
        // Where the sensor believes it is (calibration bias), which back-projects the image.
        let believed = match cfg.stereo {
            Some(s) => sensor.compose(&RigidPose::new(
                s.extrinsic_translation,
                Quat::from_euler(
                    xrmbt_core::glam::EulerRot::XYZ,
                    s.extrinsic_rotation.x,
                    s.extrinsic_rotation.y,
                    s.extrinsic_rotation.z,
                ),
            )),
            None => sensor,
        };
        // The frame reports the believed pose, as a headset reports its calibrated one.
        let mut frame = SensorFrame {
            sensor: Some(believed),
            ..Default::default()
        };
        match cfg.mode {
            DepthMode::Rendered => {
                target.clear();
                let view = sensor.inverse();
                for (t, tri) in body.triangles.iter().enumerate() {
                    let v = tri.map(|i| view.position + view.rotation * skinned[i as usize]);
                    target.triangle(v, cfg.near, t as u32);
                }
                let room_id = body.triangles.len() as u32;
                for tri in &room.triangles {
                    target.triangle(
                        tri.map(|p| view.position + view.rotation * p),
                        cfg.near,
                        room_id,
                    );
                }
                let k = target.intrinsics;
                let reach = cfg.filter.radius + 2.5 * cfg.outlier_noise;
                let seen = match cfg.stereo {
                    Some(s) => stereo_image(&target.depth, k.width, k.height, &s, rng),
                    None => target.depth.clone(),
                };
                frame.depth = vec![0.0; k.width * k.height];
                for v in 0..k.height {
                    for u in 0..k.width {
                        let i = v * k.width + u;
                        let d = seen[i];
                        if !(d >= cfg.near && d <= cfg.far) {
                            continue;
                        }
                        frame.depth[i] = d;
                        let p = believed.position + believed.rotation * k.unproject(u, v, d);
                        if let Some(s) = cfg.stereo.filter(|s| s.hand_cutout > 0.0) {
                            let near_hand = |c: &RigidPose| c.position.distance(p) < s.hand_cutout;
                            if near_hand(&devices.left) || near_hand(&devices.right) {
                                frame.depth[i] = 0.0;
                                continue;
                            }
                        }
                        // Points this far outside the body filter's column cannot come back
                        // into it even as 20 cm outliers (2.5 σ): skip their noise and labels.
                        let (dx, dz) = (p.x - headset.position.x, p.z - headset.position.z);
                        if dx * dx + dz * dz > reach * reach {
                            continue;
                        }
                        // A pixel moved off its surface (a flying pixel) is background.
                        let off_surface = (d - target.depth[i]).abs() > cfg.background_distance;
                        let label = if target.id[i] < room_id && !off_surface {
                            let tri = body.triangles[target.id[i] as usize];
                            let b = target.bary[i];
                            let best = if b[0] >= b[1] && b[0] >= b[2] {
                                0
                            } else if b[1] >= b[2] {
                                1
                            } else {
                                2
                            };
                            part[tri[best] as usize]
                        } else {
                            BACKGROUND
                        };
                        frame.all_points.push(p);
                        frame.all_labels.push(label);
                    }
                }
            }
            DepthMode::Surface { count } => {
                let areas: Vec<f32> = body
                    .triangles
                    .iter()
                    .map(|t| {
                        let [a, b, c] = t.map(|i| skinned[i as usize]);
                        (b - a).cross(c - a).length() * 0.5
                    })
                    .collect();
                let total: f32 = areas.iter().sum();
                let mut cumulative = Vec::with_capacity(areas.len());
                let mut acc = 0.0;
                for a in &areas {
                    acc += a;
                    cumulative.push(acc);
                }
                for _ in 0..count {
                    let x = rng.uniform() * total;
                    let t = cumulative.partition_point(|c| *c < x).min(areas.len() - 1);
                    let tri = body.triangles[t];
                    let (mut r1, mut r2) = (rng.uniform(), rng.uniform());
                    if r1 + r2 > 1.0 {
                        r1 = 1.0 - r1;
                        r2 = 1.0 - r2;
                    }
                    let [a, b, c] = tri.map(|i| skinned[i as usize]);
                    frame.all_points.push(a + (b - a) * r1 + (c - a) * r2);
                    let best = if 1.0 - r1 - r2 >= r1.max(r2) {
                        0
                    } else if r1 >= r2 {
                        1
                    } else {
                        2
                    };
                    frame.all_labels.push(part[tri[best] as usize]);
                }
            }
        }
        // Sensor noise on every point, a few gross outliers; an outlier that ends up farther
        // than `background_distance` from where it was on the body is background.
        for (p, l) in frame.all_points.iter_mut().zip(frame.all_labels.iter_mut()) {
            let sigma = if rng.uniform() < cfg.outlier_rate {
                cfg.outlier_noise
            } else {
                cfg.noise
            };
            let d = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma;
            *p += d;
            if d.length() > cfg.background_distance {
                *l = BACKGROUND;
            }
        }
        // The runtime's selection, so training sees what the SDK will feed the networks.
        let bp = &mut self.body_points;
        (bp.filter, bp.min_points) = (cfg.filter, cfg.min_points);
        if let Some(points) = bp.select(&frame.all_points, headset.position, believed.position, rng)
        {
            frame.points = points.to_vec();
            frame.labels = bp.picked().iter().map(|&i| frame.all_labels[i]).collect();
        }
        frame
    }
}

/// The depth image a stereo sensor reports for the exact one `depth` (`width` × `height`,
/// 0 = no reading): holes and flying pixels at depth edges, noise growing with depth²,
/// edge-preserving smoothing and the depth-scale bias.
fn stereo_image(
    depth: &[f32],
    width: usize,
    height: usize,
    s: &StereoEffects,
    rng: &mut Rng,
) -> Vec<f32> {
    let at = |u: usize, v: usize| depth[v * width + u];
    let mut noisy = vec![0.0; depth.len()];
    for v in 0..height {
        for u in 0..width {
            let d = at(u, v);
            if d <= 0.0 || !d.is_finite() {
                continue;
            }
            // The farthest-off 4-neighbour with a reading: the other side of an edge.
            let mut other = d;
            for (du, dv) in [(-1i32, 0i32), (1, 0), (0, -1), (0, 1)] {
                let (x, y) = (u as i32 + du, v as i32 + dv);
                if x < 0 || y < 0 || x >= width as i32 || y >= height as i32 {
                    continue;
                }
                let n = at(x as usize, y as usize);
                if n > 0.0 && n.is_finite() && (n - d).abs() > (other - d).abs() {
                    other = n;
                }
            }
            let mut reading = d;
            if (other - d).abs() > s.edge_jump {
                let x = rng.uniform();
                if x < s.hole_rate {
                    continue;
                }
                if x < s.hole_rate + (1.0 - s.hole_rate) * s.flying_rate {
                    reading = d + (other - d) * (0.2 + 0.6 * rng.uniform());
                }
            }
            noisy[v * width + u] = reading + rng.normal() * s.noise_at_1m * reading * reading;
        }
    }
    if s.smoothing_range <= 0.0 {
        return noisy.iter().map(|d| d * s.depth_scale).collect();
    }
    let mut smooth = vec![0.0; depth.len()];
    for v in 0..height {
        for u in 0..width {
            let d = noisy[v * width + u];
            if d <= 0.0 {
                continue;
            }
            let (mut sum, mut n) = (0.0, 0.0);
            for y in v.saturating_sub(1)..(v + 2).min(height) {
                for x in u.saturating_sub(1)..(u + 2).min(width) {
                    let e = noisy[y * width + x];
                    if e > 0.0 && (e - d).abs() < s.smoothing_range {
                        sum += e;
                        n += 1.0;
                    }
                }
            }
            smooth[v * width + u] = sum / n * s.depth_scale;
        }
    }
    smooth
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Noise only (no edges, smoothing or bias).
    fn noise_only() -> StereoEffects {
        StereoEffects {
            hole_rate: 0.0,
            flying_rate: 0.0,
            smoothing_range: 0.0,
            depth_scale: 1.0,
            ..StereoEffects::QUEST3
        }
    }

    fn std_dev(v: &[f32], mean: f32) -> f32 {
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / v.len() as f32).sqrt()
    }

    #[test]
    fn stereo_noise_grows_with_depth_squared() {
        let (w, h) = (64, 64);
        let mut rng = Rng::new(3);
        let near = stereo_image(&vec![1.0; w * h], w, h, &noise_only(), &mut rng);
        let far = stereo_image(&vec![2.0; w * h], w, h, &noise_only(), &mut rng);
        let (a, b) = (std_dev(&near, 1.0), std_dev(&far, 2.0));
        assert!((a - 0.01).abs() < 0.001, "σ at 1 m {a}");
        assert!((b / a - 4.0).abs() < 0.4, "σ at 2 m {b}, 1 m {a}");
        // Edge-preserving smoothing lowers the noise on a flat wall.
        let smoothed = StereoEffects {
            smoothing_range: 0.05,
            ..noise_only()
        };
        let s = stereo_image(&vec![1.0; w * h], w, h, &smoothed, &mut rng);
        assert!(std_dev(&s, 1.0) < 0.6 * a);
    }

    #[test]
    fn depth_edges_get_holes_and_flying_pixels_and_flat_parts_keep_their_readings() {
        // A step from 1 m (left half) to 3 m (right half).
        let (w, h) = (40, 40);
        let depth: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 1.0 } else { 3.0 })
            .collect();
        let effects = StereoEffects {
            noise_at_1m: 0.0,
            smoothing_range: 0.0,
            depth_scale: 1.0,
            ..StereoEffects::QUEST3
        };
        let image = stereo_image(&depth, w, h, &effects, &mut Rng::new(5));
        let edge: Vec<f32> = (0..h)
            .flat_map(|v| [image[v * w + w / 2 - 1], image[v * w + w / 2]])
            .collect();
        let holes = edge.iter().filter(|d| **d == 0.0).count();
        let flying = edge.iter().filter(|d| **d > 1.01 && **d < 2.99).count();
        let n = edge.len() as f32;
        assert!(
            (holes as f32 / n - 0.5).abs() < 0.15,
            "{holes} holes of {n}"
        );
        assert!(
            (flying as f32 / n - 0.15).abs() < 0.1,
            "{flying} flying of {n}"
        );
        // Away from the edge every reading is exact.
        for v in 0..h {
            assert_eq!(image[v * w + 3], 1.0);
            assert_eq!(image[v * w + w - 3], 3.0);
        }
    }

    #[test]
    fn sensor_profiles_by_name() {
        assert_eq!(
            SensorConfig::profile("default", None).unwrap(),
            SensorConfig::default()
        );
        let q = SensorConfig::profile("quest3", Some(0.08)).unwrap();
        assert_eq!(q.stereo.unwrap().hand_cutout, 0.08);
        assert!(SensorConfig::profile("default", Some(0.08)).is_err());
        assert!(SensorConfig::profile("kinect", None)
            .unwrap_err()
            .contains("kinect"));
    }
}

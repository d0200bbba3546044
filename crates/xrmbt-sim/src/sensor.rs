//! The egocentric depth sensor: a pinhole camera on the headset that rasterises the skinned
//! body, the floor and a simple room with a z-buffer (so self-occlusion and the field of view
//! cut the cloud as on a real headset), then back-projects, adds noise and outliers, labels
//! every point, filters the body and samples P points. The paper's plain surface sampling is
//! the [`DepthMode::Surface`] option.

use crate::body::Body;
use crate::raster::DepthTarget;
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
        }
    }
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
}

impl DepthSensor {
    pub fn new(config: SensorConfig) -> Self {
        Self {
            target: DepthTarget::new(config.intrinsics()),
            body_points: BodyPoints::new(config.filter, config.min_points),
            config,
        }
    }

    /// Simulate one frame. `skinned` are the body's vertices in this pose; `part` the
    /// dominant joint of each vertex.
    pub fn simulate(
        &mut self,
        body: &Body,
        skinned: &[Vec3],
        part: &[u8],
        room: &Room,
        headset: &RigidPose,
        rng: &mut Rng,
    ) -> SensorFrame {
        let target = &mut self.target;
        let cfg = &self.config;
        let sensor = cfg.sensor_pose(headset);
        let mut frame = SensorFrame {
            sensor: Some(sensor),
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
                frame.depth = vec![0.0; k.width * k.height];
                for v in 0..k.height {
                    for u in 0..k.width {
                        let i = v * k.width + u;
                        let d = target.depth[i];
                        if !(d >= cfg.near && d <= cfg.far) {
                            continue;
                        }
                        frame.depth[i] = d;
                        let p = sensor.position + sensor.rotation * k.unproject(u, v, d);
                        // Points this far outside the body filter's column cannot come back
                        // into it even as 20 cm outliers (2.5 σ): skip their noise and labels.
                        let (dx, dz) = (p.x - headset.position.x, p.z - headset.position.z);
                        if dx * dx + dz * dz > reach * reach {
                            continue;
                        }
                        let label = if target.id[i] < room_id {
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
        if let Some(points) = bp.select(&frame.all_points, headset.position, sensor.position, rng) {
            frame.points = points.to_vec();
            frame.labels = bp.picked().iter().map(|&i| frame.all_labels[i]).collect();
        }
        frame
    }
}

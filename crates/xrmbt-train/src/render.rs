//! Inspection pictures: a third-person view of the skinned body and skeleton with the headset
//! frustum and the sampled points coloured by label, beside the simulated headset depth image.

use crate::error::{Error, Result};
use std::path::Path;
use xrmbt_core::features::RigidPose;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::points::Intrinsics;
use xrmbt_core::skeleton::{Pose, NUM_JOINTS, PARENTS};
use xrmbt_sim::body::Body;
use xrmbt_sim::raster::DepthTarget;
use xrmbt_sim::sensor::{SensorConfig, SensorFrame, BACKGROUND};

pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<[u8; 3]>,
}

impl Image {
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: vec![fill; width * height],
        }
    }

    pub fn put(&mut self, x: i32, y: i32, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.rgb[y as usize * self.width + x as usize] = c;
        }
    }

    pub fn dot(&mut self, x: f32, y: f32, r: i32, c: [u8; 3]) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(x as i32 + dx, y as i32 + dy, c);
                }
            }
        }
    }

    pub fn line(&mut self, a: (f32, f32), b: (f32, f32), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).clamp(1, 4000);
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            self.put(x as i32, y as i32, c);
            self.put(x as i32 + 1, y as i32, c);
        }
    }

    /// `text` in an 8 × 8 pixel font scaled by `scale`, its top-left corner at (x, y) (ASCII
    /// and Latin-1; other characters draw as blanks).
    pub fn text(&mut self, x: i32, y: i32, text: &str, scale: i32, c: [u8; 3]) {
        use font8x8::legacy::{BASIC_LEGACY, LATIN_LEGACY};
        for (i, ch) in text.chars().enumerate() {
            let code = ch as usize;
            let glyph = match code {
                0..=127 => BASIC_LEGACY[code],
                0xA0..=0xFF => LATIN_LEGACY[code - 0xA0],
                _ => [0; 8],
            };
            let left = x + i as i32 * 8 * scale;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.put(left + col * scale + dx, y + row as i32 * scale + dy, c);
                            }
                        }
                    }
                }
            }
        }
    }

    /// `text` turned to read bottom to top (a y axis title), within the 8-pixel-wide column
    /// from x, starting at y.
    pub fn text_vertical(&mut self, x: i32, y: i32, text: &str, c: [u8; 3]) {
        let mut strip = Image::new(text.chars().count() * 8, 8, [255, 255, 255]);
        strip.text(0, 0, text, 1, c);
        for r in 0..strip.height {
            for col in 0..strip.width {
                let px = strip.rgb[r * strip.width + col];
                if px != [255, 255, 255] {
                    // Rotated a quarter turn counter-clockwise: reads bottom to top.
                    self.put(x + r as i32, y + (strip.width - 1 - col) as i32, px);
                }
            }
        }
    }

    /// Paste `other` with its top-left corner at (x, y).
    pub fn blit(&mut self, other: &Image, x: usize, y: usize) {
        for r in 0..other.height {
            for c in 0..other.width {
                self.put(
                    (x + c) as i32,
                    (y + r) as i32,
                    other.rgb[r * other.width + c],
                );
            }
        }
    }

    pub fn save_png(&self, path: &Path) -> Result<()> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| Error::content(path, e))?;
        let data: Vec<u8> = self.rgb.iter().flatten().copied().collect();
        w.write_image_data(&data)
            .map_err(|e| Error::content(path, e))
    }
}

/// A distinct colour per label: left side warm, right side cool, spine greys-greens,
/// background black.
pub fn label_color(label: u8) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 23] = [
        [250, 250, 250], // pelvis
        [255, 120, 0],   // l_hip
        [0, 140, 255],   // r_hip
        [120, 220, 120], // spine1
        [255, 180, 0],   // l_knee
        [0, 200, 255],   // r_knee
        [80, 190, 80],   // spine2
        [255, 230, 0],   // l_ankle
        [0, 255, 220],   // r_ankle
        [40, 150, 40],   // spine3
        [255, 255, 120], // l_foot
        [120, 255, 255], // r_foot
        [200, 120, 255], // neck
        [255, 60, 60],   // l_collar
        [60, 60, 255],   // r_collar
        [255, 0, 255],   // head
        [230, 30, 90],   // l_shoulder
        [30, 90, 230],   // r_shoulder
        [200, 0, 40],    // l_elbow
        [0, 40, 200],    // r_elbow
        [150, 0, 0],     // l_wrist
        [0, 0, 150],     // r_wrist
        [20, 20, 20],    // background
    ];
    PALETTE[(label as usize).min(22)]
}

/// A camera for the third-person view.
pub struct ViewCamera {
    pub pose: RigidPose,
    pub intrinsics: Intrinsics,
}

impl ViewCamera {
    /// Looking at `target` from `distance` in front of a subject facing `yaw` (radians about +Y), at
    /// `height` metres.
    pub fn orbit(target: Vec3, yaw: f32, distance: f32, height: f32, size: usize) -> Self {
        let eye = target
            + Quat::from_rotation_y(yaw) * Vec3::new(0.0, 0.0, -distance)
            + Vec3::Y * (height - target.y);
        let forward = (target - eye).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        let rot = Quat::from_mat3(&xrmbt_core::glam::Mat3::from_cols(right, up, -forward));
        ViewCamera {
            pose: RigidPose::new(eye, rot),
            intrinsics: Intrinsics::from_fov(size, size, 0.75, 0.75),
        }
    }

    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let v = self.pose.inverse();
        self.intrinsics
            .project(v.position + v.rotation * p)
            .map(|(x, y, _)| (x, y))
    }
}

/// The third-person panel: shaded body, skeleton, frustum, sampled points.
pub fn third_person(
    cam: &ViewCamera,
    body: &Body,
    skinned: &[Vec3],
    pose: &Pose,
    sensor: &SensorConfig,
    frame: &SensorFrame,
) -> Image {
    let k = cam.intrinsics;
    let mut target = DepthTarget::new(k);
    let view = cam.pose.inverse();
    for (t, tri) in body.triangles.iter().enumerate() {
        target.triangle(
            tri.map(|i| view.position + view.rotation * skinned[i as usize]),
            0.05,
            t as u32,
        );
    }
    let mut img = Image::new(k.width, k.height, [52, 56, 64]);
    // Floor grid.
    let c = pose.positions[0];
    for i in -6..=6 {
        let o = i as f32 * 0.5;
        for (a, b) in [
            (
                Vec3::new(c.x + o, 0.0, c.z - 3.0),
                Vec3::new(c.x + o, 0.0, c.z + 3.0),
            ),
            (
                Vec3::new(c.x - 3.0, 0.0, c.z + o),
                Vec3::new(c.x + 3.0, 0.0, c.z + o),
            ),
        ] {
            if let (Some(pa), Some(pb)) = (cam.project(a), cam.project(b)) {
                img.line(pa, pb, [80, 86, 96]);
            }
        }
    }
    let light = cam.pose.rotation * Vec3::new(-0.3, 0.6, 0.75).normalize();
    for (i, &id) in target.id.iter().enumerate() {
        if id == u32::MAX {
            continue;
        }
        let [a, b, c] = body.triangles[id as usize].map(|v| skinned[v as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        let shade = 0.25 + 0.7 * n.dot(light).abs();
        img.rgb[i] = [
            (205.0 * shade) as u8,
            (180.0 * shade) as u8,
            (160.0 * shade) as u8,
        ];
    }
    for j in 1..NUM_JOINTS {
        let p = PARENTS[j].expect("non-root");
        if let (Some(a), Some(b)) = (
            cam.project(pose.positions[p]),
            cam.project(pose.positions[j]),
        ) {
            img.line(a, b, [40, 40, 40]);
        }
    }
    for j in 0..NUM_JOINTS {
        if let Some(a) = cam.project(pose.positions[j]) {
            img.dot(a.0, a.1, 3, label_color(j as u8));
        }
    }
    if let Some(s) = frame.sensor {
        let far = 1.8;
        let (hx, hy) = (
            (sensor.fov_x / 2.0).tan() * far,
            (sensor.fov_y / 2.0).tan() * far,
        );
        let corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .map(|(x, y)| s.position + s.rotation * Vec3::new(x, y, -far));
        let apex = cam.project(s.position);
        for i in 0..4 {
            if let (Some(a), Some(b), Some(c)) = (
                apex,
                cam.project(corners[i]),
                cam.project(corners[(i + 1) % 4]),
            ) {
                img.line(a, b, [255, 255, 255]);
                img.line(b, c, [255, 255, 255]);
            }
        }
    }
    for (p, &l) in frame.points.iter().zip(&frame.labels) {
        if let Some(a) = cam.project(*p) {
            img.dot(a.0, a.1, 4, [0, 0, 0]);
            img.dot(a.0, a.1, 3, label_color(l));
        }
    }
    img
}

/// The headset depth panel (near = bright), scaled to `size`, with the sampled points.
pub fn depth_panel(sensor: &SensorConfig, frame: &SensorFrame, size: usize) -> Image {
    let k = sensor.intrinsics();
    let mut img = Image::new(size, size, [0, 0, 0]);
    for y in 0..size {
        for x in 0..size {
            let (u, v) = (x * k.width / size, y * k.height / size);
            let d = frame.depth.get(v * k.width + u).copied().unwrap_or(0.0);
            if d > 0.0 {
                let g = (255.0 * (1.0 - (d - sensor.near) / (sensor.far - sensor.near)))
                    .clamp(20.0, 255.0) as u8;
                img.rgb[y * size + x] = [g, g, g];
            }
        }
    }
    if let Some(s) = frame.sensor {
        let view = s.inverse();
        let scale = size as f32 / k.width as f32;
        for (p, &l) in frame.points.iter().zip(&frame.labels) {
            if let Some((u, v, _)) = k.project(view.position + view.rotation * *p) {
                img.dot(u * scale, v * scale, 4, [0, 0, 0]);
                img.dot(
                    u * scale,
                    v * scale,
                    3,
                    if l == BACKGROUND {
                        [255, 0, 0]
                    } else {
                        label_color(l)
                    },
                );
            }
        }
    }
    img
}

//! Depth → points: pinhole back-projection, the body filter of DESIGN.md ("simple
//! proximity and density assumptions") and depth-proportional sampling of P points.

use crate::features::RigidPose;
use crate::Rng;
use glam::{Mat4, Vec3, Vec4};
use std::collections::HashMap;

/// Points the networks consume per frame.
pub const NUM_POINTS: usize = 100;
/// Classes of a point's label: the 22 joints (its closest), then background.
pub const NUM_CLASSES: usize = crate::skeleton::NUM_JOINTS + 1;

/// Width of [`label_centroids`]' output: per joint a support gate and a gated centroid.
pub const CENTROID_DIM: usize = crate::skeleton::NUM_JOINTS * 4;

/// Where the point labels put each joint, as an input the pose network can read: for joint j
/// with support s_j = Σ_i p_ij over `probs` `[P × 23]` (softmaxed labels) and `points`
/// `[P × 3]`, writes `[s_j / (s_j + 1), Σ_i p_ij x_i / (s_j + 1)]` into `out` `[22 × 4]`:
/// the gate goes from 0 (no point) towards 1 (many), and the gated centroid fades to the
/// origin with it, so a joint the depth does not see reads as zeros, not as a wild guess.
pub fn label_centroids(probs: &[f32], points: &[f32], out: &mut [f32]) {
    let joints = crate::skeleton::NUM_JOINTS;
    out[..CENTROID_DIM].fill(0.0);
    for (row, x) in probs.chunks_exact(NUM_CLASSES).zip(points.chunks_exact(3)) {
        for (j, p) in row[..joints].iter().enumerate() {
            let o = &mut out[4 * j..4 * j + 4];
            o[0] += p;
            o[1] += p * x[0];
            o[2] += p * x[1];
            o[3] += p * x[2];
        }
    }
    for o in out[..CENTROID_DIM].chunks_exact_mut(4) {
        let inv = 1.0 / (o[0] + 1.0);
        o.iter_mut().for_each(|v| *v *= inv);
    }
}

/// Pinhole intrinsics in pixels. Camera looks down −Z with +Y up (OpenGL/WebXR view space);
/// image rows go down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub width: usize,
    pub height: usize,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// Symmetric intrinsics from horizontal and vertical fields of view (radians).
    pub fn from_fov(width: usize, height: usize, fov_x: f32, fov_y: f32) -> Self {
        Self {
            width,
            height,
            fx: width as f32 / (2.0 * (fov_x / 2.0).tan()),
            fy: height as f32 / (2.0 * (fov_y / 2.0).tan()),
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
        }
    }

    /// View-space point of pixel centre (u, v) at view depth `d` (metres along −Z).
    pub fn unproject(&self, u: usize, v: usize, d: f32) -> Vec3 {
        let x = (u as f32 + 0.5 - self.cx) / self.fx * d;
        let y = -(v as f32 + 0.5 - self.cy) / self.fy * d;
        Vec3::new(x, y, -d)
    }

    /// Pixel coordinates (continuous) and depth of a view-space point; `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let d = -p.z;
        if d <= 1e-6 {
            return None;
        }
        Some((p.x / d * self.fx + self.cx, -p.y / d * self.fy + self.cy, d))
    }
}

/// Back-project a depth image (metres along the view axis; 0, NaN or out of
/// `[near, far]` = no reading) into world points, visiting every `stride`-th pixel.
/// Points are appended to `out` (cleared first), so the caller can reuse its buffer.
pub fn backproject_depth(
    depth: &[f32],
    intrinsics: &Intrinsics,
    sensor: &RigidPose,
    near: f32,
    far: f32,
    stride: usize,
    out: &mut Vec<Vec3>,
) {
    out.clear();
    let stride = stride.max(1);
    for v in (0..intrinsics.height).step_by(stride) {
        for u in (0..intrinsics.width).step_by(stride) {
            let d = depth.get(v * intrinsics.width + u).copied().unwrap_or(0.0);
            if d.is_finite() && d >= near && d <= far {
                let p = intrinsics.unproject(u, v, d);
                out.push(sensor.position + sensor.rotation * p);
            }
        }
    }
}

/// The geometry of one WebXR depth frame: `XRDepthInformation`'s size and
/// `normDepthBufferFromNormView`, the view's projection matrix and its pose in the reference
/// space (column-major 4×4, as WebXR gives them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthView {
    pub width: usize,
    pub height: usize,
    pub norm_depth_buffer_from_norm_view: Mat4,
    pub projection: Mat4,
    pub transform: Mat4,
}

/// The OpenGL projection matrix WebXR reports for a symmetric field of view (radians;
/// column-major, looking down −Z).
pub fn gl_projection(fov_x: f32, fov_y: f32, near: f32, far: f32) -> Mat4 {
    let (a, b) = ((far + near) / (near - far), 2.0 * far * near / (near - far));
    let (sx, sy) = (1.0 / (fov_x / 2.0).tan(), 1.0 / (fov_y / 2.0).tan());
    Mat4::from_cols(
        Vec4::new(sx, 0.0, 0.0, 0.0),
        Vec4::new(0.0, sy, 0.0, 0.0),
        Vec4::new(0.0, 0.0, a, -1.0),
        Vec4::new(0.0, 0.0, b, 0.0),
    )
}

/// What the rays depend on: width, height, stride, `normDepthBufferFromNormView`, projection.
type RayKey = (usize, usize, usize, [f32; 16], [f32; 16]);

/// The view-space rays of a depth buffer's sample grid (z = −1), cached between frames:
/// they change only with the buffer size, `normDepthBufferFromNormView` or the projection.
#[derive(Clone, Debug, Default)]
pub struct DepthRays {
    key: Option<RayKey>,
    /// (buffer index, ray) per grid pixel.
    rays: Vec<(usize, Vec3)>,
}

impl DepthView {
    /// Back-project a WebXR depth buffer into reference-space points, on a pixel grid of at
    /// most `max_samples` pixels. `depth(i)` is the depth in metres of buffer index `i` (row
    /// major, row 0 at the top); readings outside `[near, far]`, 0 or NaN are skipped.
    /// Normalised view coordinates have their origin at the top left (WebXR), NDC y points up.
    pub fn backproject(
        &self,
        depth: impl Fn(usize) -> f32,
        near: f32,
        far: f32,
        max_samples: usize,
        rays: &mut DepthRays,
        out: &mut Vec<Vec3>,
    ) {
        out.clear();
        let (w, h) = (self.width, self.height);
        let stride = ((w * h) as f64 / max_samples.max(1) as f64)
            .sqrt()
            .ceil()
            .max(1.0) as usize;
        let key = (
            w,
            h,
            stride,
            self.norm_depth_buffer_from_norm_view.to_cols_array(),
            self.projection.to_cols_array(),
        );
        if rays.key != Some(key) {
            rays.rays.clear();
            let view_from_depth = self.norm_depth_buffer_from_norm_view.inverse();
            let view_from_clip = self.projection.inverse();
            for v in (0..h).step_by(stride) {
                for u in (0..w).step_by(stride) {
                    let buffer = Vec4::new(
                        (u as f32 + 0.5) / w as f32,
                        (v as f32 + 0.5) / h as f32,
                        0.0,
                        1.0,
                    );
                    let n = view_from_depth * buffer;
                    let clip = Vec4::new(2.0 * n.x - 1.0, 1.0 - 2.0 * n.y, -1.0, 1.0);
                    let q = view_from_clip * clip;
                    let ray = q.truncate() / q.w;
                    if ray.z < -1e-9 && ray.is_finite() {
                        rays.rays.push((v * w + u, ray / -ray.z));
                    }
                }
            }
            rays.key = Some(key);
        }
        for &(i, ray) in &rays.rays {
            let d = depth(i);
            if d.is_finite() && d >= near && d <= far {
                out.push(self.transform.transform_point3(ray * d));
            }
        }
    }
}

/// Keeps the points that belong to the user: near the head's vertical column, above the floor,
/// not far above the head, and in a dense neighbourhood (drops isolated noise and stray room).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyFilter {
    /// Horizontal distance from the head column, metres.
    pub radius: f32,
    /// Minimum height above the floor, metres: drops the floor, whose 2 cm sensor noise
    /// puts 0.1 % of its points above 6 cm (3σ).
    pub min_height: f32,
    /// Maximum height above the head, metres.
    pub max_above_head: f32,
    /// Cell size of the density grid, metres.
    pub density_cell: f32,
    /// Minimum number of points in the 3×3×3 cells around a point.
    pub min_neighbours: usize,
}

impl Default for BodyFilter {
    fn default() -> Self {
        Self {
            radius: 0.8,
            min_height: 0.06,
            max_above_head: 0.3,
            density_cell: 0.06,
            min_neighbours: 4,
        }
    }
}

/// A small multiplicative hasher for grid cells (the default SipHash dominates the filter's
/// time, and the keys are not attacker-controlled).
#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u32(b as u32);
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u32(i as u32);
    }
    fn write_u32(&mut self, i: u32) {
        self.0 = (self.0.rotate_left(5) ^ i as u64).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

type Cell = (i32, i32, i32);
/// Per grid cell: its point count, then the count of its 3×3×3 neighbourhood.
type CellCounts = HashMap<Cell, (usize, usize), std::hash::BuildHasherDefault<CellHasher>>;

/// Buffers of the body filter, kept between frames so filtering allocates nothing once warm.
#[derive(Clone, Debug, Default)]
pub struct FilterScratch {
    near: Vec<(usize, Cell)>,
    counts: CellCounts,
    totals: Vec<(Cell, usize)>,
}

impl BodyFilter {
    /// Indices of `points` that pass the filter, written to `keep` (cleared first).
    pub fn apply(
        &self,
        points: &[Vec3],
        head: Vec3,
        scratch: &mut FilterScratch,
        keep: &mut Vec<usize>,
    ) {
        keep.clear();
        let r2 = self.radius * self.radius;
        let FilterScratch {
            near,
            counts,
            totals,
        } = scratch;
        let inv_cell = 1.0 / self.density_cell;
        near.clear();
        near.extend(points.iter().enumerate().filter_map(|(i, &p)| {
            let dx = p.x - head.x;
            let dz = p.z - head.z;
            let inside = dx * dx + dz * dz <= r2
                && p.y >= self.min_height
                && p.y <= head.y + self.max_above_head;
            let c = (p * inv_cell).floor();
            inside.then_some((i, (c.x as i32, c.y as i32, c.z as i32)))
        }));
        counts.clear();
        for &(_, c) in near.iter() {
            counts.entry(c).or_insert((0, 0)).0 += 1;
        }
        // Neighbourhood totals once per occupied cell (points share cells, so this is far
        // fewer lookups than 27 per point).
        totals.clear();
        totals.extend(counts.keys().map(|&(x, y, z)| {
            let mut n = 0;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        n += counts.get(&(x + dx, y + dy, z + dz)).map_or(0, |c| c.0);
                    }
                }
            }
            ((x, y, z), n)
        }));
        for &(c, n) in totals.iter() {
            if let Some(v) = counts.get_mut(&c) {
                v.1 = n;
            }
        }
        keep.extend(
            near.iter()
                .filter(|(_, c)| counts.get(c).is_some_and(|v| v.1 > self.min_neighbours))
                .map(|&(i, _)| i),
        );
    }
}

/// Sample `count` indices of `points` with probability proportional to their distance from
/// the sensor (far body parts such as the feet cover fewer pixels), written to `out`
/// (cleared first). Without replacement when there are enough points (Efraimidis–Spirakis
/// keys, `keyed` is their scratch), with replacement otherwise.
pub fn sample_by_depth(
    points: &[Vec3],
    candidates: &[usize],
    sensor: Vec3,
    count: usize,
    rng: &mut Rng,
    keyed: &mut Vec<(f32, usize)>,
    out: &mut Vec<usize>,
) {
    out.clear();
    if candidates.is_empty() || count == 0 {
        return;
    }
    let weight = |i: usize| (points[i] - sensor).length().max(1e-3);
    if candidates.len() <= count {
        out.extend_from_slice(candidates);
        let total: f32 = candidates.iter().map(|&i| weight(i)).sum();
        while out.len() < count {
            let mut x = rng.uniform() * total;
            let mut pick = candidates[candidates.len() - 1];
            for &i in candidates {
                x -= weight(i);
                if x <= 0.0 {
                    pick = i;
                    break;
                }
            }
            out.push(pick);
        }
        return;
    }
    keyed.clear();
    keyed.extend(candidates.iter().map(|&i| {
        let u = rng.uniform().max(1e-12);
        (u.ln() / weight(i), i)
    }));
    keyed.select_nth_unstable_by(count - 1, |a, b| b.0.total_cmp(&a.0));
    out.extend(keyed[..count].iter().map(|&(_, i)| i));
}

/// The body points of one depth frame as the networks take them: body filter, then exactly
/// `NUM_POINTS` samples by depth — or none when fewer than `min_points` pass the filter.
/// Holds its buffers, so a warm instance allocates nothing per frame.
#[derive(Clone, Debug)]
pub struct BodyPoints {
    pub filter: BodyFilter,
    pub min_points: usize,
    scratch: FilterScratch,
    keep: Vec<usize>,
    keyed: Vec<(f32, usize)>,
    picked: Vec<usize>,
    points: Vec<Vec3>,
}

impl Default for BodyPoints {
    fn default() -> Self {
        Self::new(BodyFilter::default(), 20)
    }
}

impl BodyPoints {
    pub fn new(filter: BodyFilter, min_points: usize) -> Self {
        Self {
            filter,
            min_points,
            scratch: FilterScratch::default(),
            keep: Vec::new(),
            keyed: Vec::new(),
            picked: Vec::with_capacity(NUM_POINTS),
            points: Vec::with_capacity(NUM_POINTS),
        }
    }

    /// Select the body points of `all` (world space); `head` is the headset position, `sensor`
    /// the depth sensor's. Returns the `NUM_POINTS` points, or `None` without enough body.
    pub fn select(
        &mut self,
        all: &[Vec3],
        head: Vec3,
        sensor: Vec3,
        rng: &mut Rng,
    ) -> Option<&[Vec3]> {
        self.filter
            .apply(all, head, &mut self.scratch, &mut self.keep);
        self.points.clear();
        self.picked.clear();
        if self.keep.len() < self.min_points.max(1) {
            return None;
        }
        sample_by_depth(
            all,
            &self.keep,
            sensor,
            NUM_POINTS,
            rng,
            &mut self.keyed,
            &mut self.picked,
        );
        self.points.extend(self.picked.iter().map(|&i| all[i]));
        Some(&self.points)
    }

    /// Indices into the last `select`'s input of the points it returned.
    pub fn picked(&self) -> &[usize] {
        &self.picked
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    #[test]
    fn project_unproject_round_trip() {
        let k = Intrinsics::from_fov(320, 240, 1.6, 1.3);
        let p = k.unproject(17, 200, 1.3);
        let (u, v, d) = k.project(p).unwrap();
        assert!((u - 17.5).abs() < 1e-3 && (v - 200.5).abs() < 1e-3 && (d - 1.3).abs() < 1e-6);
        // Centre pixel looks straight ahead; lower rows look down.
        assert!(k.unproject(160, 239, 1.0).y < 0.0);
        assert!(k.project(Vec3::new(0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn backprojection_skips_invalid_readings_and_applies_the_pose() {
        let k = Intrinsics::from_fov(4, 2, 1.0, 1.0);
        let depth = [1.0, 0.0, f32::NAN, 9.0, 2.0, 2.0, -1.0, 1.5];
        let sensor = RigidPose::new(Vec3::new(0.0, 1.6, 0.0), Quat::from_rotation_x(-0.5));
        let mut out = Vec::new();
        backproject_depth(&depth, &k, &sensor, 0.1, 5.0, 1, &mut out);
        assert_eq!(out.len(), 4);
        let expect = sensor.position + sensor.rotation * k.unproject(0, 0, 1.0);
        assert!((out[0] - expect).length() < 1e-6);
        // A truncated buffer reads as missing depth, not a panic.
        backproject_depth(&depth[..3], &k, &sensor, 0.1, 5.0, 1, &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn body_filter_keeps_the_dense_body_and_drops_room_floor_and_noise() {
        let mut rng = Rng::new(4);
        let head = Vec3::new(0.0, 1.6, 0.0);
        let mut points = Vec::new();
        for _ in 0..500 {
            // A leg-like blob in front of the user.
            points.push(Vec3::new(
                0.1 + 0.05 * rng.normal(),
                0.5 + 0.2 * rng.normal(),
                -0.1,
            ));
        }
        let body = points.len();
        points.push(Vec3::new(0.5, 1.0, 0.3)); // isolated outlier near the user
        points.push(Vec3::new(2.0, 1.0, 0.0)); // room, outside the radius
        points.push(Vec3::new(0.2, 0.0, -0.2)); // floor
        let mut keep = Vec::new();
        BodyFilter::default().apply(&points, head, &mut FilterScratch::default(), &mut keep);
        assert!(keep.len() > body * 9 / 10, "kept {}", keep.len());
        assert!(keep.iter().all(|&i| i < body));
    }

    #[test]
    fn sampling_prefers_far_points_and_pads_small_sets() {
        let mut rng = Rng::new(5);
        let sensor = Vec3::ZERO;
        // 1000 near points at 0.5 m and 1000 far points at 1.5 m.
        let points: Vec<Vec3> = (0..2000)
            .map(|i| {
                if i < 1000 {
                    Vec3::new(0.0, 0.0, -0.5)
                } else {
                    Vec3::new(0.0, 0.0, -1.5)
                }
            })
            .collect();
        let all: Vec<usize> = (0..2000).collect();
        let mut far = 0;
        let (mut keyed, mut s) = (Vec::new(), Vec::new());
        for _ in 0..50 {
            sample_by_depth(
                &points, &all, sensor, NUM_POINTS, &mut rng, &mut keyed, &mut s,
            );
            assert_eq!(s.len(), NUM_POINTS);
            let mut sorted = s.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), NUM_POINTS, "without replacement");
            far += s.iter().filter(|&&i| i >= 1000).count();
        }
        let share = far as f32 / (50 * NUM_POINTS) as f32;
        assert!((share - 0.75).abs() < 0.05, "far share {share}"); // 1.5 / (0.5 + 1.5)
        sample_by_depth(
            &points,
            &[3, 1500],
            sensor,
            10,
            &mut rng,
            &mut keyed,
            &mut s,
        );
        assert_eq!(s.len(), 10);
        sample_by_depth(&points, &[], sensor, 10, &mut rng, &mut keyed, &mut s);
        assert!(s.is_empty());
    }

    /// A WebXR-style depth view (GL projection, identity buffer transform) back-projects like
    /// the pinhole model of the simulator, and `normDepthBufferFromNormView` is honoured.
    #[test]
    fn webxr_depth_view_matches_the_pinhole_model() {
        let (w, h) = (40, 30);
        let fov_y = 1.2f32;
        let aspect = w as f32 / h as f32;
        let fov_x = 2.0 * ((fov_y / 2.0).tan() * aspect).atan();
        let k = Intrinsics::from_fov(w, h, fov_x, fov_y);
        let sensor = RigidPose::new(Vec3::new(0.3, 1.6, -0.2), Quat::from_rotation_x(-0.5));
        let depth: Vec<f32> = (0..w * h).map(|i| 0.5 + (i % 7) as f32 * 0.3).collect();
        let mut expected = Vec::new();
        backproject_depth(&depth, &k, &sensor, 0.1, 4.0, 1, &mut expected);
        let view = DepthView {
            width: w,
            height: h,
            norm_depth_buffer_from_norm_view: Mat4::IDENTITY,
            projection: gl_projection(fov_x, fov_y, 0.1, 100.0),
            transform: Mat4::from_rotation_translation(sensor.rotation, sensor.position),
        };
        let mut got = Vec::new();
        view.backproject(
            |i| depth[i],
            0.1,
            4.0,
            usize::MAX,
            &mut DepthRays::default(),
            &mut got,
        );
        assert_eq!(got.len(), expected.len());
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f32::max);
        assert!(worst < 1e-4, "worst {worst}");
        // A buffer stored upside down: flipping y in the transform gives the same points.
        let flipped: Vec<f32> = (0..w * h)
            .map(|i| depth[(h - 1 - i / w) * w + i % w])
            .collect();
        let flip = Mat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0,
        ]);
        let view_flipped = DepthView {
            norm_depth_buffer_from_norm_view: flip,
            ..view
        };
        let mut again = Vec::new();
        view_flipped.backproject(
            |i| flipped[i],
            0.1,
            4.0,
            usize::MAX,
            &mut DepthRays::default(),
            &mut again,
        );
        let mut a: Vec<[i64; 3]> = again
            .iter()
            .map(|p| (*p * 1e3).round().as_i64vec3().to_array())
            .collect();
        let mut b: Vec<[i64; 3]> = got
            .iter()
            .map(|p| (*p * 1e3).round().as_i64vec3().to_array())
            .collect();
        a.sort();
        b.sort();
        assert_eq!(a, b);
        // The pixel budget bounds the work on huge frames.
        let big = DepthView {
            width: 1000,
            height: 1000,
            ..view
        };
        big.backproject(
            |_| 1.0,
            0.1,
            4.0,
            10_000,
            &mut DepthRays::default(),
            &mut got,
        );
        assert!(got.len() <= 10_000 && got.len() > 5_000, "{}", got.len());
    }

    #[test]
    fn label_centroids_gate_and_place_each_joint() {
        // Two points fully labelled joint 4 at x = 1 and x = 3, one background point.
        let mut probs = vec![0.0; 3 * NUM_CLASSES];
        probs[4] = 1.0;
        probs[NUM_CLASSES + 4] = 1.0;
        probs[2 * NUM_CLASSES + NUM_CLASSES - 1] = 1.0;
        let points = [1.0, 0.0, 0.0, 3.0, 2.0, 0.0, 9.0, 9.0, 9.0];
        let mut out = vec![f32::NAN; CENTROID_DIM];
        label_centroids(&probs, &points, &mut out);
        // Support 2: gate 2/3, centroid (2, 1, 0) × 2/3.
        let expect = [2.0 / 3.0, 4.0 / 3.0, 2.0 / 3.0, 0.0];
        for (g, e) in out[16..20].iter().zip(expect) {
            assert!((g - e).abs() < 1e-6, "{:?}", &out[16..20]);
        }
        // Every other joint, and the background point, leave zeros.
        let mut others = out
            .iter()
            .enumerate()
            .filter(|(k, _)| !(16..20).contains(k));
        assert!(others.all(|(_, v)| *v == 0.0));
    }
}

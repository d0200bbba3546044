//! A small z-buffer rasteriser: triangles in view space → per-pixel view depth and the id of
//! the surface that won. Used for the simulated depth sensor and for the inspection pictures.

use xrmbt_core::glam::Vec3;
use xrmbt_core::points::Intrinsics;

pub struct DepthTarget {
    pub intrinsics: Intrinsics,
    /// View depth in metres (along −Z); `f32::INFINITY` = nothing.
    pub depth: Vec<f32>,
    /// Surface id of each pixel (caller-defined; `u32::MAX` = nothing).
    pub id: Vec<u32>,
    /// Barycentric weights of the winning triangle's vertices at each pixel.
    pub bary: Vec<[f32; 3]>,
}

impl DepthTarget {
    pub fn new(intrinsics: Intrinsics) -> Self {
        let n = intrinsics.width * intrinsics.height;
        Self {
            intrinsics,
            depth: vec![f32::INFINITY; n],
            id: vec![u32::MAX; n],
            bary: vec![[0.0; 3]; n],
        }
    }

    pub fn clear(&mut self) {
        self.depth.fill(f32::INFINITY);
        self.id.fill(u32::MAX);
    }

    /// Rasterise one triangle given in view space (camera looks down −Z). Triangles crossing
    /// the near plane are dropped (the sensor's near range is well beyond the mesh edge cases).
    pub fn triangle(&mut self, v: [Vec3; 3], near: f32, id: u32) {
        let k = self.intrinsics;
        let mut p = [(0.0f32, 0.0f32, 0.0f32); 3];
        for i in 0..3 {
            if -v[i].z < near {
                return;
            }
            p[i] = k.project(v[i]).expect("in front of the camera");
        }
        let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
        if area.abs() < 1e-9 {
            return;
        }
        let min_x = p
            .iter()
            .map(|q| q.0)
            .fold(f32::MAX, f32::min)
            .floor()
            .max(0.0) as usize;
        let max_x = p
            .iter()
            .map(|q| q.0)
            .fold(f32::MIN, f32::max)
            .ceil()
            .min(k.width as f32) as usize;
        let min_y = p
            .iter()
            .map(|q| q.1)
            .fold(f32::MAX, f32::min)
            .floor()
            .max(0.0) as usize;
        let max_y = p
            .iter()
            .map(|q| q.1)
            .fold(f32::MIN, f32::max)
            .ceil()
            .min(k.height as f32) as usize;
        // Perspective-correct depth: interpolate 1/d in screen space.
        let inv = [1.0 / p[0].2, 1.0 / p[1].2, 1.0 / p[2].2];
        for y in min_y..max_y {
            let py = y as f32 + 0.5;
            for x in min_x..max_x {
                let px = x as f32 + 0.5;
                let w0 = ((p[1].0 - px) * (p[2].1 - py) - (p[2].0 - px) * (p[1].1 - py)) / area;
                let w1 = ((p[2].0 - px) * (p[0].1 - py) - (p[0].0 - px) * (p[2].1 - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let inv_d = w0 * inv[0] + w1 * inv[1] + w2 * inv[2];
                let d = 1.0 / inv_d;
                let i = y * k.width + x;
                if d < self.depth[i] {
                    self.depth[i] = d;
                    self.id[i] = id;
                    let b = [w0 * inv[0] * d, w1 * inv[1] * d, w2 * inv[2] * d];
                    self.bary[i] = b;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_triangle_wins_and_depth_is_exact_on_a_plane() {
        let k = Intrinsics::from_fov(64, 64, 1.2, 1.2);
        let mut t = DepthTarget::new(k);
        let quad = |z: f32| {
            [
                Vec3::new(-5.0, -5.0, z),
                Vec3::new(5.0, -5.0, z),
                Vec3::new(0.0, 5.0, z),
            ]
        };
        t.triangle(quad(-3.0), 0.1, 1);
        t.triangle(quad(-2.0), 0.1, 2);
        t.triangle(quad(-4.0), 0.1, 3);
        let c = 32 * 64 + 32;
        assert_eq!(t.id[c], 2);
        assert!((t.depth[c] - 2.0).abs() < 1e-4);
        // Behind-the-camera geometry is ignored.
        t.triangle(quad(1.0), 0.1, 4);
        assert!(t.id.iter().all(|&i| i != 4));
    }
}

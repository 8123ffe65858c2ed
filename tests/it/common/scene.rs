//! A synthetic camera scene for the tracking tests, in plain Rust: a textured box moving over a
//! textured background that itself shifts with the camera, both known to sub-pixel precision.
//!
//! Textures are smooth value noise (two octaves, 4 px and 2 px cells, smoothstep-interpolated),
//! evaluated at continuous coordinates, so any sub-pixel motion is rendered exactly.

/// Frame width, pixels.
pub const W: u32 = 320;
/// Frame height, pixels.
pub const H: u32 = 240;

fn hash(ix: i64, iy: i64, seed: u64) -> f32 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

fn value_noise(x: f32, y: f32, cell: f32, seed: u64) -> f32 {
    let (u, v) = (x / cell, y / cell);
    let (ix, iy) = (u.floor(), v.floor());
    let (fx, fy) = (u - ix, v - iy);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (ix, iy) = (ix as i64, iy as i64);
    let top = hash(ix, iy, seed) * (1.0 - sx) + hash(ix + 1, iy, seed) * sx;
    let bottom = hash(ix, iy + 1, seed) * (1.0 - sx) + hash(ix + 1, iy + 1, seed) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// Grey level 0..255 of the texture `seed` at `(x, y)`.
pub fn texture(x: f32, y: f32, seed: u64) -> f32 {
    let v = 0.65 * value_noise(x, y, 4.0, seed) + 0.35 * value_noise(x, y, 2.0, seed + 1);
    20.0 + 215.0 * v
}

/// The scene: box of `size` at `start` moving by `object_px_per_frame` in the world, camera
/// shifting everything by `camera_px_per_frame` per frame.
#[derive(Debug, Clone, Copy)]
pub struct Scene {
    /// Top-left of the box in frame 0, pixels.
    pub start: (f32, f32),
    /// Width and height of the box, pixels.
    pub size: (f32, f32),
    /// The object's own motion, pixels per frame.
    pub object_px_per_frame: (f32, f32),
    /// The image motion of the background (camera pan), pixels per frame.
    pub camera_px_per_frame: (f32, f32),
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            start: (60.0, 70.0),
            size: (80.0, 64.0),
            object_px_per_frame: (3.3, 1.1),
            camera_px_per_frame: (-1.4, 0.6),
        }
    }
}

impl Scene {
    /// The true box in frame `k`: `[x_min, y_min, x_max, y_max]`.
    pub fn truth(&self, k: u32) -> [f32; 4] {
        let k = k as f32;
        let x = self.start.0 + k * (self.object_px_per_frame.0 + self.camera_px_per_frame.0);
        let y = self.start.1 + k * (self.object_px_per_frame.1 + self.camera_px_per_frame.1);
        [x, y, x + self.size.0, y + self.size.1]
    }

    /// Frame `k` as RGB8 (R = G = B).
    pub fn rgb(&self, k: u32) -> Vec<u8> {
        let [x0, y0, x1, y1] = self.truth(k);
        let (cx, cy) = (k as f32 * self.camera_px_per_frame.0, k as f32 * self.camera_px_per_frame.1);
        let mut out = Vec::with_capacity((W * H * 3) as usize);
        for y in 0..H {
            for x in 0..W {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let v = if px >= x0 && px < x1 && py >= y0 && py < y1 {
                    texture(px - x0, py - y0, 7)
                } else {
                    texture(px - cx, py - cy, 3)
                };
                let g = v.round().clamp(0.0, 255.0) as u8;
                out.extend([g, g, g]);
            }
        }
        out
    }
}

/// Intersection over union of two `[x_min, y_min, x_max, y_max]` boxes.
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)
}

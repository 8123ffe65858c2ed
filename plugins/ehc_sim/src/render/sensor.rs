//! The image sensor: auto exposure, shot and read noise, analog gain, 8-bit quantisation.
//!
//! The renderer produces each pixel as a code at daylight exposure (what a correctly exposed
//! camera would record in full sun). With scene light `L` (relative to the overhead sun, see
//! [`crate::camera::Lighting::horizontal`]) the camera's auto exposure wants an amplification
//! `A = 1/L`: it lengthens the exposure up to `max_exposure_ratio` (more electrons, no extra
//! noise), then raises the analog gain up to `max_gain` (amplifies the noise too); beyond both,
//! the image darkens. A code `c` collects `e = c/255 · L · x · full_well` electrons (x = exposure
//! ratio); the output is `g · (e + n)/full_well · 255`, with `n` Gaussian of variance
//! `e + read_noise²` (shot noise + read noise). Low light therefore gives both a darker image
//! and a lower signal-to-noise ratio, as on a real camera.
//!
//! Noise values are drawn from a table of standard normal samples (made once from the seeded
//! stream) at an offset drawn per row and frame from the `sim.camera` stream: as random as
//! drawing per pixel for a tracker, for a fraction of the cost, and the same for a given
//! (seed, frame id) whatever order frames are rendered in.
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::camera::CameraConfig;

/// Standard normal samples in the table (a power of two).
const TABLE: usize = 1 << 16;

/// The sensor model of one camera.
#[derive(Debug, Clone)]
pub struct Sensor {
    full_well_e: f32,
    read_noise_e: f32,
    max_exposure_ratio: f32,
    max_gain: f32,
    /// Standard normal samples × 256.
    normals: Vec<i16>,
    rows: ChaCha8Rng,
    /// Add noise (on by default; off only for geometric tests that want the clean image).
    pub noise: bool,
}

/// The per-frame exposure: mean output and noise standard deviation per input code, in 1/64
/// of an output code (integer arithmetic in the per-pixel loop).
struct Exposure {
    mean: [i32; 256],
    sigma: [i32; 256],
}

impl Sensor {
    /// The sensor of `c`; `table` fills the normal table, `rows` draws the per-row offsets.
    pub fn new(c: &CameraConfig, mut table: ChaCha8Rng, rows: ChaCha8Rng) -> Self {
        let normals = (0..TABLE)
            .map(|_| (table.sample::<f32, _>(StandardNormal) * 256.0).round().clamp(-32767.0, 32767.0) as i16)
            .collect();
        Self {
            full_well_e: c.full_well_e,
            read_noise_e: c.read_noise_e,
            max_exposure_ratio: c.max_exposure_ratio,
            max_gain: c.max_gain,
            normals,
            rows,
            noise: true,
        }
    }

    /// Exposure ratio and gain the auto exposure picks for light `light` (≤ 1 = overhead sun).
    pub fn exposure(&self, light: f32) -> (f32, f32) {
        let wanted = (1.0 / light.max(1e-9)).max(1.0);
        let x = wanted.min(self.max_exposure_ratio);
        let g = (wanted / x).min(self.max_gain);
        (x, g)
    }

    fn table(&self, light: f32) -> Exposure {
        let (x, g) = self.exposure(light);
        let mut e = Exposure { mean: [0; 256], sigma: [0; 256] };
        let k = g / self.full_well_e * 255.0 * 64.0;
        for (c, (mean, sigma)) in e.mean.iter_mut().zip(e.sigma.iter_mut()).enumerate() {
            let electrons = c as f32 / 255.0 * light * x * self.full_well_e;
            *mean = (electrons * k).round() as i32;
            *sigma = if self.noise {
                ((electrons + self.read_noise_e * self.read_noise_e).sqrt() * k).round() as i32
            } else {
                0
            };
        }
        e
    }

    /// Expose `scene` (RGB codes at daylight exposure, rows of `row_bytes`) under `light` into
    /// `out`, frame `frame_id`.
    pub fn expose(&mut self, scene: &[u8], out: &mut [u8], row_bytes: usize, light: f32, frame_id: u64) {
        let ex = self.table(light);
        let rows = scene.len() / row_bytes;
        self.rows.set_word_pos(u128::from(frame_id) * rows as u128);
        let mask = TABLE - 1;
        for (src, dst) in scene.chunks_exact(row_bytes).zip(out.chunks_exact_mut(row_bytes)) {
            let offset = self.rows.next_u32() as usize & mask;
            let n = &self.normals;
            if offset + row_bytes <= TABLE {
                let n = &n[offset..offset + row_bytes];
                for ((d, &s), &z) in dst.iter_mut().zip(src).zip(n) {
                    *d = expose_one(&ex, s, z);
                }
            } else {
                for (k, (d, &s)) in dst.iter_mut().zip(src).enumerate() {
                    *d = expose_one(&ex, s, n[(offset + k) & mask]);
                }
            }
        }
    }
}

/// One output code: mean + σ·z, rounded and clipped to 8 bits.
#[inline(always)]
fn expose_one(ex: &Exposure, code: u8, z: i16) -> u8 {
    let v = ex.mean[code as usize] + ((ex.sigma[code as usize] * i32::from(z)) >> 8);
    ((v + 32) >> 6).clamp(0, 255) as u8
}

//! The image sensor: auto exposure, shot and read noise, analog gain, 8-bit quantisation.
//!
//! The renderer produces each pixel as a code at daylight exposure (what a correctly exposed
//! camera would record in full sun). With scene light `L` (relative to the overhead sun, see
//! [`crate::camera::Lighting::horizontal`]) the camera's auto exposure wants an amplification
//! `A = 1/L`: it lengthens the exposure up to `max_exposure_ratio` (more electrons, no extra
//! noise), then raises the analog gain up to `max_gain` (amplifies the noise too); beyond both,
//! the image darkens. A code `c` collects `e = c/255 · L · x · full_well` electrons (x = exposure
//! ratio); the output is `g · (e + n)/full_well · 255`, with `n` of variance `e + read_noise²`
//! (shot noise + read noise). Low light therefore gives both a darker image and a lower
//! signal-to-noise ratio, as on a real camera.
//!
//! Approximations, both tested (`noise_has_the_model_s_mean_and_variance`):
//! * The Poisson shot noise is taken as Gaussian of the same variance (`e`): at the electron
//!   counts of a visible image (tens to thousands) the two differ by little more than the
//!   Poisson skew, which the 8-bit output hides.
//! * The standard normal deviate `z` is one of [`LEVELS`] values, equally likely: the means of
//!   the standard normal over that many equally likely intervals, scaled to unit variance. So
//!   `z` has mean 0 and variance 1 exactly; its tails stop at ±2.6σ.
//!
//! Each frame the sensor tabulates, for every input code and every value of `z`, the output
//! code (mean + σ·z, rounded and clipped to 8 bits): 256 × 64 bytes, in L1. Per pixel it then
//! costs one table load per channel, the index drawn from a counter-based hash of (seed, frame
//! id, pixel): random per pixel, the same for a given (seed, frame id) whatever order frames
//! are rendered in, and no state carried between frames.
use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::camera::CameraConfig;

/// Values the standard normal deviate takes (a power of two, ≤ 64: six bits of the hash each).
pub const LEVELS: usize = 64;
const LEVEL_BITS: u32 = LEVELS.trailing_zeros();

/// The sensor model of one camera.
#[derive(Debug, Clone)]
pub struct Sensor {
    full_well_e: f32,
    read_noise_e: f32,
    max_exposure_ratio: f32,
    max_gain: f32,
    /// The discrete standard normal (see the module's notes), ascending.
    z: [f32; LEVELS],
    /// Keys the per-pixel hash (from the `sim.camera.noise` stream).
    key: u64,
    /// Output code by input code and `z` index, this frame's (`code · LEVELS + k`), and 3
    /// bytes of padding (the AVX2 loop reads 4 bytes per entry).
    lut: Box<[u8; LUT]>,
    /// Run the AVX2 loop (where the CPU has it; the same output as the scalar loop).
    pub(crate) simd: bool,
    /// Add noise (on by default; off only for geometric tests that want the clean image).
    pub noise: bool,
}

const LUT: usize = 256 * LEVELS + 3;

/// The splitmix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix whose every
/// output bit depends on every input bit.
#[inline(always)]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 32-bit integer hash with full avalanche, two multiplies ("lowbias32", the constants from
/// C. Wellons' hash prospector, 2018): the per-pixel noise draw.
#[inline(always)]
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846C_A68B);
    x ^ (x >> 16)
}

/// The means of the standard normal over `LEVELS` equally likely intervals, scaled to unit
/// variance (numerical integration of the density over ±8σ).
fn discrete_normal() -> [f32; LEVELS] {
    let (mut mass, mut moment) = ([0.0f64; LEVELS], [0.0f64; LEVELS]);
    let (n, lo, hi) = (64_000, -8.0f64, 8.0f64);
    let dz = (hi - lo) / n as f64;
    let density = |z: f64| (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut cdf = 0.0;
    for i in 0..n {
        let z = lo + (i as f64 + 0.5) * dz;
        let p = density(z) * dz;
        let bin = ((cdf + 0.5 * p) * LEVELS as f64).clamp(0.0, LEVELS as f64 - 1.0) as usize;
        mass[bin] += p;
        moment[bin] += p * z;
        cdf += p;
    }
    let mut z = [0.0f64; LEVELS];
    for k in 0..LEVELS {
        z[k] = moment[k] / mass[k];
    }
    // Symmetric by construction up to rounding; make it exact, then scale to unit variance.
    for k in 0..LEVELS / 2 {
        let m = 0.5 * (z[LEVELS - 1 - k] - z[k]);
        z[k] = -m;
        z[LEVELS - 1 - k] = m;
    }
    let var = z.iter().map(|v| v * v).sum::<f64>() / LEVELS as f64;
    z.map(|v| (v / var.sqrt()) as f32)
}

impl Sensor {
    /// The sensor of `c`; `noise` keys the per-pixel noise. (`_rows` is the stream earlier
    /// versions drew per-row offsets from; kept so that a seed's streams stay where they were.)
    pub fn new(c: &CameraConfig, mut noise: ChaCha8Rng, _rows: ChaCha8Rng) -> Self {
        Self {
            full_well_e: c.full_well_e,
            read_noise_e: c.read_noise_e,
            max_exposure_ratio: c.max_exposure_ratio,
            max_gain: c.max_gain,
            z: discrete_normal(),
            key: noise.next_u64(),
            lut: Box::new([0; LUT]),
            simd: super::simd::available(),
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

    /// The model's output mean and standard deviation, in output codes, for input `code`
    /// under `light` (before rounding and clipping).
    pub fn model(&self, code: u8, light: f32) -> (f32, f32) {
        let (x, g) = self.exposure(light);
        let k = g / self.full_well_e * 255.0;
        let electrons = f32::from(code) / 255.0 * light * x * self.full_well_e;
        let sigma =
            if self.noise { (electrons + self.read_noise_e * self.read_noise_e).sqrt() * k } else { 0.0 };
        (electrons * k, sigma)
    }

    fn tabulate(&mut self, light: f32) {
        for code in 0..256 {
            let (mean, sigma) = self.model(code as u8, light);
            let row = &mut self.lut[code * LEVELS..(code + 1) * LEVELS];
            for (o, z) in row.iter_mut().zip(self.z) {
                *o = (mean + sigma * z).round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Expose `scene` (packed RGB codes at daylight exposure, R in the lowest byte) under
    /// `light` into `out` (RGB8), frame `frame_id`.
    pub fn expose(&mut self, scene: &[u32], out: &mut [u8], light: f32, frame_id: u64) {
        assert_eq!(out.len(), scene.len() * 3, "output of the wrong size");
        self.tabulate(light);
        let lut: &[u8; LUT] = &self.lut;
        let key = mix64(self.key ^ frame_id.wrapping_mul(0x9E37_79B9_7F4A_7C15)) as u32;
        #[allow(unused_mut)]
        let mut first = 0;
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is set only where the CPU has AVX2; the table is padded.
            first = unsafe { super::simd::expose_avx2(scene, out, lut, key) };
        }
        let mask = LEVELS as u32 - 1;
        // One channel: its code's row of the table, at six bits of the pixel's hash.
        let one = |t: u32, h: u32| lut[((t & 0xFF) << LEVEL_BITS | (h & mask)) as usize];
        for (i, (&t, d)) in scene[first..].iter().zip(out[3 * first..].chunks_exact_mut(3)).enumerate() {
            let h = hash32(key.wrapping_add((first + i) as u32));
            d[0] = one(t, h);
            d[1] = one(t >> 8, h >> LEVEL_BITS);
            d[2] = one(t >> 16, h >> (2 * LEVEL_BITS));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Lighting;
    use rand::SeedableRng;

    fn sensor() -> Sensor {
        let c = CameraConfig { width_px: 64, height_px: 64, ..crate::camera::tests::config(-60.0) };
        Sensor::new(&c, ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(2))
    }

    #[test]
    fn the_discrete_normal_has_unit_variance_and_normal_quantiles() {
        let z = discrete_normal();
        let mean = z.iter().sum::<f32>() / LEVELS as f32;
        let var = z.iter().map(|v| v * v).sum::<f32>() / LEVELS as f32;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5, "mean {mean} var {var}");
        // The median pair is near 0, the quartiles near ±0.674, the extremes near ±2.5.
        assert!(z[LEVELS / 2] > 0.0 && z[LEVELS / 2] < 0.05, "{z:?}");
        assert!((z[3 * LEVELS / 4] - 0.674).abs() < 0.03, "{z:?}");
        assert!(z[LEVELS - 1] > 2.3 && z[LEVELS - 1] < 2.8, "{z:?}");
        assert!(z.windows(2).all(|w| w[0] < w[1]));
    }

    /// A flat grey scene through the sensor: the output's mean and variance are the model's
    /// (plus the 1/12 code² that rounding to 8 bits adds), by day, at dusk and at night; the
    /// hash's draws are uniform over the table; the next frame's noise is independent.
    #[test]
    fn noise_has_the_model_s_mean_and_variance() {
        let mut s = sensor();
        let n = 200_000;
        for (light, code) in [
            (Lighting::from_sun(50.0, 100.0).horizontal(), 120u8),
            (Lighting::from_sun(-2.0, 250.0).horizontal(), 90),
            (Lighting::from_sun(-5.0, 250.0).horizontal(), 200),
        ] {
            let scene = vec![u32::from(code) * 0x01_01_01; n];
            let mut out = vec![0u8; 3 * n];
            s.expose(&scene, &mut out, light, 7);
            let (want_mean, sigma) = s.model(code, light);
            let want_var = sigma * sigma + 1.0 / 12.0;
            let mean = out.iter().map(|&v| f64::from(v)).sum::<f64>() / out.len() as f64;
            let var = out.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / out.len() as f64;
            println!(
                "light {light}: mean {mean:.3} (model {want_mean:.3}), var {var:.3} (model {want_var:.3})"
            );
            assert!(want_mean > 3.0 * sigma && want_mean + 3.0 * sigma < 255.0, "test point clips");
            assert!(
                (mean - f64::from(want_mean)).abs() < 0.02 * f64::from(want_mean).max(5.0),
                "mean {mean}"
            );
            // 64 values of z, each rounded to a code: the variance is the model's within ±6% at
            // σ ≈ 2 codes (the rounding errors of 64 points are not quite uniform), less as σ
            // grows.
            assert!((var / f64::from(want_var) - 1.0).abs() < 0.08, "var {var} vs {want_var}");
            // And the table's own (64 equally likely entries) within 2%: the hash is uniform.
            let row = &s.lut[usize::from(code) * LEVELS..(usize::from(code) + 1) * LEVELS];
            let row_mean = row.iter().map(|&v| f64::from(v)).sum::<f64>() / LEVELS as f64;
            let row_var = row.iter().map(|&v| (f64::from(v) - row_mean).powi(2)).sum::<f64>() / LEVELS as f64;
            assert!(
                (mean - row_mean).abs() < 0.02 && (var / row_var - 1.0).abs() < 0.02,
                "{row_mean} {row_var}"
            );
            // Another frame: uncorrelated with this one.
            let mut next = vec![0u8; 3 * n];
            s.expose(&scene, &mut next, light, 8);
            let cov = out
                .iter()
                .zip(&next)
                .map(|(&a, &b)| (f64::from(a) - mean) * (f64::from(b) - mean))
                .sum::<f64>()
                / out.len() as f64;
            assert!(cov.abs() < 0.02 * var.max(0.1), "covariance between frames {cov} (var {var})");
        }
        // Without noise: the mean only.
        s.noise = false;
        let mut out = vec![0u8; 30];
        s.expose(&[0x00_50_50_50; 10], &mut out, 1.0, 0);
        let want = s.model(0x50, 1.0).0.round() as u8;
        assert!(out.iter().all(|&v| v == want), "{out:?}");
    }
}

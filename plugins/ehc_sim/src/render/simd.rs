//! AVX2 twins of the renderer's per-pixel loops (the ground span and the sensor) and of the ground
//! pass's per-row modulation gains, chosen at run time where the CPU has AVX2 ([`available`]); everywhere else the scalar loops run. Each
//! twin computes exactly what its scalar loop does, in the same integer arithmetic, so a frame
//! is the same bit for bit on any machine (`simd_and_scalar_agree` checks it).
//!
//! Why intrinsics and not auto-vectorisation: both loops look up tables at computed indices
//! (texels, the sensor's output table). LLVM vectorises such loops only with gathers, and emits
//! gathers for a generic x86-64 target with AVX2 enabled only where its cost model calls them
//! fast (tuned CPUs or AVX-512), so the plain loops stay scalar.

/// Whether this CPU runs the AVX2 loops.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{expose_avx2, fill_span_avx2, macro_gains_avx2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::super::ground::Level;
    use super::super::sensor::LEVELS;

    /// [`super::super::ground_pass`]'s `fill_span` over 16 pixels: 16.16 texture coordinates `(start, step)`
    /// and the modulation gain's (1.0 = 65536).
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`super::available`]).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub unsafe fn fill_span_avx2(
        out: &mut [u32; 16],
        tex: &Level,
        u: (u32, u32),
        v: (u32, u32),
        g: (i32, i32),
    ) {
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let ramp = |start: u32, step: u32| {
            _mm256_add_epi32(
                _mm256_set1_epi32(start as i32),
                _mm256_mullo_epi32(lanes, _mm256_set1_epi32(step as i32)),
            )
        };
        let (mut uu, mut vv, mut gg) = (ramp(u.0, u.1), ramp(v.0, v.1), ramp(g.0 as u32, g.1 as u32));
        let (du8, dv8, dg8) = (
            _mm256_set1_epi32(u.1.wrapping_mul(8) as i32),
            _mm256_set1_epi32(v.1.wrapping_mul(8) as i32),
            _mm256_set1_epi32(g.1.wrapping_mul(8)),
        );
        let mask = _mm256_set1_epi32(tex.mask as i32);
        let one = _mm256_set1_epi32(1);
        let max_gain = _mm256_set1_epi32(256);
        let rb_mask = _mm256_set1_epi32(0x00FF_00FF);
        let g_mask = _mm256_set1_epi32(0xFF00_FF00u32 as i32);
        // Byte 1 of each lane (a 16.16 coordinate's fraction, 8 bits) into bytes 0 and 2; and
        // a texel's bytes 1 and 3 (green and 0) into bytes 0 and 2.
        let frac_bytes = _mm256_setr_epi8(
            1, -1, 1, -1, 5, -1, 5, -1, 9, -1, 9, -1, 13, -1, 13, -1, 1, -1, 1, -1, 5, -1, 5, -1, 9, -1, 9,
            -1, 13, -1, 13, -1,
        );
        let odd_bytes = _mm256_setr_epi8(
            1, -1, 3, -1, 5, -1, 7, -1, 9, -1, 11, -1, 13, -1, 15, -1, 1, -1, 3, -1, 5, -1, 7, -1, 9, -1, 11,
            -1, 13, -1, 15, -1,
        );
        let odd = _mm256_set1_epi32(0xAAAA_AAAAu32 as i32);
        let spread_mask = _mm256_set1_epi32(tex.spread[tex.mask as usize] as i32);
        let texels = tex.tex.as_ptr() as *const i32;
        for half in 0..2 {
            let x0 = _mm256_and_si256(_mm256_srli_epi32::<16>(uu), mask);
            let y0 = _mm256_and_si256(_mm256_srli_epi32::<16>(vv), mask);
            // The bilinear weights as `bilinear_weights`, each in both 16-bit halves of its lane
            // (for red and blue, or green and 0, in one multiply). Products below 2¹⁶: 16-bit
            // multiplies are exact.
            let (wu, wv) = (_mm256_shuffle_epi8(uu, frac_bytes), _mm256_shuffle_epi8(vv, frac_bytes));
            let gain = _mm256_min_epu32(
                _mm256_srli_epi32::<8>(_mm256_max_epi32(gg, _mm256_setzero_si256())),
                max_gain,
            );
            let gain = _mm256_or_si256(gain, _mm256_slli_epi32::<16>(gain));
            let bottom = _mm256_srli_epi16::<8>(_mm256_mullo_epi16(wv, gain));
            let top = _mm256_sub_epi16(gain, bottom);
            let w10 = _mm256_srli_epi16::<8>(_mm256_mullo_epi16(wu, top));
            let w11 = _mm256_srli_epi16::<8>(_mm256_mullo_epi16(wu, bottom));
            let w00 = _mm256_sub_epi16(top, w10);
            let w01 = _mm256_sub_epi16(bottom, w11);
            // Texel indices: the coordinates' bits spread (Morton order, as `Level::sample`'s
            // table); the next texel's: add one to the even bits only (the odd ones set so that
            // carries pass them), wrapping at the level's side.
            let (sx0, sy0) = (spread_bits(x0), spread_bits(y0));
            let next =
                |s: __m256i| _mm256_and_si256(_mm256_add_epi32(_mm256_or_si256(s, odd), one), spread_mask);
            let (sx1, sy1) = (next(sx0), next(sy0));
            let (sy0, sy1) = (_mm256_slli_epi32::<1>(sy0), _mm256_slli_epi32::<1>(sy1));
            // SAFETY: as the scalar sampler: coordinates masked to the level's side, so the
            // texel indices are below its side² texels.
            let at = |i: __m256i| unsafe { _mm256_i32gather_epi32::<4>(texels, i) };
            let t = [
                at(_mm256_or_si256(sx0, sy0)),
                at(_mm256_or_si256(sx1, sy0)),
                at(_mm256_or_si256(sx0, sy1)),
                at(_mm256_or_si256(sx1, sy1)),
            ];
            let (mut rb, mut gr) = (_mm256_setzero_si256(), _mm256_setzero_si256());
            for (t, w) in t.into_iter().zip([w00, w10, w01, w11]) {
                rb = _mm256_add_epi32(rb, _mm256_mullo_epi16(_mm256_and_si256(t, rb_mask), w));
                gr = _mm256_add_epi32(gr, _mm256_mullo_epi16(_mm256_shuffle_epi8(t, odd_bytes), w));
            }
            let px = _mm256_or_si256(
                _mm256_and_si256(_mm256_srli_epi32::<8>(rb), rb_mask),
                _mm256_and_si256(gr, g_mask),
            );
            // SAFETY: `out` has 16 elements; this half writes 8 of them.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(8 * half) as *mut __m256i, px) };
            uu = _mm256_add_epi32(uu, du8);
            vv = _mm256_add_epi32(vv, dv8);
            gg = _mm256_add_epi32(gg, dg8);
        }
    }

    /// [`super::super::sensor::Sensor::expose`]'s loop over pixels `first..` of `scene`, 8 at a
    /// time while 32 output bytes remain; returns the first pixel it left to the scalar loop.
    /// `lut` is the output table (`code · LEVELS + k`) with 3 bytes of padding; `key` the
    /// frame's hash key.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`super::available`]); `lut.len() ≥ 256 · LEVELS + 3`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn expose_avx2(scene: &[u32], out: &mut [u8], lut: &[u8], key: u32) -> usize {
        assert!(lut.len() >= 256 * LEVELS + 3 && out.len() == 3 * scene.len() && LEVELS == 64);
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let code_mask = _mm256_set1_epi32(0x3FC0);
        let k_mask = _mm256_set1_epi32(0x3F);
        // Each 128-bit half's four pixels to 12 bytes (R, G, B each), then 4 zeros: the low
        // bytes of the red, green and blue lanes to their places.
        let to_r = _mm256_setr_epi8(
            0, -1, -1, 4, -1, -1, 8, -1, -1, 12, -1, -1, -1, -1, -1, -1, 0, -1, -1, 4, -1, -1, 8, -1, -1, 12,
            -1, -1, -1, -1, -1, -1,
        );
        let to_g = _mm256_setr_epi8(
            -1, 0, -1, -1, 4, -1, -1, 8, -1, -1, 12, -1, -1, -1, -1, -1, -1, 0, -1, -1, 4, -1, -1, 8, -1, -1,
            12, -1, -1, -1, -1, -1,
        );
        let to_b = _mm256_setr_epi8(
            -1, -1, 0, -1, -1, 4, -1, -1, 8, -1, -1, 12, -1, -1, -1, -1, -1, -1, 0, -1, -1, 4, -1, -1, 8, -1,
            -1, 12, -1, -1, -1, -1,
        );
        let table = lut.as_ptr() as *const i32;
        let mut i = 0usize;
        while 3 * i + 32 <= out.len() {
            // SAFETY: 8 pixels from i are in `scene` (3·(i + 8) ≤ 3·i + 32 ≤ out.len()).
            let t = unsafe { _mm256_loadu_si256(scene.as_ptr().add(i) as *const __m256i) };
            let h = hash32(_mm256_add_epi32(_mm256_set1_epi32(key.wrapping_add(i as u32) as i32), lanes));
            // Each channel's code times 64 plus six bits of the hash.
            let index = |code: __m256i, h: __m256i| {
                _mm256_or_si256(_mm256_and_si256(code, code_mask), _mm256_and_si256(h, k_mask))
            };
            let ir = index(_mm256_slli_epi32::<6>(t), h);
            let ig = index(_mm256_srli_epi32::<2>(t), _mm256_srli_epi32::<6>(h));
            let ib = index(_mm256_srli_epi32::<10>(t), _mm256_srli_epi32::<12>(h));
            // SAFETY: indices ≤ 255·64 + 63, and 4 bytes from there are in `lut` (padding).
            let (r, g, b) = unsafe {
                (
                    _mm256_i32gather_epi32::<1>(table, ir),
                    _mm256_i32gather_epi32::<1>(table, ig),
                    _mm256_i32gather_epi32::<1>(table, ib),
                )
            };
            // Each lane's low byte (its table entry) to its pixel's channel byte.
            let bytes = _mm256_or_si256(
                _mm256_shuffle_epi8(r, to_r),
                _mm256_or_si256(_mm256_shuffle_epi8(g, to_g), _mm256_shuffle_epi8(b, to_b)),
            );
            // SAFETY: 32 bytes from 3·i are in `out`; the second store's last 4 bytes (zeros) are
            // the next pixels', written again by the next round or the scalar loop.
            unsafe {
                let dst = out.as_mut_ptr().add(3 * i);
                _mm_storeu_si128(dst as *mut __m128i, _mm256_castsi256_si128(bytes));
                _mm_storeu_si128(dst.add(12) as *mut __m128i, _mm256_extracti128_si256::<1>(bytes));
            }
            i += 8;
        }
        i
    }

    /// [`super::super::ground::GroundTexture::macro_gains`]'s loop, 8 points at a time while 8
    /// remain: the bilinear modulation of `table` (`side²`, `side` a power of two) at
    /// `(xs, ys) · inv` cells, times 65536, into `out`; returns the first point it left.
    ///
    /// # Safety
    /// The CPU must have AVX2; `table.len() == side²`, `side` a power of two.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub unsafe fn macro_gains_avx2(
        table: &[f32],
        side: u32,
        inv: f32,
        xs: &[f32],
        ys: &[f32],
        out: &mut [i32],
    ) -> usize {
        debug_assert!(side.is_power_of_two() && table.len() == (side * side) as usize);
        let n = out.len().min(xs.len()).min(ys.len());
        let (m, one) = (_mm256_set1_epi32(side as i32 - 1), _mm256_set1_epi32(1));
        let shift = _mm_cvtsi32_si128(side.trailing_zeros() as i32);
        let (inv, scale) = (_mm256_set1_ps(inv), _mm256_set1_ps(65536.0));
        let mut k = 0;
        while k + 8 <= n {
            // SAFETY: 8 elements from k are in xs, ys and out (k + 8 ≤ n).
            let (u, v) = unsafe {
                (
                    _mm256_mul_ps(_mm256_loadu_ps(xs.as_ptr().add(k)), inv),
                    _mm256_mul_ps(_mm256_loadu_ps(ys.as_ptr().add(k)), inv),
                )
            };
            let (fu, fv) = (_mm256_floor_ps(u), _mm256_floor_ps(v));
            let (wu, wv) = (_mm256_sub_ps(u, fu), _mm256_sub_ps(v, fv));
            let x0 = _mm256_and_si256(_mm256_cvttps_epi32(fu), m);
            let y0 = _mm256_and_si256(_mm256_cvttps_epi32(fv), m);
            let (x1, y1) = (
                _mm256_and_si256(_mm256_add_epi32(x0, one), m),
                _mm256_and_si256(_mm256_add_epi32(y0, one), m),
            );
            // SAFETY: x, y masked below `side`: the index is below side² = table.len().
            let at = |x: __m256i, y: __m256i| unsafe {
                _mm256_i32gather_ps::<4>(table.as_ptr(), _mm256_add_epi32(_mm256_sll_epi32(y, shift), x))
            };
            let (g00, g10, g01, g11) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
            let top = _mm256_add_ps(g00, _mm256_mul_ps(_mm256_sub_ps(g10, g00), wu));
            let bottom = _mm256_add_ps(g01, _mm256_mul_ps(_mm256_sub_ps(g11, g01), wu));
            let gain = _mm256_add_ps(top, _mm256_mul_ps(_mm256_sub_ps(bottom, top), wv));
            // SAFETY: as the loads.
            unsafe {
                _mm256_storeu_si256(
                    out.as_mut_ptr().add(k) as *mut __m256i,
                    _mm256_cvttps_epi32(_mm256_mul_ps(gain, scale)),
                )
            };
            k += 8;
        }
        k
    }

    /// [`super::super::ground`]'s `spread_bits` on 8 lanes: the bits of `x` (< 2¹⁶) on the even
    /// bit positions.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn spread_bits(x: __m256i) -> __m256i {
        // Nibbles to bytes, then each byte's nibble spread by a table (a byte shuffle).
        let nibble = _mm256_setr_epi8(
            0x00, 0x01, 0x04, 0x05, 0x10, 0x11, 0x14, 0x15, 0x40, 0x41, 0x44, 0x45, 0x50, 0x51, 0x54, 0x55,
            0x00, 0x01, 0x04, 0x05, 0x10, 0x11, 0x14, 0x15, 0x40, 0x41, 0x44, 0x45, 0x50, 0x51, 0x54, 0x55,
        );
        let v =
            _mm256_and_si256(_mm256_or_si256(x, _mm256_slli_epi32::<8>(x)), _mm256_set1_epi32(0x00FF_00FF));
        let v =
            _mm256_and_si256(_mm256_or_si256(v, _mm256_slli_epi32::<4>(v)), _mm256_set1_epi32(0x0F0F_0F0F));
        _mm256_shuffle_epi8(nibble, v)
    }

    /// [`super::super::sensor::hash32`] on 8 lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn hash32(mut x: __m256i) -> __m256i {
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<16>(x));
        x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x7FEB_352D));
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<15>(x));
        x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x846C_A68Bu32 as i32));
        _mm256_xor_si256(x, _mm256_srli_epi32::<16>(x))
    }
}

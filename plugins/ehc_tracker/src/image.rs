//! The borrowed 8-bit image the tracker takes, and its conversion to an OpenCV grey `Mat`.
use opencv::boxed_ref::BoxedRef;
use opencv::core::{_InputArray, Mat, ToInputArray, Vec3b};
use opencv::imgproc;

/// A borrowed 8-bit image, row-major and tightly packed (no row padding).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GreyOrRgbImage<'a> {
    /// One byte per pixel: `data.len() == width * height`.
    Grey {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixels.
        data: &'a [u8],
    },
    /// Three bytes per pixel, R, G, B (as [`CameraFrame`](ehc_core::messages::CameraFrame)):
    /// `data.len() == width * height * 3`.
    Rgb {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixels.
        data: &'a [u8],
    },
}

/// Why an image cannot be tracked on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The buffer does not hold `width * height * channels` bytes.
    #[error("{width}x{height} image with {channels} channel(s) needs {expected} bytes, got {actual}")]
    WrongLength {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per pixel.
        channels: u32,
        /// Bytes needed.
        expected: u64,
        /// Bytes given.
        actual: usize,
    },
    /// Smaller than the Lucas-Kanade window (this includes empty images).
    #[error("{width}x{height} image is smaller than the {min_side}-pixel Lucas-Kanade window")]
    TooSmall {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Smallest side accepted, pixels.
        min_side: u32,
    },
}

impl<'a> GreyOrRgbImage<'a> {
    /// Width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        match *self {
            Self::Grey { width, height, .. } | Self::Rgb { width, height, .. } => (width, height),
        }
    }

    fn channels(&self) -> u32 {
        match self {
            Self::Grey { .. } => 1,
            Self::Rgb { .. } => 3,
        }
    }

    fn data(&self) -> &'a [u8] {
        match *self {
            Self::Grey { data, .. } | Self::Rgb { data, .. } => data,
        }
    }

    /// Check the buffer length and that both sides are at least `min_side` pixels.
    pub fn check(&self, min_side: u32) -> Result<(), ImageError> {
        let (width, height) = self.size();
        let channels = self.channels();
        let expected = u64::from(width) * u64::from(height) * u64::from(channels);
        let actual = self.data().len();
        if expected != actual as u64 {
            return Err(ImageError::WrongLength { width, height, channels, expected, actual });
        }
        // i32::MAX guards the casts to OpenCV's `int` sizes.
        let too_big = width > i32::MAX as u32 || height > i32::MAX as u32;
        if width < min_side || height < min_side || too_big {
            return Err(ImageError::TooSmall { width, height, min_side });
        }
        Ok(())
    }

    /// A grey `Mat` of this image: the image's own bytes when it is grey (no copy), otherwise
    /// `scratch`, reused across calls (no allocation while the size is unchanged).
    ///
    /// The image must have passed [`check`](Self::check).
    pub(crate) fn grey<'m>(&'m self, scratch: &'m mut Mat) -> opencv::Result<GreyMat<'m>> {
        let (width, height) = self.size();
        let (cols, rows) = (width as i32, height as i32);
        match *self {
            Self::Grey { data, .. } => Ok(GreyMat::Borrowed(Mat::new_rows_cols_with_data(rows, cols, data)?)),
            Self::Rgb { data, .. } => {
                let rgb = Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, data)?;
                imgproc::cvt_color(&rgb, scratch, imgproc::COLOR_RGB2GRAY, 0)?;
                Ok(GreyMat::Converted(scratch))
            }
        }
    }
}

/// OpenCV's fixed-point RGB → grey weights for 8-bit images (the ITU-R BT.601 luma weights
/// 0.299, 0.587, 0.114 times 2¹⁵, rounded so that they sum to 2¹⁵) and their shift.
const GREY_WEIGHTS: [u32; 3] = [9798, 19235, 3735];
const GREY_SHIFT: u32 = 15;

/// Convert one row of packed RGB8 pixels to grey, `out[i] = (R·9798 + G·19235 + B·3735 + 2¹⁴) >> 15`:
/// bit-identical to OpenCV's `cvtColor(COLOR_RGB2GRAY)` on 8-bit images (a test checks), without
/// its intermediate `Mat`. Converts `min(out.len(), rgb.len() / 3)` pixels. On x86-64 with SSSE3
/// (detected at run time) 16 pixels at a time; elsewhere a scalar loop (which the compiler
/// vectorises on AArch64).
pub fn rgb_row_to_grey(rgb: &[u8], out: &mut [u8]) {
    let n = out.len().min(rgb.len() / 3);
    let (out, rgb) = (&mut out[..n], &rgb[..3 * n]);
    #[cfg(target_arch = "x86_64")]
    {
        let mut done = 0;
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            done = unsafe { x86::rgb_row_to_grey_avx2(rgb, out) };
        }
        if std::arch::is_x86_feature_detected!("ssse3") {
            // SAFETY: the CPU has SSSE3 (checked just above).
            done += unsafe { x86::rgb_row_to_grey_ssse3(&rgb[3 * done..], &mut out[done..]) };
        }
        rgb_row_to_grey_scalar(&rgb[3 * done..], &mut out[done..]);
        return;
    }
    #[allow(unreachable_code)]
    rgb_row_to_grey_scalar(rgb, out);
}

fn rgb_row_to_grey_scalar(rgb: &[u8], out: &mut [u8]) {
    let [wr, wg, wb] = GREY_WEIGHTS;
    for (o, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
        let v = u32::from(p[0]) * wr + u32::from(p[1]) * wg + u32::from(p[2]) * wb + (1 << (GREY_SHIFT - 1));
        *o = (v >> GREY_SHIFT) as u8;
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{GREY_SHIFT, GREY_WEIGHTS};

    const PREFETCH_BYTES: usize = 4096;

    /// Convert the first `16·k` pixels of `rgb` (packed RGB8) into `out`, 16 at a time, and return
    /// how many were converted; the rest is left to the scalar loop. Each 16-byte load covers 4
    /// pixels (and 4 bytes of the next one): a byte shuffle spreads their R, G into 16-bit pairs
    /// and B into 32-bit lanes, `pmaddwd` weighs them, and the sums are rounded, shifted and
    /// packed back to bytes: the same integer arithmetic as the scalar loop.
    #[target_feature(enable = "ssse3")]
    pub(super) fn rgb_row_to_grey_ssse3(rgb: &[u8], out: &mut [u8]) -> usize {
        let [wr, wg, wb] = GREY_WEIGHTS.map(|w| w as i16);
        let rg_weights = _mm_set_epi16(wg, wr, wg, wr, wg, wr, wg, wr);
        let b_weights = _mm_set_epi16(0, wb, 0, wb, 0, wb, 0, wb);
        let round = _mm_set1_epi32(1 << (GREY_SHIFT - 1));
        // Byte indices into the 4 pixels (-1 writes a zero).
        let rg = _mm_setr_epi8(0, -1, 1, -1, 3, -1, 4, -1, 6, -1, 7, -1, 9, -1, 10, -1);
        let b = _mm_setr_epi8(2, -1, -1, -1, 5, -1, -1, -1, 8, -1, -1, -1, 11, -1, -1, -1);
        let n = out.len().min(rgb.len() / 3);
        let mut done = 0;
        // The last load of a block reads 4 bytes past it: keep them inside `rgb`.
        while done + 16 <= n && 3 * done + 52 <= rgb.len() {
            let p = rgb[3 * done..].as_ptr();
            // SAFETY (the loads): bytes 3·(done + 4k) .. +16 ≤ 3·done + 52 ≤ rgb.len(), k < 4.
            let grey4 = |k: usize| unsafe { _mm_loadu_si128(p.add(12 * k).cast()) };
            let (v0, v1, v2, v3) = (grey4(0), grey4(1), grey4(2), grey4(3));
            let lo = _mm_packs_epi32(
                weigh(v0, rg, b, rg_weights, b_weights, round),
                weigh(v1, rg, b, rg_weights, b_weights, round),
            );
            let hi = _mm_packs_epi32(
                weigh(v2, rg, b, rg_weights, b_weights, round),
                weigh(v3, rg, b, rg_weights, b_weights, round),
            );
            // SAFETY: out[done .. done + 16] exists (done + 16 ≤ n ≤ out.len()).
            unsafe { _mm_storeu_si128(out.as_mut_ptr().add(done).cast(), _mm_packus_epi16(lo, hi)) };
            done += 16;
        }
        done
    }

    /// [`rgb_row_to_grey_ssse3`] with 256-bit registers, 32 pixels at a time: each register holds
    /// two 4-pixel loads (one per 128-bit lane, which the shuffles and packs work within), so the
    /// packed bytes come out in 4-byte groups that one lane-crossing permute puts in order.
    #[target_feature(enable = "avx2")]
    pub(super) fn rgb_row_to_grey_avx2(rgb: &[u8], out: &mut [u8]) -> usize {
        let [wr, wg, wb] = GREY_WEIGHTS.map(|w| w as i16);
        let rg_weights = _mm256_set_epi16(wg, wr, wg, wr, wg, wr, wg, wr, wg, wr, wg, wr, wg, wr, wg, wr);
        let b_weights = _mm256_set_epi16(0, wb, 0, wb, 0, wb, 0, wb, 0, wb, 0, wb, 0, wb, 0, wb);
        let round = _mm256_set1_epi32(1 << (GREY_SHIFT - 1));
        let rg = _mm256_setr_epi8(
            0, -1, 1, -1, 3, -1, 4, -1, 6, -1, 7, -1, 9, -1, 10, -1, //
            0, -1, 1, -1, 3, -1, 4, -1, 6, -1, 7, -1, 9, -1, 10, -1,
        );
        let b = _mm256_setr_epi8(
            2, -1, -1, -1, 5, -1, -1, -1, 8, -1, -1, -1, 11, -1, -1, -1, //
            2, -1, -1, -1, 5, -1, -1, -1, 8, -1, -1, -1, 11, -1, -1, -1,
        );
        // Lane 0 holds 4-pixel groups 0, 2, 4, 6 after the packs, lane 1 groups 1, 3, 5, 7.
        let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
        let n = out.len().min(rgb.len() / 3);
        let mut done = 0;
        // The last load of a block reads 4 bytes past it: keep them inside `rgb`.
        while done + 32 <= n && 3 * done + 100 <= rgb.len() {
            let p = rgb[3 * done..].as_ptr();
            // SAFETY: the loads read bytes 3·done + 12·k .. +16 for k < 8, all < 3·done + 100.
            let load =
                |k: usize| unsafe { _mm256_loadu2_m128i(p.add(12 * (k + 1)).cast(), p.add(12 * k).cast()) };
            // A frame fresh from the camera is not in cache: fetch ahead of the loads.
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(PREFETCH_BYTES).cast());
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(PREFETCH_BYTES + 64).cast());
            let (v0, v1, v2, v3) = (load(0), load(2), load(4), load(6));
            let w = |v| weigh256(v, rg, b, rg_weights, b_weights, round);
            let lo = _mm256_packs_epi32(w(v0), w(v1));
            let hi = _mm256_packs_epi32(w(v2), w(v3));
            let bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(lo, hi), order);
            // SAFETY: out[done .. done + 32] exists (done + 32 ≤ n ≤ out.len()).
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(done).cast(), bytes) };
            done += 32;
        }
        done
    }

    /// [`weigh`] on both 128-bit lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn weigh256(v: __m256i, rg: __m256i, b: __m256i, rg_w: __m256i, b_w: __m256i, round: __m256i) -> __m256i {
        let sum = _mm256_add_epi32(
            _mm256_madd_epi16(_mm256_shuffle_epi8(v, rg), rg_w),
            _mm256_madd_epi16(_mm256_shuffle_epi8(v, b), b_w),
        );
        _mm256_srli_epi32::<{ GREY_SHIFT as i32 }>(_mm256_add_epi32(sum, round))
    }

    /// The grey values of the 4 pixels at the start of `v` (see above), as 32-bit lanes.
    #[inline]
    #[target_feature(enable = "ssse3")]
    fn weigh(v: __m128i, rg: __m128i, b: __m128i, rg_w: __m128i, b_w: __m128i, round: __m128i) -> __m128i {
        let sum = _mm_add_epi32(
            _mm_madd_epi16(_mm_shuffle_epi8(v, rg), rg_w),
            _mm_madd_epi16(_mm_shuffle_epi8(v, b), b_w),
        );
        _mm_srli_epi32::<{ GREY_SHIFT as i32 }>(_mm_add_epi32(sum, round))
    }
}

/// A grey 8-bit `Mat`, borrowed from the caller's bytes or converted into the tracker's buffer.
pub(crate) enum GreyMat<'a> {
    /// Over the caller's grey bytes.
    Borrowed(BoxedRef<'a, Mat>),
    /// The tracker's conversion buffer.
    Converted(&'a Mat),
}

impl ToInputArray for GreyMat<'_> {
    fn input_array(&self) -> opencv::Result<BoxedRef<'_, _InputArray>> {
        match self {
            Self::Borrowed(m) => m.input_array(),
            Self::Converted(m) => m.input_array(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn wrong_lengths_and_tiny_images_are_rejected() {
        let data = [0u8; 12];
        let rgb = GreyOrRgbImage::Rgb { width: 2, height: 2, data: &data };
        assert_eq!(rgb.check(1), Ok(()));
        let grey = GreyOrRgbImage::Grey { width: 2, height: 2, data: &data };
        assert!(matches!(grey.check(1), Err(ImageError::WrongLength { expected: 4, .. })));
        let empty = GreyOrRgbImage::Grey { width: 0, height: 0, data: &[] };
        assert!(matches!(empty.check(1), Err(ImageError::TooSmall { .. })));
        let one = GreyOrRgbImage::Grey { width: 1, height: 1, data: &data[..1] };
        assert!(matches!(one.check(21), Err(ImageError::TooSmall { .. })));
    }

    #[test]
    fn rgb_converts_to_grey_with_the_rgb_weights() {
        // Pure red, green and blue pixels: 0.299 R, 0.587 G, 0.114 B.
        let data = [255, 0, 0, 0, 255, 0, 0, 0, 255];
        let rgb = GreyOrRgbImage::Rgb { width: 3, height: 1, data: &data };
        let mut scratch = Mat::default();
        rgb.grey(&mut scratch).unwrap();
        assert_eq!(scratch.data_bytes().unwrap(), [76, 150, 29]);
    }

    #[test]
    fn the_row_conversion_is_opencvs_bit_for_bit() {
        // Every width around the 16- and 32-pixel blocks and their 4-byte overreads, on
        // pseudo-random bytes (and their extremes).
        let mut state = 0x9e37_79b9_u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 24) as u8
        };
        for width in (1..=70).chain([127, 128, 129, 1280]) {
            let mut rgb: Vec<u8> = (0..3 * width).map(|_| next()).collect();
            rgb[..3].fill(255);
            let image = GreyOrRgbImage::Rgb { width: width as u32, height: 1, data: &rgb };
            let mut opencv = Mat::default();
            image.grey(&mut opencv).unwrap();
            let mut ours = vec![0u8; width];
            rgb_row_to_grey(&rgb, &mut ours);
            assert_eq!(ours, opencv.data_bytes().unwrap(), "width {width}");
            let mut scalar = vec![0u8; width];
            rgb_row_to_grey_scalar(&rgb, &mut scalar);
            assert_eq!(scalar, ours, "width {width}");
        }
        // A short output converts only its pixels, a short input only its whole pixels.
        let rgb = [255u8; 30];
        let mut out = [0u8; 4];
        rgb_row_to_grey(&rgb, &mut out);
        assert_eq!(out, [255; 4]);
        let mut out = [0u8; 12];
        rgb_row_to_grey(&rgb[..29], &mut out);
        assert_eq!(out, [255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0]);
    }
}

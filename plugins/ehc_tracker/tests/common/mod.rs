//! Synthetic scenes for the tests and the benchmark: blurred random-noise textures moved by known
//! transforms with sub-pixel interpolation.
#![allow(dead_code)]
use opencv::core::{BORDER_REFLECT_101, CV_32F, Mat, Rect, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A smooth random texture, `f32`, roughly zero-mean with unit standard deviation.
pub fn texture(width: i32, height: i32, seed: u64, sigma_px: f64) -> Mat {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise: Vec<f32> = (0..width * height).map(|_| rng.random::<f32>() - 0.5).collect();
    let noise = Mat::new_rows_cols_with_data(height, width, &noise).unwrap();
    let mut blurred = Mat::default();
    imgproc::gaussian_blur(&noise, &mut blurred, Size::new(0, 0), sigma_px, sigma_px, BORDER_REFLECT_101)
        .unwrap();
    let data = blurred.data_typed::<f32>().unwrap();
    let n = data.len() as f64;
    let mean = data.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = data.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
    let mut out = Mat::default();
    blurred.convert_to(&mut out, CV_32F, 1.0 / var.sqrt(), -mean / var.sqrt()).unwrap();
    out
}

/// `src` moved by the row-major 2×3 affine `m` (output pixel `m·p` takes input pixel `p`), bicubic.
pub fn warp(src: &Mat, m: [f64; 6]) -> Mat {
    let m = Mat::new_rows_cols_with_data(2, 3, &m).unwrap();
    let mut out = Mat::default();
    imgproc::warp_affine(
        src,
        &mut out,
        &m,
        src.size().unwrap(),
        imgproc::INTER_CUBIC,
        BORDER_REFLECT_101,
        Scalar::default(),
    )
    .unwrap();
    out
}

/// The similarity that turns by `angle_deg` and scales by `scale` about `(cx, cy)`, then shifts.
pub fn similarity(cx: f64, cy: f64, angle_deg: f64, scale: f64, shift: (f64, f64)) -> [f64; 6] {
    let (s, c) = angle_deg.to_radians().sin_cos();
    let (a, b) = (scale * c, scale * s);
    // p' = R(p - c) + c + shift, R = [a -b; b a].
    [a, -b, cx - a * cx + b * cy + shift.0, b, a, cy - b * cx - a * cy + shift.1]
}

/// The unit-variance texture as 8-bit grey (±3σ over the full range).
pub fn to_grey(src: &Mat) -> Vec<u8> {
    src.data_typed::<f32>()
        .unwrap()
        .iter()
        .map(|&v| (128.0 + 42.0 * v).round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// The same as RGB with R = G = B (OpenCV's RGB→grey gives the grey back exactly).
pub fn to_rgb(src: &Mat) -> Vec<u8> {
    to_grey(src).iter().flat_map(|&v| [v, v, v]).collect()
}

/// An `f32` mask of a `width`×`height` frame: 1 inside `rect`, 0 outside.
pub fn rect_mask(width: i32, height: i32, rect: Rect) -> Mat {
    let mut data = vec![0f32; (width * height) as usize];
    for y in rect.y..rect.y + rect.height {
        for x in rect.x..rect.x + rect.width {
            data[(y * width + x) as usize] = 1.0;
        }
    }
    Mat::new_rows_cols_with_data(height, width, &data).unwrap().try_clone().unwrap()
}

/// `bg` with `fg` laid over it where `mask` is 1 (blended where it is fractional).
pub fn composite(bg: &Mat, fg: &Mat, mask: &Mat) -> Mat {
    let (b, f, m) =
        (bg.data_typed::<f32>().unwrap(), fg.data_typed::<f32>().unwrap(), mask.data_typed::<f32>().unwrap());
    let data: Vec<f32> = b.iter().zip(f).zip(m).map(|((&b, &f), &m)| b + (f - b) * m).collect();
    Mat::new_rows_cols_with_data(bg.rows(), bg.cols(), &data).unwrap().try_clone().unwrap()
}

/// A `width`×`height` view of a scene moved by `m` (frame pixels), cut from `big`, a texture
/// `margin` pixels larger on every side, so that no pixel of the view is made up by a border rule.
pub fn view(big: &Mat, m: [f64; 6], margin: i32, width: i32, height: i32) -> Mat {
    let o = f64::from(margin);
    // In the big texture's pixels p_b = p + o: p_b' = A·p_b + (t + o − A·o).
    let t = [m[2] + o - m[0] * o - m[1] * o, m[5] + o - m[3] * o - m[4] * o];
    let moved = warp(big, [m[0], m[1], t[0], m[3], m[4], t[1]]);
    Mat::roi(&moved, Rect::new(margin, margin, width, height)).unwrap().try_clone().unwrap()
}

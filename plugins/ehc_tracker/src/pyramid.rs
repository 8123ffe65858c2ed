//! The Lucas-Kanade pyramid of one frame, with its Scharr derivatives computed only where
//! Lucas-Kanade will read them.
//!
//! `calcOpticalFlowPyrLK` takes a pyramid as `[image₀, derivatives₀, image₁, derivatives₁, ...]`
//! and reads a level's derivatives only in the window around each point it tracks *from* that
//! image (the template; `lkpyramid.cpp`, `LKTrackerInvoker`: rows and columns
//! `⌊p/2ˡ − (win−1)/2⌋ ..= ⌊p/2ˡ − (win−1)/2⌋ + win`). `buildOpticalFlowPyramid(withDerivatives)`
//! computes them over every pixel of every level: at 1280×720 that is two thirds of the
//! pyramid's cost, for a few hundred windows of 10×10 pixels. Here the images come from
//! `buildOpticalFlowPyramid` without derivatives, and [`FlowPyramid::fill_derivatives`] writes,
//! for the points about to be tracked, exactly the values OpenCV's `calcSharrDeriv` would
//! (3·10·3 Scharr smoothing, differences of neighbours, reflect-101 at the image's edges, zero
//! outside it) into a buffer laid out like OpenCV's (a `win`-pixel border); consecutive points'
//! windows are merged into one rectangle while that costs no more pixels (a box's corners at the
//! coarse levels). A test checks that flow results are identical to OpenCV's full-derivative
//! pyramid.
use opencv::core::{
    BORDER_CONSTANT, BORDER_REFLECT_101, CV_8UC1, CV_16SC2, Mat, Point2f, Rect, Size, Vector,
};
use opencv::prelude::*;
use opencv::video;

use crate::image::{GreyOrRgbImage, rgb_row_to_grey};

/// Longest row segment one point's window needs (window side + 3), pixels.
const MAX_SPAN: usize = 104;

/// One frame's pyramid as Lucas-Kanade takes it.
#[derive(Default)]
pub(crate) struct FlowPyramid {
    /// Level 0 with its border (`CV_8UC1`, the LK window each side), written by
    /// [`build_from_frame`](Self::build_from_frame): the grey conversion writes straight into it
    /// and `buildOpticalFlowPyramid` takes its interior as level 0 without copying.
    level0: Mat,
    /// Level images from `buildOpticalFlowPyramid`, each a view into a bordered buffer.
    images: Vector<Mat>,
    /// Per level, the derivative buffer with its border (`CV_16SC2`, `win` pixels each side).
    deriv_buffers: Vec<Mat>,
    /// `[image₀, derivatives₀, ...]`, what `calcOpticalFlowPyrLK` is given; the derivative
    /// entries are headers over `deriv_buffers` (no copy).
    interleaved: Vector<Mat>,
    /// Border of the derivative buffers, pixels (the LK window side when built).
    border: i32,
    /// Whether the derivatives were computed on every pixel by OpenCV (reference mode).
    full_derivatives: bool,
}

impl FlowPyramid {
    /// Build the pyramid of `grey` for a `win`×`win` window and `max_level` levels above full
    /// resolution. With `full_derivatives` OpenCV computes every derivative (the reference);
    /// otherwise none is computed until [`fill_derivatives`](Self::fill_derivatives).
    pub(crate) fn build(
        &mut self,
        grey: &impl opencv::core::ToInputArray,
        win: Size,
        max_level: i32,
        full_derivatives: bool,
    ) -> opencv::Result<()> {
        if full_derivatives != self.full_derivatives {
            // The two layouts share nothing: OpenCV must not write through our headers.
            self.interleaved.clear();
            self.deriv_buffers.clear();
            self.full_derivatives = full_derivatives;
        }
        if full_derivatives {
            video::build_optical_flow_pyramid(
                grey,
                &mut self.interleaved,
                win,
                max_level,
                true,
                BORDER_REFLECT_101,
                BORDER_CONSTANT,
                false,
            )?;
            return Ok(());
        }
        self.build_images(grey, win, max_level, false)
    }

    /// `buildOpticalFlowPyramid` without derivatives into `images` (level 0 is `grey` itself when
    /// `reuse_input` and it has the border), then the derivative buffers and the interleaved
    /// headers.
    fn build_images(
        &mut self,
        grey: &impl opencv::core::ToInputArray,
        win: Size,
        max_level: i32,
        reuse_input: bool,
    ) -> opencv::Result<()> {
        if self.full_derivatives {
            self.interleaved.clear();
            self.deriv_buffers.clear();
            self.full_derivatives = false;
        }
        video::build_optical_flow_pyramid(
            grey,
            &mut self.images,
            win,
            max_level,
            false,
            BORDER_REFLECT_101,
            BORDER_CONSTANT,
            reuse_input,
        )?;
        // Drop the headers before the buffers they view.
        self.interleaved.clear();
        let border = win.width.max(win.height);
        if border != self.border {
            self.deriv_buffers.clear();
            self.border = border;
        }
        self.deriv_buffers.truncate(self.images.len());
        for level in 0..self.images.len() {
            let image = self.images.get(level)?;
            let (rows, cols) = (image.rows() + 2 * border, image.cols() + 2 * border);
            if self.deriv_buffers.get(level).is_none_or(|b| b.rows() != rows || b.cols() != cols) {
                let buffer = Mat::zeros(rows, cols, CV_16SC2)?.to_mat()?;
                if level < self.deriv_buffers.len() {
                    self.deriv_buffers[level] = buffer;
                } else {
                    self.deriv_buffers.push(buffer);
                }
            }
            let buffer = &mut self.deriv_buffers[level];
            let step = buffer.step1(0)? * 2; // bytes per row: step1 counts i16 elements
            // SAFETY: the header views the buffer's interior (it starts `border` rows and columns
            // in and has the image's size, so it lies inside the buffer); the buffer lives in
            // `self` and is only replaced together with the header (both rebuilt here).
            let header = unsafe {
                let origin = buffer.data_mut().add(border as usize * step + border as usize * 4);
                Mat::new_rows_cols_with_data_unsafe(
                    image.rows(),
                    image.cols(),
                    CV_16SC2,
                    origin.cast(),
                    step,
                )?
            };
            self.interleaved.push(image);
            self.interleaved.push(header);
        }
        Ok(())
    }

    /// Build the pyramid of `frame` (checked: see [`GreyOrRgbImage::check`]) as
    /// [`build`](Self::build) does without full derivatives, bit for bit, but without its copies:
    /// the frame is converted to grey (or copied, if grey) straight into the interior of
    /// [`level0`](Self::level0), whose border is then filled as OpenCV's `copyMakeBorder` with
    /// `BORDER_REFLECT_101` would, and `buildOpticalFlowPyramid` reuses it as level 0
    /// (`tryReuseInputImage`) instead of converting into a scratch image and copying that.
    pub(crate) fn build_from_frame(
        &mut self,
        frame: &GreyOrRgbImage,
        win: Size,
        max_level: i32,
    ) -> opencv::Result<()> {
        let (w, h) = frame.size();
        let (w, h) = (w as usize, h as usize);
        let (bx, by) = (win.width.max(0) as usize, win.height.max(0) as usize);
        let (rows, cols) = ((h + 2 * by) as i32, (w + 2 * bx) as i32);
        if self.level0.rows() != rows || self.level0.cols() != cols || self.level0.typ() != CV_8UC1 {
            self.level0 = Mat::zeros(rows, cols, CV_8UC1)?.to_mat()?;
        }
        let step = self.level0.step1(0)?;
        let buffer = self.level0.data_bytes_mut()?;
        for y in 0..h {
            let row = &mut buffer[(y + by) * step + bx..][..w];
            match *frame {
                GreyOrRgbImage::Grey { data, .. } => row.copy_from_slice(&data[y * w..][..w]),
                GreyOrRgbImage::Rgb { data, .. } => rgb_row_to_grey(&data[3 * y * w..][..3 * w], row),
            }
        }
        fill_border_reflect_101(buffer, step, (w, h), (bx, by));
        // Out of `self` while OpenCV is given a view of it (the pyramid's level 0 then shares it).
        let level0 = std::mem::take(&mut self.level0);
        let built = Mat::roi(&level0, Rect::new(bx as i32, by as i32, w as i32, h as i32))
            .and_then(|interior| self.build_images(&interior, win, max_level, true));
        self.level0 = level0;
        built
    }

    /// The pyramid as `calcOpticalFlowPyrLK` takes it.
    pub(crate) fn levels(&self) -> &Vector<Mat> {
        &self.interleaved
    }

    /// The image of `level` (0 = full resolution).
    pub(crate) fn image(&self, level: usize) -> opencv::Result<Mat> {
        self.interleaved.get(2 * level)
    }

    /// Compute the derivatives Lucas-Kanade will read when tracking `points` (full-resolution
    /// pixels) from this pyramid with a `win`-pixel window: every level, the window around each
    /// point plus the one pixel bilinear interpolation adds. Non-finite points are skipped (LK
    /// rejects them without reading).
    ///
    /// With `share` the windows of consecutive points are merged into their bounding rectangle
    /// while that rectangle has no more pixels than the windows computed one by one (a box's 16
    /// corners lie in a 20×20 px patch of level 2, whose windows overlap: one rectangle there),
    /// so no pixel costs more than before and overlaps are computed once; without it every
    /// window is computed on its own (the previous path, for the benches). The values written
    /// are the same either way: each pixel's derivative depends only on the image.
    pub(crate) fn fill_derivatives(
        &mut self,
        points: &[Point2f],
        win: i32,
        share: bool,
    ) -> opencv::Result<()> {
        if self.full_derivatives {
            return Ok(());
        }
        // FlowConfig validates lk_window_px ≤ 101.
        if win < 1 || win + 3 > MAX_SPAN as i32 {
            return Err(opencv::Error::new(
                opencv::core::StsOutOfRange,
                format!("Lucas-Kanade window {win} px outside 1..={}", MAX_SPAN - 3),
            ));
        }
        let half = (win - 1) as f32 * 0.5;
        for level in 0..self.deriv_buffers.len() {
            let image = self.interleaved.get(2 * level)?;
            let (rows, cols) = (image.rows(), image.cols());
            let src = image.data();
            let src_step = image.step1(0)? as isize;
            let deriv = &mut self.deriv_buffers[level];
            let dst_step = deriv.step1(0)? as isize; // i16 elements per row
            let border = self.border as isize;
            // SAFETY: the derivative buffer has `border` ≥ 3 pixels on every side of the image.
            let dst_origin = unsafe { deriv.data_mut().cast::<i16>().offset(border * dst_step + border * 2) };
            let level_image = LevelImage { src, src_step, dst: dst_origin, dst_step, rows, cols };
            let scale = 1.0 / (1u32 << level) as f32;
            // The rectangle being merged, and the pixels its windows would cost one by one.
            let mut pending: Option<(Window, i64)> = None;
            for p in points {
                let (x, y) = (p.x * scale - half, p.y * scale - half);
                if !(x.is_finite() && y.is_finite()) || x.abs() > 1e6 || y.abs() > 1e6 {
                    continue;
                }
                let (ix, iy) = (x.floor() as i32, y.floor() as i32);
                let w = Window {
                    x0: ix.max(0),
                    x1: (ix + win).min(cols - 1),
                    y0: iy.max(0),
                    y1: (iy + win).min(rows - 1),
                };
                if w.x1 < w.x0 || w.y1 < w.y0 {
                    continue;
                }
                if let Some((rect, cost)) = pending.as_mut() {
                    let union = rect.union(&w);
                    if share && union.area() <= *cost + w.area() {
                        (*rect, *cost) = (union, *cost + w.area());
                        continue;
                    }
                    // SAFETY: `rect` lies in the level's image (windows are clipped to it).
                    unsafe { level_image.fill(rect) };
                }
                pending = Some((w, w.area()));
            }
            if let Some((rect, _)) = pending {
                // SAFETY: as above.
                unsafe { level_image.fill(&rect) };
            }
        }
        Ok(())
    }
}

/// Pixels `x0..=x1` × `y0..=y1` of a pyramid level (non-empty, inside the image).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Window {
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
}

impl Window {
    fn area(&self) -> i64 {
        i64::from(self.x1 - self.x0 + 1) * i64::from(self.y1 - self.y0 + 1)
    }

    fn union(&self, o: &Window) -> Window {
        Window { x0: self.x0.min(o.x0), x1: self.x1.max(o.x1), y0: self.y0.min(o.y0), y1: self.y1.max(o.y1) }
    }
}

/// One pyramid level's image (`rows`×`cols` bytes, `src_step` per row) and the interior of its
/// derivative buffer (`dst`, `dst_step` `i16` per row, two per pixel, with a border around).
struct LevelImage {
    src: *const u8,
    src_step: isize,
    dst: *mut i16,
    dst_step: isize,
    rows: i32,
    cols: i32,
}

impl LevelImage {
    /// Write OpenCV's `calcSharrDeriv` values of every pixel of `w`.
    ///
    /// # Safety
    /// `w` must lie inside the `rows`×`cols` image, and the pointers must be valid for it.
    unsafe fn fill(&self, w: &Window) {
        let (rows, cols) = (self.rows, self.cols);
        // Output columns whose neighbours c − 1, c + 1 are both inside the image are read
        // contiguously; the first and last column of the image reflect (reflect-101).
        let (inner0, inner1) = (w.x0.max(1), w.x1.min(cols - 2));
        let reflect_col = |c: i32| -> isize {
            let c = if c < 0 {
                if cols > 1 { 1 } else { 0 }
            } else if c >= cols {
                if cols > 1 { cols - 2 } else { 0 }
            } else {
                c
            };
            c as isize
        };
        for r in w.y0..=w.y1 {
            // Reflect-101 at the image's edges, as calcSharrDeriv.
            let above = if r > 0 {
                r - 1
            } else if rows > 1 {
                1
            } else {
                0
            };
            let below = if r < rows - 1 {
                r + 1
            } else if rows > 1 {
                rows - 2
            } else {
                0
            };
            // Vertical pass: t0 = 3·(above + below) + 10·row, t1 = below − above.
            // SAFETY: rows `above`, `r`, `below` lie in the image, and so do the columns read
            // (`inner0 - 1 ..= inner1 + 1` ⊂ [0, cols), `reflect_col` maps into [0, cols)); the
            // outputs are pixels of `w`, inside the derivative buffer's interior.
            unsafe {
                let (s0, s1, s2) = (
                    self.src.offset(above as isize * self.src_step),
                    self.src.offset(r as isize * self.src_step),
                    self.src.offset(below as isize * self.src_step),
                );
                let out = |c: i32, n: usize| {
                    std::slice::from_raw_parts_mut(
                        self.dst.offset(r as isize * self.dst_step + c as isize * 2),
                        2 * n,
                    )
                };
                if inner1 >= inner0 {
                    let n = (inner1 - inner0 + 1) as usize;
                    let o = (inner0 - 1) as isize;
                    scharr_row(
                        std::slice::from_raw_parts(s0.offset(o), n + 2),
                        std::slice::from_raw_parts(s1.offset(o), n + 2),
                        std::slice::from_raw_parts(s2.offset(o), n + 2),
                        out(inner0, n),
                    );
                }
                // The image's first and last columns, if `w` has them: gather the reflected ones.
                let first = (w.x0 == 0).then_some(0);
                let last = (w.x1 == cols - 1 && cols > 1).then_some(cols - 1);
                for c in first.into_iter().chain(last) {
                    let k = [reflect_col(c - 1), c as isize, reflect_col(c + 1)];
                    let g = |s: *const u8| [*s.offset(k[0]), *s.offset(k[1]), *s.offset(k[2])];
                    scharr_row(&g(s0), &g(s1), &g(s2), out(c, 1));
                }
            }
        }
    }
}

/// OpenCV's `borderInterpolate` for `BORDER_REFLECT_101` (`gfedcb|abcdefgh|gfedcba`): the pixel
/// index that `p` (outside `0..len` by any amount) reads.
fn reflect_101(mut p: i64, len: i64) -> i64 {
    if len <= 1 {
        return 0;
    }
    while p < 0 || p >= len {
        p = if p < 0 { -p } else { 2 * (len - 1) - p };
    }
    p
}

/// Fill the border of a `bx`/`by`-pixel bordered 8-bit image (`step` bytes per row, the
/// `w`×`h` interior at `(bx, by)`) by `BORDER_REFLECT_101` of the interior, as `copyMakeBorder`:
/// left and right of every interior row first, then whole rows above and below.
fn fill_border_reflect_101(buffer: &mut [u8], step: usize, (w, h): (usize, usize), (bx, by): (usize, usize)) {
    let (wi, hi) = (w as i64, h as i64);
    for y in by..by + h {
        let row = &mut buffer[y * step..][..w + 2 * bx];
        for k in 1..=bx {
            row[bx - k] = row[bx + reflect_101(-(k as i64), wi) as usize];
            row[bx + w - 1 + k] = row[bx + reflect_101(wi - 1 + k as i64, wi) as usize];
        }
    }
    for k in 1..=by {
        let above = by + reflect_101(-(k as i64), hi) as usize;
        buffer.copy_within(above * step..above * step + w + 2 * bx, (by - k) * step);
        let below = by + reflect_101(hi - 1 + k as i64, hi) as usize;
        buffer.copy_within(below * step..below * step + w + 2 * bx, (by + h - 1 + k) * step);
    }
}

/// One row of OpenCV's `calcSharrDeriv`: from the rows above (`a`), at (`m`) and below (`b`),
/// columns `c − 1 ..= c + 1` for each output column, write the interleaved `(dx, dy)` of the
/// `d.len() / 2 = a.len() − 2` columns: `dx = t0[c+1] − t0[c−1]` with `t0 = 3·(a + b) + 10·m`,
/// `dy = 3·(t1[c−1] + t1[c+1]) + 10·t1[c]` with `t1 = b − a`. Every value fits in an `i16`
/// (|·| ≤ 16·255), so the arithmetic is done there, wrapping (it never wraps; this only keeps the
/// debug build's overflow checks out of the loop so that it vectorises).
#[inline(always)]
fn scharr_row(a: &[u8], m: &[u8], b: &[u8], d: &mut [i16]) {
    let n = d.len() / 2;
    let (a, m, b) = (&a[..n + 2], &m[..n + 2], &b[..n + 2]);
    let t0 = |k: usize| {
        (i16::from(a[k]).wrapping_add(i16::from(b[k])))
            .wrapping_mul(3)
            .wrapping_add(i16::from(m[k]).wrapping_mul(10))
    };
    let t1 = |k: usize| i16::from(b[k]).wrapping_sub(i16::from(a[k]));
    for (k, out) in d.chunks_exact_mut(2).enumerate() {
        out[0] = t0(k + 2).wrapping_sub(t0(k));
        out[1] = t1(k).wrapping_add(t1(k + 2)).wrapping_mul(3).wrapping_add(t1(k + 1).wrapping_mul(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Vec3b, copy_make_border};
    use opencv::imgproc;

    fn pseudo_random(n: usize, seed: u32) -> Vec<u8> {
        let mut state = seed | 1;
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn reflect_101_is_opencvs_border_rule() {
        let got: Vec<i64> = (-5..9).map(|p| reflect_101(p, 4)).collect();
        assert_eq!(got, [1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1, 0, 1, 2]);
        assert_eq!(reflect_101(-3, 1), 0);
    }

    #[test]
    fn the_frame_is_converted_into_a_bordered_level_0_that_opencv_reuses() {
        // RGB and grey frames, down to the window's own size (border wider than the image).
        for (w, h, win) in [(64, 48, 9), (33, 17, 9), (9, 9, 9), (40, 30, 15)] {
            let rgb = pseudo_random(3 * w * h, (w * h) as u32);
            let grey_bytes = pseudo_random(w * h, 7);
            let frames = [
                GreyOrRgbImage::Rgb { width: w as u32, height: h as u32, data: &rgb },
                GreyOrRgbImage::Grey { width: w as u32, height: h as u32, data: &grey_bytes },
            ];
            for frame in frames {
                let (rows, cols) = (h as i32, w as i32);
                let grey = match frame {
                    GreyOrRgbImage::Rgb { data, .. } => {
                        let m = Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, data).unwrap();
                        let mut g = Mat::default();
                        imgproc::cvt_color(&m, &mut g, imgproc::COLOR_RGB2GRAY, 0).unwrap();
                        g
                    }
                    GreyOrRgbImage::Grey { data, .. } => {
                        Mat::new_rows_cols_with_data(rows, cols, data).unwrap().try_clone().unwrap()
                    }
                };
                let mut bordered = Mat::default();
                copy_make_border(
                    &grey,
                    &mut bordered,
                    win,
                    win,
                    win,
                    win,
                    BORDER_REFLECT_101,
                    Default::default(),
                )
                .unwrap();
                let (mut ours, mut reference) = (FlowPyramid::default(), FlowPyramid::default());
                let size = Size::new(win, win);
                ours.build_from_frame(&frame, size, 2).unwrap();
                reference.build(&grey, size, 2, false).unwrap();
                assert_eq!(ours.level0.data_bytes().unwrap(), bordered.data_bytes().unwrap(), "{w}x{h}");
                // Level 0 is a view of that buffer, not a copy, and every level is OpenCV's.
                let level0 = ours.image(0).unwrap();
                let interior = unsafe {
                    ours.level0.data().add(win as usize * ours.level0.step1(0).unwrap() + win as usize)
                };
                assert_eq!(level0.data(), interior);
                assert_eq!(ours.images.len(), reference.images.len());
                for level in 0..ours.images.len() {
                    let (a, b) = (ours.image(level).unwrap(), reference.image(level).unwrap());
                    assert_eq!(a.size().unwrap(), b.size().unwrap());
                    for r in 0..a.rows() {
                        let (ra, rb) = (a.row(r).unwrap(), b.row(r).unwrap());
                        let (ra, rb) = (ra.try_clone().unwrap(), rb.try_clone().unwrap());
                        assert_eq!(
                            ra.data_bytes().unwrap(),
                            rb.data_bytes().unwrap(),
                            "{w}x{h} level {level} row {r}"
                        );
                    }
                }
            }
        }
    }
}

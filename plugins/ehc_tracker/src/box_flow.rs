//! One box: Shi-Tomasi corners inside it, then a robust similarity from their tracked positions.
//!
//! Corners are found on the box's region of interest only (a full-frame `goodFeaturesToTrack`
//! costs ~20 ms at 1280×720), less an inset of `corner_box_inset` on each side (corners on the
//! outline straddle the background), as many as `corners_per_1000_px2` of that region asks for,
//! capped at `max_corners_per_box`, on the Lucas-Kanade pyramid's level `corner_level`
//! (default 1, half resolution: a quarter of the pixels to score, and corners at the scale the
//! coarse LK levels see; Lucas-Kanade then tracks them at full resolution). After Lucas-Kanade
//! and the forward-backward check (in [`crate::tracker`]), [`fit_partial_affine`] fits rotation,
//! uniform scale and translation: every pair of points proposes one (all 120 pairs of 16
//! points), the best by MSAC cost with the `box_ransac_threshold_px` inlier distance wins, and
//! closed-form least squares refits it on its inliers. This is RANSAC's hypothesis search made
//! exhaustive and deterministic, and about a tenth of the cost of OpenCV's
//! `estimateAffinePartial2D` (random RANSAC, then Levenberg-Marquardt), which stays available as
//! [`BoxFit::OpenCvRansac`] (the reference in tests and benches). The fit must be finite, well
//! supported and plausible (scale and rotation within limits) or the box is skipped, so a bad
//! fit never reaches a track.
use ehc_core::messages::PixelBox;
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Rect, Vector, no_array};
use opencv::imgproc;
use opencv::prelude::*;

use crate::config::FlowConfig;
use crate::measurement::{BoxMeasurement, FitQuality, SkipReason, map_affine};

/// The pixels of `bbox` inside a `width`×`height` frame, as an integer region of interest.
///
/// Fails for non-finite or inverted boxes, and when the part inside the frame is thinner than
/// `min_side_px` (boxes outside the frame included).
pub fn clip_box(bbox: &PixelBox, width: u32, height: u32, min_side_px: f32) -> Result<Rect, SkipReason> {
    let b = [bbox.x_min, bbox.y_min, bbox.x_max, bbox.y_max];
    if b.iter().any(|v| !v.is_finite()) || bbox.x_max < bbox.x_min || bbox.y_max < bbox.y_min {
        return Err(SkipReason::InvalidBox);
    }
    let x0 = bbox.x_min.max(0.0).floor();
    let y0 = bbox.y_min.max(0.0).floor();
    let x1 = bbox.x_max.min(width as f32).ceil();
    let y1 = bbox.y_max.min(height as f32).ceil();
    if x1 - x0 < min_side_px || y1 - y0 < min_side_px {
        return Err(SkipReason::OutsideFrame);
    }
    // All four are within [0, size] here, so the casts are exact.
    Ok(Rect::new(x0 as i32, y0 as i32, (x1 - x0) as i32, (y1 - y0) as i32))
}

/// Where to sample corners of `bbox` in a `width`×`height` frame: the box less
/// `corner_box_inset` of its sides, clipped to the frame (the clipped box itself if the inset one
/// would be empty). Fails as [`clip_box`] does.
pub fn sampling_region(
    bbox: &PixelBox,
    width: u32,
    height: u32,
    cfg: &FlowConfig,
) -> Result<Rect, SkipReason> {
    let whole = clip_box(bbox, width, height, cfg.box_min_side_px)?;
    let (dx, dy) = (cfg.corner_box_inset * bbox.width(), cfg.corner_box_inset * bbox.height());
    let inner = PixelBox {
        x_min: bbox.x_min + dx,
        y_min: bbox.y_min + dy,
        x_max: bbox.x_max - dx,
        y_max: bbox.y_max - dy,
    };
    Ok(clip_box(&inner, width, height, 3.0).unwrap_or(whole))
}

/// How many corners to ask for in a region of `area_px2`.
fn corner_budget(area_px2: f32, cfg: &FlowConfig) -> i32 {
    let wanted = (area_px2 / 1000.0 * cfg.corners_per_1000_px2).round();
    (wanted as i32).clamp(1, cfg.max_corners_per_box as i32)
}

/// Shi-Tomasi corners inside `roi` (full-resolution frame pixels), in full-resolution frame
/// coordinates, into `out` (cleared first). `level_image` is the frame at pyramid level `level`
/// (`level = 0`: the frame itself; level `l` is `2^l` times smaller): corners are found there, on
/// the ROI scaled down, with `corner_min_distance_px` scaled alike, and mapped back to full
/// resolution (`x = (x_l + 0.5)·2^l − 0.5`). The corner budget follows the full-resolution area.
pub fn sample_corners(
    level_image: &Mat,
    level: u32,
    roi: Rect,
    cfg: &FlowConfig,
    out: &mut Vector<Point2f>,
) -> opencv::Result<()> {
    out.clear();
    let scale = (1u32 << level.min(8)) as f32;
    let (cols, rows) = (level_image.cols(), level_image.rows());
    let x0 = ((roi.x as f32 / scale).floor() as i32).clamp(0, cols);
    let y0 = ((roi.y as f32 / scale).floor() as i32).clamp(0, rows);
    let x1 = (((roi.x + roi.width) as f32 / scale).ceil() as i32).clamp(0, cols);
    let y1 = (((roi.y + roi.height) as f32 / scale).ceil() as i32).clamp(0, rows);
    // goodFeaturesToTrack's 3×3 blocks need a few pixels.
    if x1 - x0 < 4 || y1 - y0 < 4 {
        return Ok(());
    }
    let region = Mat::roi(level_image, Rect::new(x0, y0, x1 - x0, y1 - y0))?;
    imgproc::good_features_to_track(
        &region,
        out,
        corner_budget((roi.width * roi.height) as f32, cfg),
        cfg.corner_quality_level,
        cfg.corner_min_distance_px / f64::from(scale),
        &no_array(),
        3,
        false,
        0.04,
    )?;
    let (dx, dy) = (x0 as f32, y0 as f32);
    for p in out.as_mut_slice() {
        p.x = (p.x + dx + 0.5) * scale - 0.5;
        p.y = (p.y + dy + 0.5) * scale - 0.5;
    }
    Ok(())
}

/// How a box's similarity is fitted to its tracked points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BoxFit {
    /// [`fit_partial_affine`]: every pair of points (at most [`MAX_HYPOTHESES`] of them) proposes
    /// a similarity, the best by MSAC cost wins, and closed-form least squares refits it on its
    /// inliers (deterministic, no OpenCV call).
    #[default]
    Consensus,
    /// OpenCV's `estimateAffinePartial2D` (random-sample RANSAC, then Levenberg-Marquardt on the
    /// inliers): the previous path, kept as the reference (tests, benches).
    OpenCvRansac,
}

/// Fit the similarity from `from` (previous frame) to `to` (this frame) and move `bbox` with it,
/// by [`BoxFit::Consensus`].
///
/// `points_sampled` is only reported. `inliers` receives the fit's inlier mask (1 = inlier), one
/// entry per point. The moved box must overlap the `width`×`height` frame by at least
/// `box_min_side_px` on both axes.
#[allow(clippy::too_many_arguments)]
pub fn fit_box(
    track_id: u64,
    bbox: &PixelBox,
    from: &Vector<Point2f>,
    to: &Vector<Point2f>,
    points_sampled: u32,
    size: (u32, u32),
    cfg: &FlowConfig,
    inliers: &mut Vector<u8>,
) -> Result<BoxMeasurement, SkipReason> {
    fit_box_by(BoxFit::Consensus, track_id, bbox, from, to, points_sampled, size, cfg, inliers)
}

/// [`fit_box`] with the fit chosen by `fit`.
#[allow(clippy::too_many_arguments)]
pub fn fit_box_by(
    fit: BoxFit,
    track_id: u64,
    bbox: &PixelBox,
    from: &Vector<Point2f>,
    to: &Vector<Point2f>,
    points_sampled: u32,
    (width, height): (u32, u32),
    cfg: &FlowConfig,
    inliers: &mut Vector<u8>,
) -> Result<BoxMeasurement, SkipReason> {
    let tracked = from.len() as u32;
    if tracked < cfg.box_min_inliers.max(2) || to.len() != from.len() {
        return Err(SkipReason::TooFewTracked);
    }
    let affine = match fit {
        BoxFit::Consensus => {
            inliers.clear();
            for _ in 0..from.len() {
                inliers.push(0);
            }
            let mask = inliers.as_mut_slice();
            fit_partial_affine(from.as_slice(), to.as_slice(), cfg.box_ransac_threshold_px, mask)
                .ok_or(SkipReason::FitFailed)?
        }
        BoxFit::OpenCvRansac => {
            let m = calib3d::estimate_affine_partial_2d(
                from,
                to,
                inliers,
                calib3d::RANSAC,
                cfg.box_ransac_threshold_px,
                2000,
                0.99,
                10,
            )
            .map_err(|_| SkipReason::FitFailed)?;
            read_affine(&m).ok_or(SkipReason::FitFailed)?
        }
    };
    let quality = FitQuality::from_mask(points_sampled, tracked, inliers.iter());
    if quality.inliers < cfg.box_min_inliers || quality.inlier_ratio < cfg.box_min_inlier_ratio {
        return Err(SkipReason::FitFailed);
    }
    let moved = move_box(track_id, bbox, affine, quality, cfg)?;
    let inside = clip_box(&moved.bbox, width, height, cfg.box_min_side_px);
    if inside.is_err() {
        return Err(SkipReason::LeftFrame);
    }
    Ok(moved)
}

/// Most two-point hypotheses [`fit_partial_affine`] scores: all pairs of up to 16 points (120),
/// an even spread over all pairs beyond.
pub const MAX_HYPOTHESES: usize = 128;

/// Robust, deterministic fit of a partial affine (rotation, uniform scale, translation:
/// `[a, -b, tx; b, a, ty]`) from `from` to `to`, with `threshold_px` the inlier distance.
///
/// Each pair of points defines one similarity exactly; every pair is tried when there are at
/// most 16 points (120 pairs), otherwise [`MAX_HYPOTHESES`] pairs spread evenly over all of
/// them, which is the RANSAC hypothesis search (Fischler & Bolles 1981) made exhaustive instead
/// of random; it is skipped when the least-squares fit to all the (finite) points already has
/// every one of them within the threshold (no set can have more inliers). Each hypothesis is
/// scored by the MSAC cost `Σ min(r², t²)` (Torr & Zisserman 2000; ties: the first), and the
/// winner is refitted by closed-form least squares on its inliers (the
/// minimiser OpenCV's Levenberg-Marquardt refinement converges to), re-selecting inliers with
/// the refitted model until the set no longer changes (at most 4 refits). `mask` (as long as
/// `from`) receives the final model's inliers. `None` when fewer than two points are given, no
/// pair of distinct points exists, or the result is not finite: non-finite points are never
/// inliers.
pub fn fit_partial_affine(
    from: &[Point2f],
    to: &[Point2f],
    threshold_px: f64,
    mask: &mut [u8],
) -> Option<[f64; 6]> {
    let n = from.len().min(to.len()).min(mask.len());
    mask.iter_mut().for_each(|m| *m = 0);
    if n < 2 || !(threshold_px > 0.0) {
        return None;
    }
    let t2 = threshold_px * threshold_px;
    let (from, to, mask) = (&from[..n], &to[..n], &mut mask[..n]);
    // Least squares on every finite point first: when that fit already has all of them within
    // the threshold, no set can have more inliers, and it is the answer (the common case: a
    // rigid box whose points all passed the forward-backward check).
    let mut finite = 0;
    for ((p, q), m) in from.iter().zip(to).zip(mask.iter_mut()) {
        *m = u8::from(p.x.is_finite() && p.y.is_finite() && q.x.is_finite() && q.y.is_finite());
        finite += usize::from(*m);
    }
    if let Some(all) = least_squares_similarity(from, to, mask) {
        let (count, _) = select_inliers(&all, from, to, t2, mask);
        if count == finite {
            return Some(all);
        }
    }
    // Otherwise the consensus search, on the points as structure-of-arrays (vectorises).
    let soa = |f: fn(&Point2f) -> f32, pts: &[Point2f]| -> Vec<f64> {
        pts.iter().map(|p| f64::from(f(p))).collect()
    };
    let (xs, ys) = (soa(|p| p.x, from), soa(|p| p.y, from));
    let (us, vs) = (soa(|p| p.x, to), soa(|p| p.y, to));
    let pairs = n * (n - 1) / 2;
    let wanted = pairs.min(MAX_HYPOTHESES);
    let (mut best, mut best_cost) = (None, f64::INFINITY);
    // Pair number `k` of the `pairs` (row-major over i < j) is tried when it is the next of the
    // `wanted` evenly spaced ones.
    let (mut k, mut next, mut taken) = (0usize, 0usize, 0usize);
    'pairs: for i in 0..n {
        for j in i + 1..n {
            if k == next {
                taken += 1;
                next = taken * pairs / wanted;
                if let Some(m) = two_point_similarity(from[i], to[i], from[j], to[j]) {
                    let cost = msac_cost(&m, [&xs, &ys, &us, &vs], t2);
                    if cost < best_cost {
                        (best, best_cost) = (Some(m), cost);
                    }
                }
                if taken == wanted {
                    break 'pairs;
                }
            }
            k += 1;
        }
    }
    let mut model = best?;
    let (mut count, _) = select_inliers(&model, from, to, t2, mask);
    for _ in 0..4 {
        if count < 2 {
            break;
        }
        let Some(refit) = least_squares_similarity(from, to, mask) else { break };
        let changed;
        (count, changed) = select_inliers(&refit, from, to, t2, mask);
        model = refit;
        if !changed {
            break;
        }
    }
    model.iter().all(|v| v.is_finite()).then_some(model)
}

/// The similarity `[a, -b, tx, b, a, ty]` that maps `p0 → q0` and `p1 → q1`; `None` if the two
/// points (nearly) coincide or anything is not finite.
fn two_point_similarity(p0: Point2f, q0: Point2f, p1: Point2f, q1: Point2f) -> Option<[f64; 6]> {
    let (dx, dy) = (f64::from(p1.x) - f64::from(p0.x), f64::from(p1.y) - f64::from(p0.y));
    let (ex, ey) = (f64::from(q1.x) - f64::from(q0.x), f64::from(q1.y) - f64::from(q0.y));
    let d2 = dx * dx + dy * dy;
    // Closer than 0.01 px (or NaN): no direction to fit.
    if !(d2 > 1e-4) || !d2.is_finite() {
        return None;
    }
    let a = (dx * ex + dy * ey) / d2;
    let b = (dx * ey - dy * ex) / d2;
    let (px, py) = (f64::from(p0.x), f64::from(p0.y));
    let tx = f64::from(q0.x) - (a * px - b * py);
    let ty = f64::from(q0.y) - (b * px + a * py);
    let m = [a, -b, tx, b, a, ty];
    m.iter().all(|v| v.is_finite()).then_some(m)
}

/// Squared distance between `m·p` and `q`; NaN for non-finite points.
#[inline(always)]
fn residual_sq(m: &[f64; 6], p: Point2f, q: Point2f) -> f64 {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    let rx = m[0] * x + m[1] * y + m[2] - f64::from(q.x);
    let ry = m[3] * x + m[4] * y + m[5] - f64::from(q.y);
    rx * rx + ry * ry
}

/// MSAC cost of `m` on the points `[x, y]` → `[u, v]`: `Σ min(r², t2)` (a NaN residual costs
/// `t2`), summed in four lanes so that it vectorises.
fn msac_cost(m: &[f64; 6], [xs, ys, us, vs]: [&[f64]; 4], t2: f64) -> f64 {
    let n = xs.len().min(ys.len()).min(us.len()).min(vs.len());
    // `min` with a NaN residual gives `t2`.
    let cost = |k: usize| {
        let rx = m[0] * xs[k] + m[1] * ys[k] + m[2] - us[k];
        let ry = m[3] * xs[k] + m[4] * ys[k] + m[5] - vs[k];
        t2.min(rx * rx + ry * ry)
    };
    let mut lanes = [0.0f64; 4];
    let mut k = 0;
    while k + 4 <= n {
        for (l, lane) in lanes.iter_mut().enumerate() {
            *lane += cost(k + l);
        }
        k += 4;
    }
    for (l, k) in (k..n).enumerate() {
        lanes[l] += cost(k);
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// Mark in `mask` the points `m` maps within `sqrt(t2)` of their match; returns how many, and
/// whether the mask changed.
fn select_inliers(m: &[f64; 6], from: &[Point2f], to: &[Point2f], t2: f64, mask: &mut [u8]) -> (usize, bool) {
    let (mut count, mut changed) = (0, false);
    for ((&p, &q), out) in from.iter().zip(to).zip(mask.iter_mut()) {
        // NaN compares false: non-finite points are outliers.
        let inlier = u8::from(residual_sq(m, p, q) <= t2);
        changed |= *out != inlier;
        *out = inlier;
        count += usize::from(inlier);
    }
    (count, changed)
}

/// The least-squares similarity from the points of `from` marked in `mask` to those of `to`, in
/// closed form: with both sets centred on their means (`u`, `u'`), `a = Σ(u·u') / Σ|u|²`,
/// `b = Σ(u × u') / Σ|u|²`, and the translation maps the mean onto the mean (the linear
/// least-squares solution of the four-parameter model; cf. Umeyama 1991 without the reflection
/// case, which this model cannot express). `None` when the marked points (nearly) coincide.
fn least_squares_similarity(from: &[Point2f], to: &[Point2f], mask: &[u8]) -> Option<[f64; 6]> {
    let (mut n, mut sx, mut sy, mut sx2, mut sy2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&p, &q), _) in from.iter().zip(to).zip(mask).filter(|(_, m)| **m != 0) {
        n += 1.0;
        sx += f64::from(p.x);
        sy += f64::from(p.y);
        sx2 += f64::from(q.x);
        sy2 += f64::from(q.y);
    }
    if n < 2.0 {
        return None;
    }
    let (mx, my, mx2, my2) = (sx / n, sy / n, sx2 / n, sy2 / n);
    let (mut dot, mut cross, mut norm) = (0.0, 0.0, 0.0);
    for ((&p, &q), _) in from.iter().zip(to).zip(mask).filter(|(_, m)| **m != 0) {
        let (u, v) = (f64::from(p.x) - mx, f64::from(p.y) - my);
        let (u2, v2) = (f64::from(q.x) - mx2, f64::from(q.y) - my2);
        dot += u * u2 + v * v2;
        cross += u * v2 - v * u2;
        norm += u * u + v * v;
    }
    // Spread below 0.01 px² per point: no direction to fit.
    if !(norm > 1e-4 * n) || !norm.is_finite() {
        return None;
    }
    let (a, b) = (dot / norm, cross / norm);
    let m = [a, -b, mx2 - (a * mx - b * my), b, a, my2 - (b * mx + a * my)];
    m.iter().all(|v| v.is_finite()).then_some(m)
}

/// The six coefficients of a 2×3 `CV_64F` matrix; `None` when OpenCV found nothing (an empty
/// matrix) or anything is not finite.
fn read_affine(m: &Mat) -> Option<[f64; 6]> {
    if m.rows() != 2 || m.cols() != 3 || m.typ() != opencv::core::CV_64F {
        return None;
    }
    let mut a = [0.0; 6];
    for (i, v) in a.iter_mut().enumerate() {
        *v = *m.at_2d::<f64>(i as i32 / 3, i as i32 % 3).ok()?;
    }
    a.iter().all(|v| v.is_finite()).then_some(a)
}

/// Apply the similarity `affine` to `bbox` (centre mapped, sides scaled), after checking that its
/// scale and rotation are plausible.
pub fn move_box(
    track_id: u64,
    bbox: &PixelBox,
    affine: [f64; 6],
    quality: FitQuality,
    cfg: &FlowConfig,
) -> Result<BoxMeasurement, SkipReason> {
    // A partial affine is [a, -b, tx; b, a, ty] with a = s cos θ, b = s sin θ.
    let (a, b) = (0.5 * (affine[0] + affine[4]), 0.5 * (affine[3] - affine[1]));
    let scale = a.hypot(b);
    let rotation_rad = b.atan2(a);
    let max_scale = cfg.box_max_scale_change;
    if !(scale.is_finite() && scale >= 1.0 / max_scale && scale <= max_scale)
        || rotation_rad.abs() > cfg.box_max_rotation_deg.to_radians()
    {
        return Err(SkipReason::DegenerateTransform);
    }
    let c = bbox.center();
    let (cx, cy) = map_affine(&affine, f64::from(c.x), f64::from(c.y));
    let half_w = 0.5 * scale * f64::from(bbox.width());
    let half_h = 0.5 * scale * f64::from(bbox.height());
    let moved = PixelBox {
        x_min: (cx - half_w) as f32,
        y_min: (cy - half_h) as f32,
        x_max: (cx + half_w) as f32,
        y_max: (cy + half_h) as f32,
    };
    if ![moved.x_min, moved.y_min, moved.x_max, moved.y_max].iter().all(|v| v.is_finite()) {
        return Err(SkipReason::DegenerateTransform);
    }
    Ok(BoxMeasurement { track_id, bbox: moved, affine, scale, rotation_rad, quality })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pb(x_min: f32, y_min: f32, x_max: f32, y_max: f32) -> PixelBox {
        PixelBox { x_min, y_min, x_max, y_max }
    }

    #[test]
    fn boxes_are_clipped_to_the_frame_and_bad_ones_rejected() {
        assert_eq!(clip_box(&pb(10.2, 20.7, 50.5, 60.0), 100, 100, 8.0), Ok(Rect::new(10, 20, 41, 40)));
        assert_eq!(clip_box(&pb(-20.0, 90.0, 30.0, 150.0), 100, 100, 8.0), Ok(Rect::new(0, 90, 30, 10)));
        assert_eq!(clip_box(&pb(f32::NAN, 0.0, 10.0, 10.0), 100, 100, 8.0), Err(SkipReason::InvalidBox));
        assert_eq!(clip_box(&pb(0.0, 0.0, f32::INFINITY, 10.0), 100, 100, 8.0), Err(SkipReason::InvalidBox));
        assert_eq!(clip_box(&pb(50.0, 0.0, 10.0, 10.0), 100, 100, 8.0), Err(SkipReason::InvalidBox));
        assert_eq!(clip_box(&pb(200.0, 0.0, 260.0, 50.0), 100, 100, 8.0), Err(SkipReason::OutsideFrame));
        assert_eq!(clip_box(&pb(-60.0, -60.0, -1.0, -1.0), 100, 100, 8.0), Err(SkipReason::OutsideFrame));
        assert_eq!(clip_box(&pb(10.0, 10.0, 12.0, 40.0), 100, 100, 8.0), Err(SkipReason::OutsideFrame));
    }

    #[test]
    fn corners_are_sampled_inside_an_inset_box() {
        let cfg = FlowConfig::default();
        assert_eq!(
            sampling_region(&pb(100.0, 80.0, 180.0, 160.0), 320, 240, &cfg),
            Ok(Rect::new(108, 88, 64, 64))
        );
        // Partly outside the frame: inset first, then clipped.
        assert_eq!(sampling_region(&pb(-40.0, 0.0, 60.0, 10.0), 320, 240, &cfg), Ok(Rect::new(0, 1, 50, 8)));
        assert_eq!(
            sampling_region(&pb(f32::NAN, 0.0, 60.0, 10.0), 320, 240, &cfg),
            Err(SkipReason::InvalidBox)
        );
    }

    #[test]
    fn corner_budget_follows_area_and_cap() {
        let cfg = FlowConfig::default();
        assert_eq!(corner_budget(4096.0, &cfg), 16);
        assert_eq!(corner_budget(1e6, &cfg), 60);
        assert_eq!(corner_budget(1.0, &cfg), 1);
    }

    #[test]
    fn implausible_similarities_are_rejected() {
        let cfg = FlowConfig::default();
        let q = FitQuality::default();
        let bbox = pb(10.0, 10.0, 50.0, 30.0);
        let shift = [1.0, 0.0, 2.0, 0.0, 1.0, -1.0];
        let m = move_box(7, &bbox, shift, q, &cfg).unwrap();
        assert_eq!(m.bbox, pb(12.0, 9.0, 52.0, 29.0));
        for bad in [
            [0.0; 6],                                 // singular
            [3.0, 0.0, 0.0, 0.0, 3.0, 0.0],           // scale 3
            [0.1, 0.0, 0.0, 0.0, 0.1, 0.0],           // scale 0.1
            [0.0, -1.0, 0.0, 1.0, 0.0, 0.0],          // 90° turn
            [1.0, 0.0, f64::MAX, 0.0, 1.0, f64::MAX], // overflows to infinity as f32
        ] {
            assert_eq!(move_box(7, &bbox, bad, q, &cfg), Err(SkipReason::DegenerateTransform), "{bad:?}");
        }
    }

    /// `m` applied to `p`.
    fn apply(m: &[f64; 6], p: Point2f) -> Point2f {
        let (x, y) = (f64::from(p.x), f64::from(p.y));
        Point2f::new((m[0] * x + m[1] * y + m[2]) as f32, (m[3] * x + m[4] * y + m[5]) as f32)
    }

    /// Deterministic points in an 80×80 box, and a pseudo-random sub-pixel noise.
    fn scene(n: usize, seed: u32) -> (Vec<Point2f>, impl FnMut() -> f32) {
        let mut state = seed | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let pts = (0..n).map(|_| Point2f::new(100.0 + 80.0 * next(), 80.0 + 80.0 * next())).collect();
        (pts, next)
    }

    #[test]
    fn the_consensus_fit_recovers_a_similarity_and_rejects_outliers() {
        let (a, b) = (1.02 * 0.03f64.cos(), 1.02 * 0.03f64.sin());
        let truth = [a, -b, 3.25, b, a, -1.5];
        for (n, outliers, seed) in [(16, 0, 1), (16, 5, 2), (12, 5, 3), (60, 25, 4), (7, 3, 5)] {
            let (from, mut noise) = scene(n, seed);
            let mut to: Vec<Point2f> = from.iter().map(|&p| apply(&truth, p)).collect();
            // Up to ±0.05 px of noise on each axis; the first `outliers` moved 3..8 px away.
            for (k, q) in to.iter_mut().enumerate() {
                q.x += 0.1 * (noise() - 0.5);
                q.y += 0.1 * (noise() - 0.5);
                if k < outliers {
                    q.x += 3.0 + 5.0 * noise();
                    q.y -= 3.0 + 5.0 * noise();
                }
            }
            let mut mask = vec![0u8; n];
            let m = fit_partial_affine(&from, &to, 1.0, &mut mask).expect("fitted");
            let expected: Vec<u8> = (0..n).map(|k| u8::from(k >= outliers)).collect();
            assert_eq!(mask, expected, "n {n}, {outliers} outliers");
            for p in [Point2f::new(100.0, 80.0), Point2f::new(180.0, 160.0), Point2f::new(140.0, 120.0)] {
                let (got, want) = (apply(&m, p), apply(&truth, p));
                assert!((got.x - want.x).hypot(got.y - want.y) < 0.1, "n {n}: {got:?} vs {want:?}");
            }
            // The same inliers as OpenCV's RANSAC, the same least-squares fit within 1e-4 px.
            let (f, t) = (Vector::from_slice(&from), Vector::from_slice(&to));
            let mut cv_mask = Vector::<u8>::new();
            let cv = calib3d::estimate_affine_partial_2d(
                &f,
                &t,
                &mut cv_mask,
                calib3d::RANSAC,
                1.0,
                2000,
                0.99,
                10,
            )
            .unwrap();
            let cv = read_affine(&cv).unwrap();
            assert_eq!(cv_mask.to_vec(), expected);
            for p in [Point2f::new(100.0, 80.0), Point2f::new(180.0, 160.0)] {
                let (got, want) = (apply(&m, p), apply(&cv, p));
                assert!((got.x - want.x).hypot(got.y - want.y) < 1e-4, "n {n}: {got:?} vs OpenCV {want:?}");
            }
        }
    }

    #[test]
    fn degenerate_point_sets_give_no_fit_and_never_panic() {
        let p = Point2f::new(120.0, 100.0);
        let q = Point2f::new(121.0, 100.0);
        let nan = Point2f::new(f32::NAN, 1.0);
        let inf = Point2f::new(f32::INFINITY, 1.0);
        let mut mask = [7u8; 6];
        assert_eq!(fit_partial_affine(&[], &[], 1.0, &mut mask[..0]), None);
        assert_eq!(fit_partial_affine(&[p], &[q], 1.0, &mut mask[..1]), None);
        assert_eq!(fit_partial_affine(&[p; 5], &[q; 5], 1.0, &mut mask[..5]), None);
        assert_eq!(fit_partial_affine(&[nan; 5], &[nan; 5], 1.0, &mut mask[..5]), None);
        assert_eq!(fit_partial_affine(&[inf; 5], &[q; 5], 1.0, &mut mask[..5]), None);
        assert_eq!(mask[..5], [0; 5]);
        assert_eq!(fit_partial_affine(&[p, q], &[p, q], f64::NAN, &mut mask[..2]), None);
        // Non-finite points among good ones are outliers, the rest still fit.
        let from = [p, q, Point2f::new(130.0, 90.0), nan, Point2f::new(110.0, 120.0), inf];
        let to: Vec<Point2f> = from.iter().map(|p| Point2f::new(p.x + 2.0, p.y - 1.0)).collect();
        let m = fit_partial_affine(&from, &to, 1.0, &mut mask).expect("fitted");
        assert_eq!(mask, [1, 1, 1, 0, 1, 0]);
        assert!((m[2] - 2.0).abs() < 1e-9 && (m[5] + 1.0).abs() < 1e-9 && (m[0] - 1.0).abs() < 1e-9, "{m:?}");
    }
}

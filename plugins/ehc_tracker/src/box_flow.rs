//! One box: Shi-Tomasi corners inside it, then a RANSAC similarity from their tracked positions.
//!
//! Corners are found on the box's region of interest only (a full-frame `goodFeaturesToTrack`
//! costs ~20 ms at 1280×720), less an inset of `corner_box_inset` on each side (corners on the
//! outline straddle the background), as many as `corners_per_1000_px2` of that region asks for,
//! capped at `max_corners_per_box`, on the Lucas-Kanade pyramid's level `corner_level`
//! (default 1, half resolution: a quarter of the pixels to score, and corners at the scale the
//! coarse LK levels see; Lucas-Kanade then tracks them at full resolution). After Lucas-Kanade and the forward-backward check (in
//! [`crate::tracker`]), `estimateAffinePartial2D` fits rotation, uniform scale and translation
//! by RANSAC, refined on the inliers; the fit must be finite, well supported and plausible
//! (scale and rotation within limits) or the box is skipped, so a bad fit never reaches a track.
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

/// Fit the similarity from `from` (previous frame) to `to` (this frame) and move `bbox` with it.
///
/// `points_sampled` is only reported. `inliers` is scratch. The moved box must overlap the
/// `width`×`height` frame by at least `box_min_side_px` on both axes.
#[allow(clippy::too_many_arguments)]
pub fn fit_box(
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
    if tracked < cfg.box_min_inliers.max(2) {
        return Err(SkipReason::TooFewTracked);
    }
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
    let affine = read_affine(&m).ok_or(SkipReason::FitFailed)?;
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
}

//! The background: a fixed grid of points outside every box, and the homography of their flow.
//!
//! A grid costs nothing to sample (no corner detection on the full frame); points on untextured
//! ground are dropped by Lucas-Kanade's minimum-eigenvalue test and by the forward-backward check,
//! and the rest are fitted by `findHomography` with RANSAC. The homography maps the previous
//! frame's pixels to this frame's: the camera-motion matrix the Kalman filter warps its tracks by.
//! It must be finite, keep the frame's corners in front of the camera, keep the mapped frame
//! convex, and change the frame's area by at most `background_max_scale_change²`; otherwise the
//! background is skipped for this frame.
use ehc_core::messages::PixelBox;
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;

use crate::config::FlowConfig;
use crate::measurement::{CameraMotion, FitQuality, SkipReason, map_homography};

/// Append the grid points of a `width`×`height` frame that are at least
/// `background_box_margin_px` away from every box in `boxes` to `out`; returns how many.
///
/// The grid is `background_grid_cols × background_grid_rows`; when boxes cover so much of the
/// frame that fewer than twice `background_min_inliers` points are left, it is sampled again
/// twice as densely on each axis (at most twice), so a crowded frame still has a background.
pub fn sample_grid(size: (u32, u32), boxes: &[PixelBox], cfg: &FlowConfig, out: &mut Vector<Point2f>) -> u32 {
    let start = out.len();
    let wanted = 2 * cfg.background_min_inliers;
    let mut added = 0;
    for density in [1, 2, 4] {
        // Keep the points before `start`: truncate what the sparser grid added.
        while out.len() > start {
            let _ = out.remove(out.len() - 1);
        }
        added = sample_grid_at(size, boxes, cfg, density, out);
        if added >= wanted {
            break;
        }
    }
    added
}

fn sample_grid_at(
    (width, height): (u32, u32),
    boxes: &[PixelBox],
    cfg: &FlowConfig,
    density: u32,
    out: &mut Vector<Point2f>,
) -> u32 {
    let (cols, rows) = (cfg.background_grid_cols * density, cfg.background_grid_rows * density);
    let margin = cfg.background_box_margin_px;
    let (step_x, step_y) = (width as f32 / cols.max(1) as f32, height as f32 / rows.max(1) as f32);
    let mut added = 0;
    for r in 0..rows {
        let y = (r as f32 + 0.5) * step_y;
        for c in 0..cols {
            let x = (c as f32 + 0.5) * step_x;
            // NaN boxes compare false everywhere, so they exclude nothing.
            let in_a_box = boxes.iter().any(|b| {
                x >= b.x_min - margin
                    && x <= b.x_max + margin
                    && y >= b.y_min - margin
                    && y <= b.y_max + margin
            });
            if !in_a_box {
                out.push(Point2f::new(x, y));
                added += 1;
            }
        }
    }
    added
}

/// Fit the homography from `from` (previous frame) to `to` (this frame) and check it against a
/// `width`×`height` frame. `points_sampled` is only reported; `inliers` is scratch.
pub fn fit_homography(
    from: &Vector<Point2f>,
    to: &Vector<Point2f>,
    points_sampled: u32,
    (width, height): (u32, u32),
    cfg: &FlowConfig,
    inliers: &mut Vector<u8>,
) -> Result<CameraMotion, SkipReason> {
    let tracked = from.len() as u32;
    if tracked < cfg.background_min_inliers.max(4) {
        return Err(SkipReason::TooFewTracked);
    }
    let h = calib3d::find_homography(from, to, inliers, calib3d::RANSAC, cfg.background_ransac_threshold_px)
        .map_err(|_| SkipReason::FitFailed)?;
    let homography = read_homography(&h).ok_or(SkipReason::FitFailed)?;
    let quality = FitQuality::from_mask(points_sampled, tracked, inliers.iter());
    if quality.inliers < cfg.background_min_inliers || quality.inlier_ratio < cfg.background_min_inlier_ratio
    {
        return Err(SkipReason::FitFailed);
    }
    check_homography(&homography, width, height, cfg.background_max_scale_change)?;
    Ok(CameraMotion { homography, quality })
}

/// The nine coefficients of a 3×3 `CV_64F` matrix scaled so that `h[8] == 1`; `None` when OpenCV
/// found nothing (an empty matrix), `h[8]` is ~0 or anything is not finite.
fn read_homography(m: &Mat) -> Option<[f64; 9]> {
    if m.rows() != 3 || m.cols() != 3 || m.typ() != opencv::core::CV_64F {
        return None;
    }
    let mut h = [0.0; 9];
    for (i, v) in h.iter_mut().enumerate() {
        *v = *m.at_2d::<f64>(i as i32 / 3, i as i32 % 3).ok()?;
    }
    if !h[8].is_finite() || h[8].abs() < 1e-12 {
        return None;
    }
    let s = h[8];
    h.iter_mut().for_each(|v| *v /= s);
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Reject homographies that send a frame corner to infinity or behind the camera, fold the frame
/// (non-convex image) or change its area by more than `max_scale²`.
pub fn check_homography(h: &[f64; 9], width: u32, height: u32, max_scale: f64) -> Result<(), SkipReason> {
    let (w, ht) = (f64::from(width), f64::from(height));
    let corners = [(0.0, 0.0), (w, 0.0), (w, ht), (0.0, ht)];
    let mut mapped = [(0.0, 0.0); 4];
    for (m, &(x, y)) in mapped.iter_mut().zip(&corners) {
        // h[8] == 1, so w = 1 at the origin: a corner with w ≤ 0 went behind the camera.
        if h[6] * x + h[7] * y + h[8] <= 1e-3 {
            return Err(SkipReason::DegenerateTransform);
        }
        *m = map_homography(h, x, y).ok_or(SkipReason::DegenerateTransform)?;
    }
    // Convex and not mirrored: every turn has the same (positive, in image axes) sign.
    let mut area2 = 0.0;
    for i in 0..4 {
        let (a, b, c) = (mapped[i], mapped[(i + 1) % 4], mapped[(i + 2) % 4]);
        let turn = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
        // NaN turns fail too.
        if turn.is_nan() || turn <= 0.0 {
            return Err(SkipReason::DegenerateTransform);
        }
        area2 += a.0 * b.1 - b.0 * a.1;
    }
    let ratio = 0.5 * area2 / (w * ht);
    let max_ratio = max_scale * max_scale;
    if !(ratio.is_finite() && ratio >= 1.0 / max_ratio && ratio <= max_ratio) {
        return Err(SkipReason::DegenerateTransform);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_skips_points_near_boxes() {
        let cfg = FlowConfig {
            background_grid_cols: 4,
            background_grid_rows: 2,
            background_min_inliers: 3,
            ..FlowConfig::default()
        };
        let mut out = Vector::new();
        // Points at x = 12.5, 37.5, 62.5, 87.5 and y = 25, 75; the box covers (12.5, 25) only.
        let b = PixelBox { x_min: 5.0, y_min: 20.0, x_max: 15.0, y_max: 30.0 };
        let nan = PixelBox { x_min: f32::NAN, ..b };
        assert_eq!(sample_grid((100, 100), &[b, nan], &cfg, &mut out), 7);
        assert!(!out.iter().any(|p| p.x == 12.5 && p.y == 25.0));
        assert_eq!(sample_grid((100, 100), &[], &cfg, &mut out), 8);
        assert_eq!(out.len(), 15);
    }

    #[test]
    fn a_crowded_frame_gets_a_denser_grid() {
        // 4×2 grid, 12 inliers needed: its 8 points are too few (< 24), the 8×4 grid's 32 do.
        let cfg = FlowConfig { background_grid_cols: 4, background_grid_rows: 2, ..FlowConfig::default() };
        let mut out = Vector::from_slice(&[Point2f::new(1.0, 1.0)]);
        assert_eq!(sample_grid((100, 100), &[], &cfg, &mut out), 32);
        assert_eq!(out.len(), 33, "the points before are kept");
        assert_eq!(out.get(0).unwrap(), Point2f::new(1.0, 1.0));
        // A box over the left half (with its 8 px margin): the 8×4 grid keeps 16 < 24, the 16×8 one 64.
        let left = PixelBox { x_min: -10.0, y_min: -10.0, x_max: 45.0, y_max: 110.0 };
        let mut out = Vector::new();
        assert_eq!(sample_grid((100, 100), &[left], &cfg, &mut out), 64);
    }

    #[test]
    fn implausible_homographies_are_rejected() {
        let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(check_homography(&identity, 640, 480, 1.25), Ok(()));
        let shift = [1.0, 0.0, 30.0, 0.0, 1.0, -12.0, 0.0, 0.0, 1.0];
        assert_eq!(check_homography(&shift, 640, 480, 1.25), Ok(()));
        for bad in [
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],   // singular
            [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0],   // area × 4
            [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],  // mirrored
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -0.01, 0.0, 1.0], // horizon inside the frame
            [1.0, 0.0, f64::NAN, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        ] {
            assert_eq!(
                check_homography(&bad, 640, 480, 1.25),
                Err(SkipReason::DegenerateTransform),
                "{bad:?}"
            );
        }
    }
}

//! The flow step on synthetic scenes with known motion, and on degenerate inputs.
mod common;

use common::{composite, rect_mask, similarity, texture, to_grey, to_rgb, view, warp};
use ehc_core::messages::PixelBox;
use ehc_tracker::box_flow::fit_box;
use ehc_tracker::{FlowConfig, FlowResult, FlowTracker, GreyOrRgbImage, SkipReason};
use opencv::core::{Point2f, Rect, Vector};

const W: u32 = 320;
const H: u32 = 240;

fn grey(data: &[u8]) -> GreyOrRgbImage<'_> {
    GreyOrRgbImage::Grey { width: W, height: H, data }
}

fn pb(x_min: f32, y_min: f32, x_max: f32, y_max: f32) -> PixelBox {
    PixelBox { x_min, y_min, x_max, y_max }
}

const BOX: PixelBox = PixelBox { x_min: 100.0, y_min: 80.0, x_max: 180.0, y_max: 160.0 };

fn corners(b: &PixelBox) -> [(f64, f64); 4] {
    let (x0, y0, x1, y1) = (f64::from(b.x_min), f64::from(b.y_min), f64::from(b.x_max), f64::from(b.y_max));
    [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
}

fn map(m: &[f64; 6], (x, y): (f64, f64)) -> (f64, f64) {
    (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5])
}

fn dist((ax, ay): (f64, f64), (bx, by): (f64, f64)) -> f64 {
    (ax - bx).hypot(ay - by)
}

/// Track `boxes` from `f0` to `f1` with the default configuration.
fn track_pair(f0: &[u8], f1: &[u8], boxes: &[(u64, PixelBox)]) -> FlowResult {
    let mut t = FlowTracker::new(FlowConfig::default());
    let first = t.track(&grey(f0), boxes);
    assert_eq!(first.background, Err(SkipReason::NoPreviousFrame));
    assert!(first.skipped.iter().all(|s| s.reason == SkipReason::NoPreviousFrame));
    t.track(&grey(f1), boxes)
}

#[test]
fn a_subpixel_shift_is_recovered_within_a_tenth_of_a_pixel() {
    let tex = texture(W as i32, H as i32, 1, 2.0);
    let truth = [1.0, 0.0, 3.25, 0.0, 1.0, -1.5];
    let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, truth)));
    let r = track_pair(&f0, &f1, &[(7, BOX)]);
    let m = r.measurement(7).expect("box measured");
    for c in corners(&BOX) {
        let err = dist(m.map_point(c.0, c.1), map(&truth, c));
        assert!(err < 0.1, "corner {c:?} off by {err} px; {m:?}");
    }
    for (got, want) in corners(&m.bbox).iter().zip(corners(&BOX).map(|c| map(&truth, c))) {
        assert!(dist(*got, want) < 0.1, "box corner {got:?} vs {want:?}");
    }
    assert!(m.quality.inliers >= 10 && m.quality.inlier_ratio > 0.9, "{:?}", m.quality);
    // The whole image moved, so the background says the same.
    let bg = r.background.expect("background measured");
    let p = bg.map_point(40.0, 200.0).unwrap();
    assert!(dist(p, (43.25, 198.5)) < 0.1, "{p:?}");
}

#[test]
fn a_small_rotation_and_scale_of_the_box_is_recovered_at_its_corners() {
    let tex = texture(W as i32, H as i32, 2, 2.0);
    let c = BOX.center();
    let truth = similarity(f64::from(c.x), f64::from(c.y), 2.0, 1.03, (1.5, -0.75));
    let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, truth)));
    let r = track_pair(&f0, &f1, &[(3, BOX)]);
    let m = r.measurement(3).expect("box measured");
    for c in corners(&BOX) {
        let err = dist(m.map_point(c.0, c.1), map(&truth, c));
        assert!(err < 0.1, "corner {c:?} off by {err} px; {m:?}");
    }
    assert!((m.scale - 1.03).abs() < 1e-3, "scale {}", m.scale);
    assert!((m.rotation_rad.to_degrees() - 2.0).abs() < 0.05, "rotation {}", m.rotation_rad.to_degrees());
    // The reported box: centre moved, sides scaled, not turned.
    let centre = map(&truth, (f64::from(c.x), f64::from(c.y)));
    let got = m.bbox.center();
    assert!(dist((f64::from(got.x), f64::from(got.y)), centre) < 0.05);
    assert!((m.bbox.width() - 80.0 * 1.03).abs() < 0.1 && (m.bbox.height() - 80.0 * 1.03).abs() < 0.1);
}

#[test]
fn the_background_homography_recovers_a_camera_rotation_and_translation() {
    // A view cut from a larger scene, so that the frame's edges move truly too.
    let big = texture(W as i32 + 40, H as i32 + 40, 3, 2.0);
    let truth = similarity(160.0, 120.0, 1.0, 1.0, (-4.5, 2.25));
    let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let f0 = to_grey(&view(&big, identity, 20, W as i32, H as i32));
    let f1 = to_grey(&view(&big, truth, 20, W as i32, H as i32));
    let r = track_pair(&f0, &f1, &[(1, pb(20.0, 20.0, 100.0, 100.0))]);
    let bg = r.background.expect("background measured");
    // The 8×5 grid less the 6 points near the box: 34, and nearly all of them inliers.
    assert!(bg.quality.inliers >= 30, "{:?}", bg.quality);
    for p in [(40.0, 40.0), (280.0, 40.0), (280.0, 200.0), (40.0, 200.0), (160.0, 120.0)] {
        let err = dist(bg.map_point(p.0, p.1).unwrap(), map(&truth, p));
        println!("{p:?} off by {err:.4} px");
        assert!(err < 0.1, "{p:?} off by {err} px; {bg:?}");
    }
    let h = r.homography().unwrap();
    assert_eq!(h[8], 1.0);
}

#[test]
fn an_object_moving_against_the_background_is_told_apart_from_the_camera() {
    let (w, h) = (W as i32, H as i32);
    let (bg, fg) = (texture(w, h, 4, 2.0), texture(w, h, 5, 2.0));
    let mask = rect_mask(w, h, Rect::new(100, 80, 80, 80));
    let camera = [1.0, 0.0, 2.5, 0.0, 1.0, 0.0];
    // The object moves with the camera and by itself, (-4.25, 3.5) px.
    let total = [1.0, 0.0, 2.5 - 4.25, 0.0, 1.0, 3.5];
    let f0 = to_grey(&composite(&bg, &fg, &mask));
    let f1 = to_grey(&composite(&warp(&bg, camera), &warp(&fg, total), &warp(&mask, total)));
    let r = track_pair(&f0, &f1, &[(9, BOX)]);
    let m = r.measurement(9).expect("object measured");
    for (got, want) in corners(&m.bbox).iter().zip(corners(&BOX).map(|c| map(&total, c))) {
        assert!(dist(*got, want) < 0.1, "box corner {got:?} vs {want:?}; {m:?}");
    }
    let cam = r.background.expect("background measured");
    for p in [(40.0, 40.0), (280.0, 200.0), (260.0, 60.0)] {
        let err = dist(cam.map_point(p.0, p.1).unwrap(), map(&camera, p));
        assert!(err < 0.1, "{p:?} off by {err} px");
    }
}

#[test]
fn rgb_and_grey_frames_give_the_same_measurements() {
    let tex = texture(W as i32, H as i32, 6, 2.0);
    let moved = warp(&tex, [1.0, 0.0, -2.0, 0.0, 1.0, 1.25]);
    let boxes = [(1, BOX), (2, pb(200.0, 30.0, 280.0, 110.0))];
    let from_grey = track_pair(&to_grey(&tex), &to_grey(&moved), &boxes);
    let mut t = FlowTracker::new(FlowConfig::default());
    let (a, b) = (to_rgb(&tex), to_rgb(&moved));
    t.track(&GreyOrRgbImage::Rgb { width: W, height: H, data: &a }, &boxes);
    let from_rgb = t.track(&GreyOrRgbImage::Rgb { width: W, height: H, data: &b }, &boxes);
    assert_eq!(from_grey, from_rgb);
    assert_eq!(from_grey.measurements.len(), 2);
}

#[test]
fn colour_frames_converted_into_the_pyramid_give_opencvs_conversion_results_exactly() {
    // R, G and B from three textures moved alike: every weight of the conversion matters.
    let shift = [1.0, 0.0, 1.75, 0.0, 1.0, -0.5];
    let planes = [11u64, 12, 13].map(|seed| texture(W as i32, H as i32, seed, 2.0));
    let frame = |moved: bool| -> Vec<u8> {
        let g: Vec<Vec<u8>> =
            planes.iter().map(|p| to_grey(&if moved { warp(p, shift) } else { p.clone() })).collect();
        (0..g[0].len()).flat_map(|i| [g[0][i], g[1][i], g[2][i]]).collect()
    };
    let (a, b) = (frame(false), frame(true));
    let boxes = [(1, BOX), (2, pb(200.0, 30.0, 280.0, 110.0))];
    let mut direct = FlowTracker::new(FlowConfig::default());
    let mut opencv = FlowTracker::new(FlowConfig::default()).with_opencv_grey_conversion();
    for data in [&a, &b, &a] {
        let f = GreyOrRgbImage::Rgb { width: W, height: H, data };
        assert_eq!(direct.track(&f, &boxes), opencv.track(&f, &boxes));
    }
    assert_eq!(
        direct.track(&GreyOrRgbImage::Rgb { width: W, height: H, data: &b }, &boxes).measurements.len(),
        2
    );
}

#[test]
fn empty_tiny_and_malformed_frames_skip_everything_without_panicking() {
    let mut t = FlowTracker::new(FlowConfig::default());
    let boxes = [(1, BOX)];
    let cases = [
        GreyOrRgbImage::Grey { width: 0, height: 0, data: &[] },
        GreyOrRgbImage::Rgb { width: 0, height: 0, data: &[] },
        GreyOrRgbImage::Grey { width: 1, height: 1, data: &[7] },
        GreyOrRgbImage::Rgb { width: 1, height: 1, data: &[1, 2, 3] },
        GreyOrRgbImage::Grey { width: 320, height: 240, data: &[0; 100] },
        GreyOrRgbImage::Grey { width: u32::MAX, height: u32::MAX, data: &[0; 4] },
    ];
    for frame in cases {
        for _ in 0..2 {
            let r = t.track(&frame, &boxes);
            assert_eq!(r.background, Err(SkipReason::InvalidFrame), "{frame:?}");
            assert_eq!(r.skipped.len(), 1);
            assert_eq!(r.skipped[0].reason, SkipReason::InvalidFrame);
            assert!(r.measurements.is_empty());
        }
    }
    // A valid frame after an invalid one has nothing to track from.
    let f = to_grey(&texture(W as i32, H as i32, 7, 2.0));
    assert_eq!(t.track(&grey(&f), &boxes).background, Err(SkipReason::NoPreviousFrame));
    assert!(t.track(&grey(&f), &boxes).measurement(1).is_some());
    // So does a frame of another size.
    let small = vec![100u8; 64 * 48];
    let r = t.track(&GreyOrRgbImage::Grey { width: 64, height: 48, data: &small }, &boxes);
    assert_eq!(r.background, Err(SkipReason::NoPreviousFrame));
}

#[test]
fn bad_boxes_are_skipped_and_do_not_disturb_good_ones() {
    let tex = texture(W as i32, H as i32, 8, 2.0);
    let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, [1.0, 0.0, 1.0, 0.0, 1.0, 1.0])));
    let boxes = [
        (1, pb(f32::NAN, 10.0, 50.0, 50.0)),
        (2, pb(10.0, 10.0, f32::INFINITY, 50.0)),
        (3, pb(60.0, 60.0, 20.0, 90.0)),     // inverted
        (4, pb(400.0, 300.0, 480.0, 380.0)), // outside the frame
        (5, pb(-90.0, -90.0, -10.0, -10.0)),
        (6, pb(50.0, 50.0, 53.0, 120.0)), // 3 px wide
        (7, BOX),
        (8, pb(-1e30, -1e30, 1e30, 1e30)), // finite but absurd: clipped to the frame, no panic
    ];
    let r = track_pair(&f0, &f1, &boxes);
    let reasons: Vec<_> = (1..=6).map(|id| r.skip_reason(id)).collect();
    use SkipReason::*;
    assert_eq!(
        reasons,
        [
            Some(InvalidBox),
            Some(InvalidBox),
            Some(InvalidBox),
            Some(OutsideFrame),
            Some(OutsideFrame),
            Some(OutsideFrame)
        ]
    );
    let m = r.measurement(7).expect("good box measured");
    assert!((m.bbox.x_min - 101.0).abs() < 0.1 && (m.bbox.y_min - 81.0).abs() < 0.1, "{m:?}");
    assert_eq!(r.measurements.len() + r.skipped.len(), boxes.len());
    // Box 8 covers the whole frame, so no background point is left.
    assert_eq!(r.background, Err(SkipReason::TooFewPoints));
}

#[test]
fn a_uniform_image_has_no_corners_and_no_background() {
    let f = vec![128u8; (W * H) as usize];
    let r = track_pair(&f, &f, &[(1, BOX)]);
    assert_eq!(r.skip_reason(1), Some(SkipReason::TooFewPoints));
    assert_eq!(r.background, Err(SkipReason::TooFewTracked));
}

#[test]
fn a_single_dot_gives_too_few_points() {
    let mut f = vec![128u8; (W * H) as usize];
    for y in 119..122 {
        for x in 139..142 {
            f[y * W as usize + x] = 255;
        }
    }
    let r = track_pair(&f, &f, &[(1, BOX)]);
    assert_eq!(r.skip_reason(1), Some(SkipReason::TooFewPoints));
}

#[test]
fn fits_on_one_point_or_coincident_points_are_skipped() {
    let cfg = FlowConfig { box_min_inliers: 2, box_min_inlier_ratio: 0.0, ..FlowConfig::default() };
    let mut inliers = Vector::new();
    let one = Vector::from_slice(&[Point2f::new(120.0, 100.0)]);
    let r = fit_box(1, &BOX, &one, &one, 1, (W, H), &cfg, &mut inliers);
    assert_eq!(r, Err(SkipReason::TooFewTracked));
    let same = Vector::from_slice(&[Point2f::new(120.0, 100.0); 5]);
    let moved = Vector::from_slice(&[Point2f::new(121.0, 100.0); 5]);
    let r = fit_box(1, &BOX, &same, &moved, 5, (W, H), &cfg, &mut inliers);
    assert!(r.is_err(), "{r:?}");
    let nan = Vector::from_slice(&[Point2f::new(f32::NAN, 1.0); 5]);
    assert!(fit_box(1, &BOX, &nan, &nan, 5, (W, H), &cfg, &mut inliers).is_err());
}

#[test]
fn points_leaving_the_frame_skip_the_box() {
    let tex = texture(W as i32, H as i32, 9, 2.0);
    let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, [1.0, 0.0, 45.0, 0.0, 1.0, 0.0])));
    let r = track_pair(&f0, &f1, &[(1, pb(270.0, 60.0, 318.0, 140.0))]);
    let reason = r.skip_reason(1);
    assert!(matches!(reason, Some(SkipReason::TooFewTracked | SkipReason::LeftFrame)), "{r:?}");
}

#[test]
fn a_wild_scale_change_is_never_reported() {
    let tex = texture(W as i32, H as i32, 10, 2.0);
    let c = BOX.center();
    let zoom = similarity(f64::from(c.x), f64::from(c.y), 0.0, 1.6, (0.0, 0.0));
    let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, zoom)));
    let r = track_pair(&f0, &f1, &[(1, BOX)]);
    assert!(r.measurement(1).is_none(), "{r:?}");
    assert!(r.background.is_err(), "{:?}", r.background);
}

#[test]
fn derivatives_computed_only_where_lucas_kanade_reads_them_give_opencvs_results_exactly() {
    // Against the reference that has OpenCV compute every derivative of every level: the same
    // scenes, boxes in the middle, at the edges, partly outside, leaving the frame.
    let tex = texture(W as i32 + 80, H as i32 + 80, 21, 2.0);
    let boxes = [
        (1, BOX),
        (2, pb(0.0, 0.0, 60.0, 50.0)),
        (3, pb(250.0, 180.0, 330.0, 250.0)),
        (4, pb(-20.0, 100.0, 40.0, 170.0)),
        (5, pb(200.0, 20.0, 300.0, 90.0)),
    ];
    let steps = [
        similarity(160.0, 120.0, 0.0, 1.0, (1.7, -0.9)),
        similarity(160.0, 120.0, 1.5, 1.02, (-3.25, 2.0)),
        similarity(160.0, 120.0, 0.0, 1.0, (30.0, 12.0)),
    ];
    let mut views = vec![to_grey(&view(&tex, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], 40, W as i32, H as i32))];
    views.extend(steps.iter().map(|m| to_grey(&view(&tex, *m, 40, W as i32, H as i32))));
    for cfg in
        [FlowConfig::default(), FlowConfig { lk_window_px: 15, corner_level: 0, ..FlowConfig::default() }]
    {
        // Windows shared and reused from the last frame (the default), and one by one.
        let mut patch = FlowTracker::new(cfg.clone());
        let mut separate = FlowTracker::new(cfg.clone()).with_separate_derivative_windows();
        let mut full = FlowTracker::new(cfg).with_full_frame_derivatives();
        let mut measured = 0;
        // Forth and back, so that kept corners are tracked on over several frames.
        for v in views.iter().chain(views.iter().rev()) {
            let (a, b) = (patch.track(&grey(v), &boxes), full.track(&grey(v), &boxes));
            assert_eq!(a, b);
            assert_eq!(separate.track(&grey(v), &boxes), b);
            measured += a.measurements.len();
        }
        // Kept corners were tracked on (their windows reused from the last backward pass).
        let steps = (2 * views.len() - 1) * boxes.len();
        assert!(patch.corner_detections() < steps as u64, "{} detections", patch.corner_detections());
        println!("{} detections in {steps} box steps", patch.corner_detections());
        assert!(measured >= 6, "the scenes should measure boxes, measured {measured}");
    }
}

/// The configuration before the speed tuning (OpenCV's LK defaults, 5 corners per 1000 px²,
/// full-resolution corners, a 12×7 background grid).
fn untuned() -> FlowConfig {
    FlowConfig {
        corners_per_1000_px2: 5.0,
        corner_level: 0,
        lk_window_px: 15,
        lk_max_level: 3,
        lk_max_iterations: 30,
        lk_epsilon_px: 0.01,
        background_grid_cols: 12,
        background_grid_rows: 7,
        ..FlowConfig::default()
    }
}

#[test]
fn the_tuned_defaults_recover_shift_and_similarity_within_a_tenth_of_a_pixel() {
    // Worst box-corner and background error over six seeded scenes each shifted by up to 5.4 px
    // and turned by up to 2° with up to 3% scale (the range of the tests above), for the
    // defaults and the untuned configuration (printed: `-- --nocapture`). Measured when tuning:
    // untuned 0.081 px; 16 corners per 80×80 box (the default, 4 per 1000 px²) 0.094 px; 12
    // corners 0.105 px, which is why the default is not lower; 24 corners 0.078 px.
    let mut worst = Vec::new();
    let variants = [
        ("defaults", FlowConfig::default(), false),
        ("untuned", untuned(), false),
        ("defaults with OpenCV's RANSAC box fit", FlowConfig::default(), true),
    ];
    for (name, cfg, opencv_fit) in variants {
        let (mut box_err, mut bg_err) = (0.0f64, 0.0f64);
        for seed in 30..36u64 {
            let tex = texture(W as i32, H as i32, seed, 2.0);
            let c = BOX.center();
            let k = seed as f64 - 30.0;
            for truth in [
                [1.0, 0.0, 0.37 + k, 0.0, 1.0, -1.61 + 0.5 * k],
                similarity(f64::from(c.x), f64::from(c.y), 0.4 * k, 1.0 + 0.006 * k, (1.2, -0.4 * k)),
            ] {
                let (f0, f1) = (to_grey(&tex), to_grey(&warp(&tex, truth)));
                let mut t = FlowTracker::new(cfg.clone());
                if opencv_fit {
                    t = t.with_opencv_box_fit();
                }
                t.track(&grey(&f0), &[(1, BOX)]);
                let r = t.track(&grey(&f1), &[(1, BOX)]);
                let m = r.measurement(1).expect("measured");
                for p in corners(&BOX) {
                    box_err = box_err.max(dist(m.map_point(p.0, p.1), map(&truth, p)));
                }
                if let Ok(bg) = r.background {
                    for p in [(40.0, 40.0), (280.0, 200.0)] {
                        bg_err = bg_err.max(dist(bg.map_point(p.0, p.1).unwrap(), map(&truth, p)));
                    }
                }
            }
        }
        println!("{name}: worst box corner error {box_err:.4} px, worst background error {bg_err:.4} px");
        worst.push(box_err.max(bg_err));
    }
    assert!(worst[0] < 0.1, "tuned defaults off by {} px", worst[0]);
}

//! Corners kept from frame to frame (KLT practice): reused while nothing changes, re-detected
//! when they thin out, age, or the box is re-initialised; forgotten with their track.
mod common;

use common::{texture, to_grey, view};
use ehc_core::messages::PixelBox;
use ehc_tracker::{FlowConfig, FlowTracker, GreyOrRgbImage, SkipReason};

const W: i32 = 320;
const H: i32 = 240;
const STEP: (f32, f32) = (1.5, -0.75);
const BOX: PixelBox = PixelBox { x_min: 100.0, y_min: 80.0, x_max: 180.0, y_max: 160.0 };

/// `n` frames of a texture moving by `STEP` per frame.
fn frames(seed: u64, n: usize) -> Vec<Vec<u8>> {
    let big = texture(W + 80, H + 80, seed, 2.0);
    (0..n)
        .map(|k| {
            let (dx, dy) = (f64::from(STEP.0) * k as f64, f64::from(STEP.1) * k as f64);
            to_grey(&view(&big, [1.0, 0.0, dx, 0.0, 1.0, dy], 40, W, H))
        })
        .collect()
}

fn grey(data: &[u8]) -> GreyOrRgbImage<'_> {
    GreyOrRgbImage::Grey { width: W as u32, height: H as u32, data }
}

/// `b` moved by `k` steps and by `(dx, dy)`.
fn moved(b: PixelBox, k: usize, (dx, dy): (f32, f32)) -> PixelBox {
    let (x, y) = (STEP.0 * k as f32 + dx, STEP.1 * k as f32 + dy);
    PixelBox { x_min: b.x_min + x, y_min: b.y_min + y, x_max: b.x_max + x, y_max: b.y_max + y }
}

#[test]
fn corners_are_kept_and_tracked_on_while_nothing_changes() {
    let f = frames(40, 6);
    let mut t = FlowTracker::new(FlowConfig::default());
    assert_eq!(t.track(&grey(&f[0]), &[(7, BOX)]).skip_reason(7), Some(SkipReason::NoPreviousFrame));
    assert_eq!((t.corner_detections(), t.tracks_with_kept_corners()), (0, 0));
    let mut before: Vec<opencv::core::Point2f> = Vec::new();
    for (k, frame) in f.iter().enumerate().skip(1) {
        let r = t.track(&grey(frame), &[(7, moved(BOX, k - 1, (0.0, 0.0)))]);
        let m = r.measurement(7).expect("measured");
        let want = moved(BOX, k, (0.0, 0.0));
        assert!((m.bbox.x_min - want.x_min).abs() < 0.1 && (m.bbox.y_max - want.y_max).abs() < 0.1, "{m:?}");
        // One detection, on the first flow step; the same corners tracked on since.
        assert_eq!(t.corner_detections(), 1, "frame {k}");
        let (points, age) = t.kept_corners(7).expect("corners kept");
        assert_eq!(age, k as u32);
        assert!(points.len() >= 10, "{} corners", points.len());
        if k > 1 {
            // Every corner now is one of the last frame's, moved by one step.
            assert_eq!(points.len(), before.len(), "the rigid scene loses no corner");
            for (p, q) in before.iter().zip(points) {
                let (ex, ey) = (q.x - p.x - STEP.0, q.y - p.y - STEP.1);
                assert!(ex.hypot(ey) < 0.1, "{p:?} -> {q:?}");
            }
        }
        before = points.to_vec();
    }
}

#[test]
fn a_reinitialised_box_gets_new_corners() {
    let f = frames(41, 4);
    let mut t = FlowTracker::new(FlowConfig::default());
    t.track(&grey(&f[0]), &[(7, BOX)]);
    t.track(&grey(&f[1]), &[(7, BOX)]);
    assert_eq!(t.corner_detections(), 1);
    // A detection's correction within 10% of the box's side keeps the corners...
    t.track(&grey(&f[2]), &[(7, moved(BOX, 1, (3.0, -2.0)))]);
    assert_eq!(t.corner_detections(), 1);
    assert_eq!(t.kept_corners(7).unwrap().1, 2);
    // ...a jump of 20 px (a quarter of the side) from where flow put the box does not.
    let r = t.track(&grey(&f[3]), &[(7, moved(BOX, 2, (20.0, 0.0)))]);
    assert!(r.measurement(7).is_some(), "{r:?}");
    assert_eq!(t.corner_detections(), 2);
    assert_eq!(t.kept_corners(7).unwrap().1, 1, "the new corners are one frame old");
}

#[test]
fn corners_that_leave_the_box_are_dropped_and_too_few_are_redetected() {
    let f = frames(42, 3);
    // The box's re-initialisation test is off here: only the thinning decides.
    let cfg = |fraction| FlowConfig {
        corner_redetect_box_change: 10.0,
        corner_redetect_fraction: fraction,
        ..FlowConfig::default()
    };
    // The box shrinks to its right half (plus the inset) on the third frame.
    let right_half = |b: PixelBox| PixelBox { x_min: b.x_min + 40.0, ..b };
    for (fraction, detections) in [(0.0, 1), (0.6, 2)] {
        let mut t = FlowTracker::new(cfg(fraction));
        t.track(&grey(&f[0]), &[(7, BOX)]);
        t.track(&grey(&f[1]), &[(7, BOX)]);
        let n_before = t.kept_corners(7).unwrap().0.len();
        let given = right_half(moved(BOX, 1, (0.0, 0.0)));
        let r = t.track(&grey(&f[2]), &[(7, given)]);
        assert!(r.measurement(7).is_some(), "fraction {fraction}: {r:?}");
        assert_eq!(t.corner_detections(), detections, "fraction {fraction}");
        let (points, age) = t.kept_corners(7).unwrap();
        if detections == 1 {
            // Kept: only those inside the half box's sampling region (x ≥ x_min + inset),
            // tracked one step on.
            assert_eq!(age, 2);
            assert!(points.len() < n_before, "{} of {n_before}", points.len());
            let inset_left = given.x_min + 0.1 * given.width();
            assert!(points.iter().all(|p| p.x >= inset_left.floor() + STEP.0 - 0.1), "{points:?}");
        } else {
            assert_eq!(age, 1);
        }
    }
}

#[test]
fn corners_are_redetected_every_interval_frames() {
    let f = frames(43, 8);
    for (interval, detections) in [(1, 7), (3, 3), (10, 1)] {
        let cfg = FlowConfig { corner_redetect_interval_frames: interval, ..FlowConfig::default() };
        let mut t = FlowTracker::new(cfg);
        t.track(&grey(&f[0]), &[(7, BOX)]);
        for (k, frame) in f.iter().enumerate().skip(1) {
            let r = t.track(&grey(frame), &[(7, moved(BOX, k - 1, (0.0, 0.0)))]);
            assert!(r.measurement(7).is_some());
            assert!(t.kept_corners(7).unwrap().1 <= interval);
        }
        // 7 flow steps: detections on steps 1, 1 + interval, ...
        assert_eq!(t.corner_detections(), detections, "interval {interval}");
    }
}

#[test]
fn kept_corners_are_dropped_with_their_track_and_on_a_break_in_the_frames() {
    let f = frames(44, 5);
    let other = PixelBox { x_min: 200.0, y_min: 40.0, x_max: 280.0, y_max: 120.0 };
    let mut t = FlowTracker::new(FlowConfig::default());
    t.track(&grey(&f[0]), &[(1, BOX), (2, other)]);
    t.track(&grey(&f[1]), &[(1, BOX), (2, other)]);
    assert_eq!((t.tracks_with_kept_corners(), t.corner_detections()), (2, 2));
    // Track 2 is not given: its corners go.
    t.track(&grey(&f[2]), &[(1, moved(BOX, 1, (0.0, 0.0)))]);
    assert_eq!(t.tracks_with_kept_corners(), 1);
    assert!(t.kept_corners(2).is_none() && t.kept_corners(1).is_some());
    // Given again, it is sampled afresh; track 1 still reuses its corners.
    t.track(&grey(&f[3]), &[(1, moved(BOX, 2, (0.0, 0.0))), (2, moved(other, 2, (0.0, 0.0)))]);
    assert_eq!((t.tracks_with_kept_corners(), t.corner_detections()), (2, 3));
    assert_eq!(t.kept_corners(1).unwrap().1, 3);
    // A skipped box keeps nothing.
    let outside = PixelBox { x_min: 400.0, y_min: 300.0, x_max: 480.0, y_max: 380.0 };
    t.track(&grey(&f[4]), &[(1, moved(BOX, 3, (0.0, 0.0))), (2, outside)]);
    assert!(t.kept_corners(2).is_none());
    assert_eq!(t.tracks_with_kept_corners(), 1);
    // A reset, an invalid frame or a frame of another size drops everything.
    t.reset();
    assert_eq!(t.tracks_with_kept_corners(), 0);
    let small = vec![128u8; 64 * 48];
    let broken = [
        GreyOrRgbImage::Grey { width: 3, height: 3, data: &[0; 9] },
        GreyOrRgbImage::Grey { width: 64, height: 48, data: &small },
    ];
    for frame in broken {
        t.track(&grey(&f[0]), &[(1, BOX)]);
        t.track(&grey(&f[1]), &[(1, BOX)]);
        assert_eq!(t.tracks_with_kept_corners(), 1);
        t.track(&frame, &[(1, BOX)]);
        assert_eq!(t.tracks_with_kept_corners(), 0, "{frame:?}");
    }
    // Bounded: never more tracks kept than boxes given in the last call.
    let many: Vec<(u64, PixelBox)> = (0..40).map(|i| (100 + i, moved(BOX, 0, (0.0, 0.0)))).collect();
    t.track(&grey(&f[0]), &many);
    t.track(&grey(&f[1]), &many);
    assert_eq!(t.tracks_with_kept_corners(), 40);
    t.track(&grey(&f[2]), &many[..5]);
    assert!(t.tracks_with_kept_corners() <= 5);
}

#[test]
fn kept_corners_follow_a_sudden_change_of_motion() {
    // Kept corners start where the box's last motion would put them; the motion then changes
    // abruptly (a camera jerk): reversed, stopped, and a 10 px jump the other way (about what the
    // background, tracked without a prediction, still follows on this fine texture), which the
    // fewer levels from the prediction cannot follow: those corners are tracked again on all.
    let big = texture(W + 120, H + 120, 45, 2.0);
    let at = |x: f64, y: f64| to_grey(&view(&big, [1.0, 0.0, x, 0.0, 1.0, y], 60, W, H));
    for (jump, missed) in [((-1.5, 0.75), 0), ((0.0, 0.0), 0), ((-8.0, 6.0), 1)] {
        let mut t = FlowTracker::new(FlowConfig::default());
        let mut pos = (0.0, 0.0);
        let mut bbox = BOX;
        t.track(&grey(&at(pos.0, pos.1)), &[]);
        for (k, step) in [STEP, STEP, STEP, (jump.0 as f32, jump.1 as f32)].into_iter().enumerate() {
            pos = (pos.0 + f64::from(step.0), pos.1 + f64::from(step.1));
            let r = t.track(&grey(&at(pos.0, pos.1)), &[(7, bbox)]);
            let want = PixelBox {
                x_min: bbox.x_min + step.0,
                y_min: bbox.y_min + step.1,
                x_max: bbox.x_max + step.0,
                y_max: bbox.y_max + step.1,
            };
            let m = r.measurement(7).unwrap_or_else(|| panic!("jump {jump:?}, step {k}: {r:?}"));
            assert!(r.background.is_ok(), "jump {jump:?}, step {k}: {r:?}");
            let err = (m.bbox.x_min - want.x_min).hypot(m.bbox.y_min - want.y_min);
            assert!(err < 0.1, "jump {jump:?}, step {k}: off by {err} px");
            bbox = want;
        }
        assert_eq!(t.corner_detections(), 1, "jump {jump:?}: the corners were kept throughout");
        println!("jump {jump:?}: {} prediction misses", t.prediction_misses());
        assert_eq!(t.prediction_misses(), missed, "jump {jump:?}");
    }
}

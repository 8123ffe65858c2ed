//! The grid pass: a frame covered by square tiles of a chosen side, at one scale.
use ehc_core::messages::{PixelBox, TruthObject};
use ehc_detector::detector::grid_of_side;
use ehc_detector::simulated::{SimulatedDetectorConfig, SimulatedSsd};
use ehc_detector::{DetectorConfig, FrameDetector, FrameInput, ZoomConfig};

#[test]
fn grids_of_a_side_cover_the_frame_with_tiles_no_larger() {
    for side in [160u32, 300, 412, 720] {
        let grid = grid_of_side(1280, 720, side).unwrap();
        for t in grid.tiles() {
            assert!(t.width <= side && t.height <= side, "{side}: {t:?}");
            assert!(t.width as f32 >= 0.7 * side.min(720) as f32, "{side}: {t:?} much smaller than asked");
        }
        for (x, y) in [(0.0, 0.0), (1279.0, 719.0), (640.0, 360.0), (1000.0, 100.0)] {
            assert!(grid.tiles().iter().any(|t| t.contains(x, y)), "{side}: ({x}, {y}) uncovered");
        }
    }
    // 300 px with 25% overlap: 6 across 1280 (5 would need 320 px tiles), 3 down 720.
    assert_eq!(grid_of_side(1280, 720, 300).unwrap().len(), 6 * 3);
}

#[test]
fn a_finer_grid_sees_a_small_elephant_larger() {
    // A 70×60 px elephant: ~40 network px in a 512×412 search tile, ~82 in a 160 px grid tile.
    let quiet = SimulatedDetectorConfig { false_positives_per_tile: 0.0, ..Default::default() };
    let config =
        DetectorConfig { zoom: ZoomConfig { enabled: false, ..ZoomConfig::default() }, ..Default::default() };
    let found = |side: Option<u32>| {
        let mut detector =
            FrameDetector::with_class_ids(SimulatedSsd::new(quiet.clone(), 1), &config, vec![21], 0);
        let mut hits = 0;
        for i in 0..300u64 {
            let truth = [TruthObject {
                id: i,
                class_id: 21,
                bbox: PixelBox { x_min: 600.0, y_min: 330.0, x_max: 670.0, y_max: 390.0 },
                visible_fraction: 1.0,
            }];
            let frame = FrameInput {
                frame_id: i,
                stamp_s: i as f64,
                width: 1280,
                height: 720,
                rgb: &[],
                truth: &truth,
                camera: None,
            };
            let run = match side {
                Some(s) => detector.detect_grid(&frame, s).unwrap(),
                None => detector.detect_all_tiles(&frame).unwrap(),
            };
            hits += usize::from(!run.detections.is_empty());
        }
        hits as f32 / 300.0
    };
    let (search, fine) = (found(None), found(Some(160)));
    assert!(search < 0.1, "search tiles {search}");
    assert!(fine > 0.2 && fine > 3.0 * search, "160 px grid {fine} vs search tiles {search}");
}

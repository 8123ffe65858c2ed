//! The plugin in an app: the simulated network on `CameraTruth`, every N-th frame, one scheduled
//! tile per run, deterministic for a seed; attention follows the tracks.
use bevy::prelude::*;
use ehc_core::messages::{BoxSource, CameraTruth, Detections, PixelBox, Track, Tracks, TruthObject};
use ehc_core::prelude::*;
use ehc_detector::*;

fn config() -> DetectorConfig {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    DetectorConfig { labels: root.join("assets/models/coco_labels.txt"), ..DetectorConfig::default() }
}

fn elephant(id: u64, x: f32, y: f32) -> TruthObject {
    TruthObject {
        id,
        class_id: 21,
        bbox: PixelBox { x_min: x, y_min: y, x_max: x + 200.0, y_max: y + 160.0 },
        visible_fraction: 1.0,
    }
}

/// Feeds `frames` truth frames (three elephants) and returns every `Detections` message.
fn run(seed: u64, frames: u64, tracked: Option<PixelBox>) -> (Vec<Detections>, Vec<u64>) {
    run_with(config(), seed, frames, tracked).0
}

/// [`run`] with `config`; also returns the zoom tiles processed.
fn run_with(
    config: DetectorConfig,
    seed: u64,
    frames: u64,
    tracked: Option<PixelBox>,
) -> ((Vec<Detections>, Vec<u64>), u64) {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, seed)))
        .add_plugins(DetectorPlugin::simulated(config).unwrap());
    app.update();
    let mut out = Vec::new();
    for frame_id in 0..frames {
        let objects = vec![elephant(1, 100.0, 100.0), elephant(2, 900.0, 120.0), elephant(3, 600.0, 500.0)];
        app.world_mut().write_message(CameraTruth {
            frame_id,
            stamp_s: frame_id as f64 / 30.0,
            width: 1280,
            height: 720,
            objects,
            camera: None,
        });
        if let Some(b) = tracked {
            let track = Track {
                id: 1,
                bbox: b,
                class_id: 21,
                age_frames: 10,
                frames_since_detection: 0,
                confirmed: true,
                source: BoxSource::Detection,
                corner_covariance: [
                    [1.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                ],
            };
            app.world_mut().write_message(Tracks { frame_id, stamp_s: 0.0, tracks: vec![track] });
        }
        app.update();
        out.extend(app.world().resource::<Messages<Detections>>().iter_current_update_messages().cloned());
    }
    let state = app.world().resource::<DetectorState>();
    assert_eq!(state.frames_seen, frames);
    assert_eq!(state.errors, 0);
    let stats = state.detector().unwrap().stats();
    ((out, stats.tile_visits.clone()), stats.zoom_visits)
}

#[test]
fn the_simulated_detector_runs_every_third_frame_on_one_tile() {
    let (detections, visits) = run(5, 90, None);
    // Frames 0, 3, 6, ... 87: 30 runs, each stamped with its frame.
    assert_eq!(
        detections.iter().map(|d| d.frame_id).collect::<Vec<_>>(),
        (0..90).step_by(3).collect::<Vec<_>>()
    );
    for d in &detections {
        assert!((d.stamp_s - d.frame_id as f64 / 30.0).abs() < 1e-12);
        assert!(d.detections.iter().all(|x| x.score >= 0.5 && x.class_id == 21));
    }
    // 30 runs over 6 tiles, nothing tracked: round robin.
    assert_eq!(visits, [5; 6]);
    // Only tiles holding an elephant yield one (false positives aside), so some runs are empty.
    // Each elephant is ~117 network px in its tile: found ~60% of the looks, misses persisting.
    let empty = detections.iter().filter(|d| d.detections.is_empty()).count();
    assert!(empty >= 5, "{empty} empty runs");
    let found = detections.iter().map(|d| d.detections.len()).sum::<usize>();
    assert!(found >= 3, "{found} detections");
}

#[test]
fn same_seed_same_detections_other_seed_other_detections() {
    let (a, _) = run(11, 60, None);
    let (b, _) = run(11, 60, None);
    let (c, _) = run(12, 60, None);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn the_tile_with_the_tracked_elephant_is_visited_more_often() {
    // The tracked box sits in tile 0 only (x < 384, y < 308). Search tiles alone: attention.
    let tracked = Some(PixelBox { x_min: 100.0, y_min: 100.0, x_max: 300.0, y_max: 260.0 });
    let search_only =
        DetectorConfig { zoom: ZoomConfig { enabled: false, ..ZoomConfig::default() }, ..config() };
    let ((_, visits), zooms) = run_with(search_only, 5, 360, tracked);
    assert_eq!(zooms, 0);
    let others = visits[1..].iter().copied().max().unwrap();
    assert!(visits[0] > others, "{visits:?}");
    // And none starves: 120 runs, bound 10 runs → at least 12 visits each.
    assert!(visits.iter().all(|&v| v >= 12), "{visits:?}");
    // With zoom tiles the track gets its own tile, often; the search tiles still all come round
    // (bound 12 + 6 + 1 runs → at least 6 visits each in 120 runs).
    let ((detections, visits), zooms) = run_with(config(), 5, 360, tracked);
    assert!(zooms >= 40, "{zooms} zoom tiles in 120 runs");
    assert!(visits.iter().all(|&v| v >= 6), "{visits:?}");
    let zoomed: Vec<&Detections> =
        detections.iter().filter(|d| d.covered.iter().any(|c| c.width() < 300.0)).collect();
    assert!(zoomed.len() as u64 >= zooms.min(40), "zoom tiles are named in `covered`");
}

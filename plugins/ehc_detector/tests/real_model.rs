//! The real network on a real image: frame 100 of Debian opencv-doc's `vtest.avi` (768×576, a
//! pedestrian street). Reference boxes: the four pedestrians the model finds at score ≥ 0.79 on
//! that frame (assets/models/README.md), measured once with a full-frame pass and checked by eye
//! on the annotated frame (`ehc detect --image`).
mod common;

use std::time::Duration;

use bevy::prelude::*;
use ehc_core::messages::{CameraFrame, Detections, PixelBox};
use ehc_core::prelude::*;
use ehc_detector::*;

const PERSON: u16 = 0;

fn reference_pedestrians() -> [PixelBox; 4] {
    [
        PixelBox { x_min: 501.0, y_min: 153.0, x_max: 530.0, y_max: 221.0 },
        PixelBox { x_min: 377.0, y_min: 186.0, x_max: 404.0, y_max: 266.0 },
        PixelBox { x_min: 582.0, y_min: 153.0, x_max: 613.0, y_max: 234.0 },
        PixelBox { x_min: 345.0, y_min: 198.0, x_max: 375.0, y_max: 270.0 },
    ]
}

fn detector(mode: DetectionMode) -> FrameDetector<OnnxTileInference> {
    let config = DetectorConfig { mode, ..common::config() };
    let labels = LabelMap::read(&config.labels).unwrap();
    let model = SsdModel::load(&common::runtime(), &config.model, SessionOptions::default()).unwrap();
    FrameDetector::new(OnnxTileInference::new(model), &config, &labels, 0).unwrap()
}

fn persons(run: &DetectionRun) -> Vec<Detection> {
    run.detections.iter().copied().filter(|d| d.class_id == PERSON).collect()
}

use ehc_core::messages::Detection;

#[test]
fn vtest_frame_100_yields_the_pedestrians_and_tiling_finds_at_least_as_many() {
    let image = common::vtest_frame(100);
    assert_eq!((image.width, image.height), (768, 576));
    let frame = image.frame(100, 0.0);

    let mut full = detector(DetectionMode::FullFrame);
    let run = full.detect(&frame, [].iter()).unwrap();
    assert_eq!(run.frame_id, 100);
    assert!(run.tiles.is_empty());
    let full_persons = persons(&run);
    for d in &run.detections {
        assert!(d.score >= 0.5, "below the confidence threshold: {d:?}");
        assert!([0, 2, 7, 21].contains(&d.class_id), "class {} is not configured", d.class_id);
    }
    for reference in reference_pedestrians() {
        let best = full_persons.iter().map(|d| d.bbox.iou(&reference)).fold(0.0, f32::max);
        assert!(best >= 0.5, "no person at {reference:?} (best IoU {best}); found {full_persons:?}");
    }
    // Every person is inside the street region where vtest's pedestrians walk.
    for d in &full_persons {
        let c = d.bbox.center();
        assert!(
            (200.0..640.0).contains(&c.x) && (40.0..300.0).contains(&c.y),
            "person outside the street: {d:?}"
        );
        assert!(d.bbox.height() > d.bbox.width(), "a standing person is taller than wide: {d:?}");
    }

    let mut tiled = detector(DetectionMode::Tiled);
    let run = tiled.detect_all_tiles(&frame).unwrap();
    assert_eq!(run.tiles, [0, 1, 2, 3, 4, 5]);
    let tiled_persons = persons(&run);
    assert!(
        tiled_persons.len() >= full_persons.len(),
        "tiled {} < full {}",
        tiled_persons.len(),
        full_persons.len()
    );
    // At the tiles' higher resolution the first reference box (two people walking side by side,
    // one box in the full-frame pass) splits in two, so a tiled box only has to sit on it.
    for reference in reference_pedestrians() {
        let found = tiled_persons.iter().any(|d| {
            let c = d.bbox.center();
            (reference.x_min..reference.x_max).contains(&c.x)
                && (reference.y_min..reference.y_max).contains(&c.y)
        });
        assert!(found, "tiled pass misses the person at {reference:?}: {tiled_persons:?}");
    }
    // One scheduled run processes exactly one tile and only finds boxes that touch it.
    let run = tiled.detect(&frame, [].iter()).unwrap();
    assert_eq!(run.tiles.len(), 1);
    let tile = tiled.grid().unwrap().tiles()[run.tiles[0]].as_box();
    assert!(run.detections.iter().all(|d| d.bbox.iou(&tile) > 0.0));
}

#[test]
fn a_wrong_frame_buffer_is_an_error_not_a_panic() {
    let mut d = detector(DetectionMode::Tiled);
    let rgb = vec![0u8; 100];
    let frame = FrameInput {
        frame_id: 3,
        stamp_s: 0.0,
        width: 1280,
        height: 720,
        rgb: &rgb,
        truth: &[],
        camera: None,
    };
    let err = d.detect(&frame, [].iter()).unwrap_err().to_string();
    assert!(err.contains("frame 3") && err.contains("1280×720"), "{err}");
    assert_eq!(d.stats().errors, 1);
}

/// On the task pool the control loop keeps stepping while the network runs, and the detections
/// arrive stamped with the frame they were computed on.
#[test]
fn on_the_task_pool_detections_arrive_later_stamped_with_their_frame() {
    let image = common::vtest_frame(100);
    let config =
        DetectorConfig { run_on_task_pool: true, mode: DetectionMode::FullFrame, ..common::config() };
    let _ = common::runtime();
    let plugin = DetectorPlugin::onnx(config).unwrap();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1))).add_plugins(plugin);
    let rgb: std::sync::Arc<[u8]> = image.rgb.clone().into();
    app.update();
    app.world_mut().write_message(CameraFrame { frame_id: 7, stamp_s: 0.25, width: 768, height: 576, rgb });
    app.update();
    assert!(app.world().resource::<DetectorState>().busy(), "the run should be on the pool");
    let mut received: Vec<Detections> = Vec::new();
    for _ in 0..500 {
        std::thread::sleep(Duration::from_millis(10));
        app.update();
        let messages = app.world().resource::<Messages<Detections>>();
        received.extend(messages.iter_current_update_messages().cloned());
        if !received.is_empty() {
            break;
        }
    }
    assert_eq!(received.len(), 1, "one run, one Detections");
    assert_eq!(received[0].frame_id, 7);
    assert_eq!(received[0].stamp_s, 0.25);
    assert!(received[0].detections.iter().filter(|d| d.class_id == PERSON).count() >= 4);
    assert!(!app.world().resource::<DetectorState>().busy());
}

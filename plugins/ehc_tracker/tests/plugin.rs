//! The plugin in an App: two camera frames and the first frame's tracks give a moved box.
mod common;

use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_tracker::{FlowMeasurements, FlowTrackerPlugin, FlowTrackerState};

#[derive(Resource, Default)]
struct Seen(Vec<FlowMeasurements>);

fn collect(mut reader: MessageReader<FlowMeasurements>, mut seen: ResMut<Seen>) {
    seen.0.extend(reader.read().cloned());
}

fn frame(frame_id: u64, rgb: Vec<u8>) -> CameraFrame {
    CameraFrame { frame_id, stamp_s: frame_id as f64 / 30.0, width: 320, height: 240, rgb: rgb.into() }
}

#[test]
fn two_frames_and_tracks_give_a_flow_measurement_of_the_moved_box() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), FlowTrackerPlugin::default()));
    app.init_resource::<Seen>().add_systems(FixedUpdate, collect.in_set(EhcPhase::Associate));
    app.update();

    let tex = common::texture(320, 240, 11, 2.0);
    let moved = common::warp(&tex, [1.0, 0.0, 2.75, 0.0, 1.0, -1.25]);
    app.world_mut().write_message(frame(0, common::to_rgb(&tex)));
    app.update();
    let bbox = PixelBox { x_min: 100.0, y_min: 80.0, x_max: 180.0, y_max: 160.0 };
    let track = Track {
        id: 42,
        bbox,
        class_id: 21,
        age_frames: 3,
        frames_since_detection: 0,
        confirmed: true,
        source: BoxSource::Detection,
        corner_covariance: [
            [4.0, 0.0, 0.0, 0.0],
            [0.0, 4.0, 0.0, 0.0],
            [0.0, 0.0, 4.0, 0.0],
            [0.0, 0.0, 0.0, 4.0],
        ],
    };
    app.world_mut().write_message(Tracks { frame_id: 0, stamp_s: 0.0, tracks: vec![track] });
    app.world_mut().write_message(frame(1, common::to_rgb(&moved)));
    app.update();

    let seen = &app.world().resource::<Seen>().0;
    assert_eq!(seen.len(), 2, "one FlowMeasurements per frame");
    assert_eq!((seen[0].frame_id, seen[0].previous_frame_id), (0, None));
    assert!(seen[0].measurements.is_empty() && seen[0].homography().is_none());
    let m = &seen[1];
    assert_eq!((m.frame_id, m.previous_frame_id), (1, Some(0)));
    let b = m.measurement(42).expect("track 42 measured").bbox;
    assert!((b.x_min - 102.75).abs() < 0.1 && (b.y_min - 78.75).abs() < 0.1, "{b:?}");
    assert!((b.x_max - 182.75).abs() < 0.1 && (b.y_max - 158.75).abs() < 0.1, "{b:?}");
    let h = m.homography().expect("camera motion measured");
    assert!((h[2] - 2.75).abs() < 0.1 && (h[5] + 1.25).abs() < 0.1, "{h:?}");

    let stats = &app.world().resource::<FlowTrackerState>().stats;
    assert_eq!((stats.frames, stats.box_measurements, stats.homographies), (2, 1, 1));
    assert_eq!(stats.background_skips.no_previous_frame, 1);
}

#[test]
fn tracks_of_another_frame_are_not_used() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), FlowTrackerPlugin::default()));
    app.init_resource::<Seen>().add_systems(FixedUpdate, collect.in_set(EhcPhase::Associate));
    app.update();
    let tex = common::texture(320, 240, 12, 2.0);
    app.world_mut().write_message(frame(5, common::to_rgb(&tex)));
    app.update();
    let bbox = PixelBox { x_min: 100.0, y_min: 80.0, x_max: 180.0, y_max: 160.0 };
    let track = Track {
        id: 1,
        bbox,
        class_id: 21,
        age_frames: 1,
        frames_since_detection: 0,
        confirmed: false,
        source: BoxSource::Detection,
        corner_covariance: [
            [4.0, 0.0, 0.0, 0.0],
            [0.0, 4.0, 0.0, 0.0],
            [0.0, 0.0, 4.0, 0.0],
            [0.0, 0.0, 0.0, 4.0],
        ],
    };
    // Tracks of frame 4, but the previous frame is 5.
    app.world_mut().write_message(Tracks { frame_id: 4, stamp_s: 0.0, tracks: vec![track] });
    app.world_mut().write_message(frame(6, common::to_rgb(&tex)));
    app.update();
    let seen = &app.world().resource::<Seen>().0;
    assert_eq!(seen.len(), 2);
    assert!(seen[1].measurements.is_empty() && seen[1].skipped.is_empty());
    assert!(seen[1].homography().is_some());
    assert_eq!(app.world().resource::<FlowTrackerState>().stats.frames_without_tracks, 1);
}

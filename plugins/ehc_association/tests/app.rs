//! The plugin in a minimal ehc App: Detections in, Tracks out.
use bevy::prelude::*;
use ehc_association::{AssociationConfig, AssociationPlugin, AssociationState};
use ehc_core::prelude::*;

#[derive(Resource, Default)]
struct Collected(Vec<Tracks>);

fn collect(mut tracks: MessageReader<Tracks>, mut out: ResMut<Collected>) {
    out.0.extend(tracks.read().cloned());
}

fn elephant(x: f32) -> Detection {
    Detection {
        bbox: PixelBox { x_min: x, y_min: 200.0, x_max: x + 120.0, y_max: 290.0 },
        class_id: 21,
        score: 0.95,
    }
}

#[test]
fn detections_become_confirmed_tracks_with_stable_ids() {
    let mut app = App::new();
    let config = AssociationConfig { confirm_hits: 3, max_age_frames: 2, ..AssociationConfig::default() };
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), AssociationPlugin::new(config)));
    app.init_resource::<Collected>();
    app.add_systems(FixedUpdate, collect.in_set(EhcPhase::Decide));
    // The first update only initialises time; no fixed step runs.
    app.update();

    let dt_s = 1.0 / 30.0;
    for frame in 0..6u64 {
        let x = 300.0 + 4.0 * frame as f32;
        let detections = if frame == 4 { vec![] } else { vec![elephant(x), elephant(x + 600.0)] };
        app.world_mut().write_message(Detections {
            covered: Vec::new(),
            frame_id: frame,
            stamp_s: frame as f64 * dt_s,
            detections,
        });
        app.update();
    }

    let collected = &app.world().resource::<Collected>().0;
    assert_eq!(collected.iter().map(|t| t.frame_id).collect::<Vec<_>>(), [0, 1, 2, 3, 4, 5]);
    for tracks in collected {
        let mut ids: Vec<u64> = tracks.tracks.iter().map(|t| t.id).collect();
        ids.sort();
        assert_eq!(ids, [1, 2], "frame {}", tracks.frame_id);
        for t in &tracks.tracks {
            assert_eq!(t.class_id, 21);
            assert_eq!(t.confirmed, tracks.frame_id >= 2, "frame {}: {t:?}", tracks.frame_id);
            let coasting = tracks.frame_id == 4;
            assert_eq!(t.source, if coasting { BoxSource::Prediction } else { BoxSource::Detection });
            assert_eq!(t.frames_since_detection, u32::from(coasting));
            assert_eq!(u64::from(t.age_frames), tracks.frame_id);
        }
    }
    // The coasting frame's prediction continues the motion (+4 px per frame): ahead of the last
    // filtered box, not beyond where the object really is (316 px).
    let x_of = |frame: usize| collected[frame].tracks.iter().find(|t| t.id == 1).expect("track 1").bbox.x_min;
    assert!(x_of(4) > x_of(3) + 1.0 && x_of(4) < 318.0, "frame 3 at {}, frame 4 at {}", x_of(3), x_of(4));
    assert_eq!(app.world().resource::<AssociationState>().frames, 6);
}

fn flow_of(frame_id: u64, tracks: &[Track], dx: f32) -> FlowMeasurements {
    let measurements = tracks
        .iter()
        .map(|t| {
            let b = t.bbox;
            BoxMeasurement {
                track_id: t.id,
                bbox: PixelBox { x_min: b.x_min + dx, x_max: b.x_max + dx, ..b },
                affine: [1.0, 0.0, f64::from(dx), 0.0, 1.0, 0.0],
                scale: 1.0,
                rotation_rad: 0.0,
                quality: FitQuality::default(),
            }
        })
        .collect();
    let homography = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    FlowMeasurements {
        frame_id,
        stamp_s: frame_id as f64 / 30.0,
        previous_frame_id: frame_id.checked_sub(1),
        background: Ok(CameraMotion { homography, quality: FitQuality::default() }),
        measurements,
        skipped: Vec::new(),
    }
}

#[test]
fn flow_messages_carry_tracks_between_detection_frames() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), AssociationPlugin::default()));
    app.init_resource::<Collected>();
    app.add_systems(FixedUpdate, collect.in_set(EhcPhase::Decide));
    app.update();
    // Detections on frames 0, 3, 6; on the others only flow, which moves each box 4 px right.
    let mut last: Vec<Track> = Vec::new();
    for frame in 0..9u64 {
        let x = 300.0 + 4.0 * frame as f32;
        if frame % 3 == 0 {
            let stamp_s = frame as f64 / 30.0;
            app.world_mut().write_message(Detections {
                covered: Vec::new(),
                frame_id: frame,
                stamp_s,
                detections: vec![elephant(x)],
            });
        }
        if frame > 0 {
            app.world_mut().write_message(flow_of(frame, &last, 4.0));
        }
        app.update();
        last = app.world().resource::<Collected>().0.last().unwrap().tracks.clone();
    }
    // A late flow message for a frame already stepped is ignored.
    app.world_mut().write_message(flow_of(5, &last, 4.0));
    app.update();

    let collected = &app.world().resource::<Collected>().0;
    assert_eq!(collected.iter().map(|t| t.frame_id).collect::<Vec<_>>(), (0..9).collect::<Vec<_>>());
    for tracks in collected {
        let f = tracks.frame_id;
        assert_eq!(tracks.tracks.len(), 1, "frame {f}");
        let t = &tracks.tracks[0];
        assert_eq!(t.id, 1);
        assert_eq!(t.source, if f % 3 == 0 { BoxSource::Detection } else { BoxSource::Flow }, "frame {f}");
        let truth = elephant(300.0 + 4.0 * f as f32).bbox;
        assert!(t.bbox.iou(&truth) > 0.9, "frame {f}: {:?} vs {truth:?}", t.bbox);
    }
    let state = app.world().resource::<AssociationState>();
    assert_eq!((state.frames, state.flow_only_frames, state.stale_flow_frames), (9, 6, 1));
}

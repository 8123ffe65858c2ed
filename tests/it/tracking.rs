//! The tracking pipeline end to end: the real optical-flow tracker (OpenCV) and the association
//! in one app, on a synthetic textured box moving over a background that pans with the camera;
//! detections only every third frame (the paper's N = 3), flow in between. And `ehc track
//! --images` on the same scene written as a MOTChallenge-layout PNG sequence.
use crate::common;

use crate::common::ehc;
use std::fmt::Write as _;

use crate::common::scene::{H, Scene, W, iou};
use bevy::prelude::*;
use ehc_association::{AssociationPlugin, AssociationState, AssociationSystems};
use ehc_core::prelude::*;
use ehc_tracker::sequence::write_rgb;
use ehc_tracker::{FlowTrackerPlugin, FlowTrackerState, RgbFrame};

#[derive(Resource, Default)]
struct Collected(Vec<Tracks>);

fn collect(mut tracks: MessageReader<Tracks>, mut out: ResMut<Collected>) {
    out.0.extend(tracks.read().cloned());
}

fn as_array(b: &PixelBox) -> [f32; 4] {
    [b.x_min, b.y_min, b.x_max, b.y_max]
}

#[test]
fn flow_carries_the_track_between_detections_every_third_frame() {
    const FRAMES: u32 = 24;
    let scene = Scene::default();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        EhcCorePlugin::simulated(30.0, 1),
        FlowTrackerPlugin::default(),
        AssociationPlugin::default(),
    ))
    .init_resource::<Collected>()
    .add_systems(FixedUpdate, collect.after(AssociationSystems));
    app.update();

    for k in 0..FRAMES {
        let (frame_id, stamp_s) = (u64::from(k), f64::from(k) / 30.0);
        let rgb = scene.rgb(k).into();
        app.world_mut().write_message(CameraFrame { frame_id, stamp_s, width: W, height: H, rgb });
        if k % 3 == 0 {
            let [x_min, y_min, x_max, y_max] = scene.truth(k);
            let bbox = PixelBox { x_min, y_min, x_max, y_max };
            let detections = vec![Detection { bbox, class_id: 21, score: 0.95 }];
            app.world_mut().write_message(Detections { frame_id, stamp_s, detections, covered: Vec::new() });
        }
        app.update();
    }

    let collected = &app.world().resource::<Collected>().0;
    assert_eq!(
        collected.iter().map(|t| t.frame_id).collect::<Vec<_>>(),
        (0..u64::from(FRAMES)).collect::<Vec<_>>()
    );
    for tracks in collected {
        let k = tracks.frame_id as u32;
        assert_eq!(tracks.tracks.len(), 1, "frame {k}: {tracks:?}");
        let t = &tracks.tracks[0];
        assert_eq!(t.id, 1, "frame {k}");
        let expected = match k {
            _ if k % 3 == 0 => BoxSource::Detection,
            _ => BoxSource::Flow,
        };
        assert_eq!(t.source, expected, "frame {k}: {t:?}");
        let overlap = iou(as_array(&t.bbox), scene.truth(k));
        assert!(overlap >= 0.7, "frame {k}: IoU {overlap:.3}, {:?} vs {:?}", t.bbox, scene.truth(k));
        assert!(t.confirmed == (k >= 6), "frame {k}");
        assert!(t.corner_variance().iter().all(|v| v.is_finite() && *v > 0.0), "{t:?}");
    }
    let flow = &app.world().resource::<FlowTrackerState>().stats;
    // Every frame after the first measured the track and the camera's pan.
    assert_eq!((flow.frames, flow.box_measurements, flow.homographies), (24, 23, 23), "{flow:?}");
    let state = app.world().resource::<AssociationState>();
    assert_eq!((state.frames, state.flow_only_frames), (24, 16));
}

/// `frames` PNG frames of the scene, detections of the true box on every frame, a seqinfo.ini
/// with `imExt=.png` and the given size.
fn write_sequence(
    tag: &str,
    scene: &Scene,
    frames: u32,
    seq_length: u32,
    size: (u32, u32),
) -> std::path::PathBuf {
    let dir = common::temp_dir(tag);
    std::fs::create_dir_all(dir.join("img1")).unwrap();
    let mut det = String::new();
    for k in 0..frames {
        let frame = RgbFrame { width: W, height: H, rgb: scene.rgb(k) };
        write_rgb(&dir.join(format!("img1/{:06}.png", k + 1)), &frame).unwrap();
        let [x0, y0, x1, y1] = scene.truth(k);
        writeln!(det, "{},-1,{x0},{y0},{},{},0.95,-1,-1,-1", k + 1, x1 - x0, y1 - y0).unwrap();
    }
    std::fs::write(dir.join("det.txt"), det).unwrap();
    let seqinfo = format!(
        "[Sequence]\nname=synthetic\nimDir=img1\nframeRate=30\nseqLength={seq_length}\nimWidth={}\nimHeight={}\nimExt=.png\n",
        size.0, size.1
    );
    std::fs::write(dir.join("seqinfo.ini"), seqinfo).unwrap();
    dir
}

#[test]
fn track_images_runs_the_flow_pipeline_on_a_png_sequence() {
    const FRAMES: u32 = 20;
    let scene = Scene::default();
    let dir = write_sequence("track-images", &scene, FRAMES, FRAMES, (W, H));
    let out = dir.join("result.txt");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    for images in [dir.clone(), dir.join("img1")] {
        let o = ehc(&[
            "track",
            "--det",
            &s(&dir.join("det.txt")),
            "--seqinfo",
            &s(&dir.join("seqinfo.ini")),
            "--images",
            &s(&images),
            "--detect-every",
            "3",
            "--out",
            &s(&out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("20 frames") && stdout.contains("detections on 7"), "{stdout}");
        let rows: Vec<Vec<f32>> = std::fs::read_to_string(&out)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
            .collect();
        // Detector frames 1, 4, 7, ...: confirmed at the third hit (frame 7), then written on
        // every frame, the in-between ones from flow.
        let frames: Vec<u32> = rows.iter().map(|r| r[0] as u32).collect();
        assert_eq!(frames, (7..=FRAMES).collect::<Vec<_>>(), "{rows:?}");
        for r in &rows {
            assert_eq!((r[1], r.len()), (1.0, 10), "{r:?}");
            let k = r[0] as u32 - 1;
            let overlap = iou([r[2], r[3], r[2] + r[4], r[3] + r[5]], scene.truth(k));
            assert!(overlap >= 0.7, "frame {}: IoU {overlap}", r[0]);
        }
    }
}

#[test]
fn track_images_errors_name_what_is_wrong() {
    let scene = Scene::default();
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let run = |dir: &std::path::Path, images: &std::path::Path| {
        ehc(&[
            "track",
            "--det",
            &s(&dir.join("det.txt")),
            "--seqinfo",
            &s(&dir.join("seqinfo.ini")),
            "--images",
            &s(images),
            "--out",
            &s(&dir.join("r.txt")),
        ])
    };
    let check = |o: std::process::Output, must: &[&str]| {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.starts_with("error: ") && !err.contains("panicked"), "{err}");
        for m in must {
            assert!(err.contains(m), "should mention {m:?}: {err}");
        }
    };
    // seqinfo says 5 frames, 3 exist.
    let dir = write_sequence("track-images-missing", &scene, 3, 5, (W, H));
    check(run(&dir, &dir), &["000004.png", "missing"]);
    check(run(&dir, &dir.join("nowhere")), &["nowhere", "no such image directory"]);
    // seqinfo's size is not the images'.
    let dir = write_sequence("track-images-size", &scene, 2, 2, (640, 480));
    check(run(&dir, &dir), &["000001.png", "320x240", "640x480"]);
    // An image that does not decode.
    let dir = write_sequence("track-images-bad", &scene, 2, 2, (W, H));
    std::fs::write(dir.join("img1/000002.png"), b"garbage").unwrap();
    check(run(&dir, &dir), &["000002.png", "not a readable image"]);
}

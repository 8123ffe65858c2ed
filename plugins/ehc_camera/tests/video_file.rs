//! The camera backend on a video file (Debian opencv-doc's vtest.avi): frames published in
//! `Sense` without blocking the loop, `CameraCommand` followed, and a clear error when the source
//! cannot be opened.
use std::path::PathBuf;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use ehc_camera::{CameraSource, VideoCaptureCamera, VideoCaptureCameraPlugin};
use ehc_core::EhcCorePlugin;
use ehc_core::messages::{CameraCommand, CameraFrame};

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

#[derive(Resource, Default)]
struct Seen(Vec<(u64, f64, u32, u32, usize)>);

fn collect(mut frames: MessageReader<CameraFrame>, mut seen: ResMut<Seen>) {
    seen.0.extend(frames.read().map(|f| (f.frame_id, f.stamp_s, f.width, f.height, f.rgb.len())));
}

fn app() -> App {
    let mut app = App::new();
    let mut camera = VideoCaptureCameraPlugin::open(CameraSource::File(VTEST.into())).expect("opencv-doc");
    camera.file_rate_hz = Some(100.0);
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(50.0, 1), camera))
        .init_resource::<Seen>()
        .add_systems(FixedUpdate, collect.after(ehc_core::EhcPhase::Sense));
    app.update();
    app
}

fn step_for(app: &mut App, wall: Duration) -> Duration {
    let started = Instant::now();
    let mut slowest = Duration::ZERO;
    while started.elapsed() < wall {
        let t = Instant::now();
        app.world_mut().run_schedule(FixedUpdate);
        slowest = slowest.max(t.elapsed());
        std::thread::sleep(Duration::from_millis(20));
    }
    slowest
}

#[test]
fn frames_from_a_video_file_are_published_in_sense_with_increasing_ids_and_stamps() {
    let mut app = app();
    let slowest = step_for(&mut app, Duration::from_millis(800));
    let seen = &app.world().resource::<Seen>().0;
    assert!(seen.len() >= 10, "{} frames published", seen.len());
    for w in seen.windows(2) {
        assert_eq!(w[1].0, w[0].0 + 1);
        assert!(w[1].1 >= w[0].1);
    }
    assert!(seen.iter().all(|f| (f.2, f.3, f.4) == (768, 576, 768 * 576 * 3)));
    // Capture is on its thread: a step never waits for a frame to be decoded.
    assert!(slowest < Duration::from_millis(15), "a step took {slowest:?}");
    let camera = app.world().resource::<VideoCaptureCamera>();
    assert!(camera.captured() >= camera.published && camera.reconnects() == 0);
}

#[test]
fn camera_command_off_stops_the_frames_and_on_resumes_them() {
    let mut app = app();
    app.world_mut().write_message(CameraCommand { on: false });
    step_for(&mut app, Duration::from_millis(300));
    assert!(app.world().resource::<Seen>().0.is_empty());
    assert!(app.world().resource::<VideoCaptureCamera>().captured() > 0);
    app.world_mut().write_message(CameraCommand { on: true });
    step_for(&mut app, Duration::from_millis(300));
    assert!(!app.world().resource::<Seen>().0.is_empty());
}

#[test]
fn a_source_that_cannot_be_opened_is_a_clear_error() {
    let e = VideoCaptureCameraPlugin::open(CameraSource::File(PathBuf::from("/nonexistent/cam.avi")))
        .err()
        .expect("missing file");
    let text = e.to_string();
    assert!(text.contains("/nonexistent/cam.avi") && text.contains("does not exist"), "{text}");
    let e = VideoCaptureCameraPlugin::open(CameraSource::Device(97)).err().expect("no /dev/video97");
    assert!(e.to_string().contains("/dev/video97"), "{e}");
}

#[test]
fn a_looping_file_starts_again_and_frames_of_another_size_rescale_the_geometry() {
    let config = ehc_camera::CameraConfig {
        source: format!("file:{VTEST}"),
        file_rate_hz: 0.0,
        loop_file: true,
        ..Default::default()
    };
    let geometry = config.geometry();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        EhcCorePlugin::simulated(50.0, 1),
        VideoCaptureCameraPlugin::from_config(&config).unwrap(),
    ))
    .insert_resource(geometry)
    .init_resource::<Seen>()
    .add_systems(FixedUpdate, collect.after(ehc_core::EhcPhase::Sense));
    app.update();
    // vtest.avi has 795 frames; decoded unpaced it ends within seconds, and starts again.
    let deadline = Instant::now() + Duration::from_secs(60);
    let looped = |app: &App| {
        let c = app.world().resource::<VideoCaptureCamera>();
        c.loops() >= 1 && c.captured() > 800
    };
    while !looped(&app) && Instant::now() < deadline {
        app.world_mut().run_schedule(FixedUpdate);
        std::thread::sleep(Duration::from_millis(5));
    }
    let camera = app.world().resource::<VideoCaptureCamera>();
    assert!(camera.loops() >= 1 && !camera.ended(), "loops {} ended {}", camera.loops(), camera.ended());
    assert!(camera.captured() > 800, "{}", camera.captured());
    // The 1280x720 calibration, seen through 768x576 frames: same field of view.
    let g = *app.world().resource::<ehc_core::camera::CameraGeometry>();
    assert_eq!((g.width_px, g.height_px), (768, 576));
    assert!((g.focal_px - geometry.focal_px * 768.0 / 1280.0).abs() < 1e-3, "{g:?}");
}

#[test]
fn a_bad_source_in_the_config_is_an_error_naming_it() {
    let config = ehc_camera::CameraConfig { source: "usb:0".into(), ..Default::default() };
    let e = VideoCaptureCameraPlugin::from_config(&config).err().expect("bad source").to_string();
    assert!(e.contains("usb:0") && e.contains("unknown source kind"), "{e}");
}

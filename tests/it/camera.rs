//! The simulated camera in the app (`CameraFrame` in `Sense`) and `ehc render`'s MOTChallenge
//! output. Small frames and ground tiles keep these fast.
use crate::common;

use std::process::Command;

use bevy::ecs::message::Messages;
use ehc::app::sim_app;
use ehc::run::Simulation;
use ehc_core::messages::CameraFrame;
use ehc_sim::LatestCameraTruth;

/// The camera scenario, small: 320x180 frames, a 256-texel ground tile.
fn small_camera_scenario() -> String {
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/camera.toml"))
        .unwrap();
    assert!(base.contains("[sim.camera]\n"), "the camera scenario configures its camera");
    base.replace(
        "[sim.camera]\n",
        "[sim.camera]\nenabled = true\nwidth_px = 320\nheight_px = 180\nground_tile_px = 256\n",
    )
}

#[test]
fn the_camera_publishes_one_frame_per_step_in_sense() {
    let cfg = common::config_from("camera-app", &small_camera_scenario());
    let mut sim = Simulation::from_app(sim_app(&cfg), &cfg);
    let mut ids = Vec::new();
    for _ in 0..4 {
        sim.step();
        let messages = sim.app.world().resource::<Messages<CameraFrame>>();
        let mut cursor = messages.get_cursor();
        for f in cursor.read(messages) {
            assert_eq!((f.width, f.height, f.rgb.len()), (320, 180, 320 * 180 * 3));
            ids.push(f.frame_id);
        }
    }
    // Messages live two updates: de-duplicate the ids seen.
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids, vec![0, 1, 2, 3]);
    let truth = sim.app.world().resource::<LatestCameraTruth>();
    assert_eq!(truth.frame_id, 3);
    // On the pad the camera is ~5 cm up: under the body, within the landing gear.
    let pose = truth.pose.expect("a frame was rendered");
    assert!(pose.position_m.z > 0.02 && pose.position_m.z < 0.3, "{pose:?}");
}

#[test]
fn ehc_render_writes_a_motchallenge_sequence() {
    let dir = common::temp_dir("render");
    let scenario = dir.join("camera.toml");
    std::fs::write(&scenario, small_camera_scenario()).unwrap();
    let out = dir.join("seq");
    let o = Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(["render", "--scenario", scenario.to_str().unwrap(), "--frames", "3", "--skip", "65"])
        .args(["--overlay", "--out", out.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("ms"), "{stdout}");
    for k in 1..=3 {
        let png = std::fs::read(out.join(format!("img1/{k:06}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(out.join(format!("overlay/{k:06}.png")).exists());
    }
    let seqinfo = std::fs::read_to_string(out.join("seqinfo.ini")).unwrap();
    for line in ["imDir=img1", "frameRate=30", "seqLength=3", "imWidth=320", "imHeight=180", "imExt=.png"] {
        assert!(seqinfo.contains(line), "{seqinfo}");
    }
    // The tracker's reader takes it.
    let info = ehc_association::mot::read_seqinfo(&out.join("seqinfo.ini")).unwrap();
    assert_eq!(info.seq_length, 3);
    let gt = std::fs::read_to_string(out.join("gt/gt.txt")).unwrap();
    assert!(!gt.is_empty(), "the family should be in view 65 s in");
    for line in gt.lines() {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f.len(), 9, "{line}");
        assert!((1.0..=3.0).contains(&f[0]) && f[1] >= 1.0, "{line}");
        assert!(
            f[2] >= 1.0 && f[3] >= 1.0 && f[2] + f[4] - 1.0 <= 320.0 && f[3] + f[5] - 1.0 <= 180.0,
            "{line}"
        );
        assert!(f[8] > 0.0 && f[8] <= 1.0, "{line}");
    }
}

#[test]
fn render_rejects_bad_arguments_clearly() {
    let o = Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(["render", "--frames", "0", "--out", "/tmp/ehc-never"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "a usage error: {err}");
    assert!(err.contains("--frames") && !err.contains("panicked"), "{err}");
}

#[test]
fn a_camera_rate_that_does_not_divide_the_step_rate_is_rejected() {
    let dir = common::temp_dir("camera-rate");
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[sim.camera]\nframe_rate_hz = 7.0\n").unwrap();
    let err = ehc::config::load(&ehc::config::default_config_path(), Some(&path)).unwrap_err().to_string();
    assert!(err.contains("sim.camera.frame_rate_hz") && err.contains("bad.toml"), "{err}");
}

#[test]
fn the_gimbal_slews_to_the_pitch_asked_and_the_geometry_follows() {
    use ehc_core::camera::CameraGeometry;
    use ehc_core::messages::GimbalCommand;
    let cfg = common::config_from("camera-gimbal", &small_camera_scenario());
    assert_eq!(cfg.sim.camera.gimbal_pitch_deg, -60.0);
    let mut sim = Simulation::from_app(sim_app(&cfg), &cfg);
    let pitch = |sim: &Simulation| sim.app.world().resource::<CameraGeometry>().gimbal_pitch_deg;
    let axis = |sim: &Simulation| {
        let pose = sim.app.world().resource::<LatestCameraTruth>().pose.unwrap();
        pose.rotation * bevy::math::Vec3::Z
    };
    sim.step();
    let before = axis(&sim);
    // 9 steps at 30 Hz = 0.3 s at 60°/s: 18° of the 30° asked.
    for _ in 0..9 {
        sim.app.world_mut().write_message(GimbalCommand { pitch_deg: -30.0 });
        sim.step();
    }
    assert!((pitch(&sim) - -42.0).abs() < 0.01, "{}", pitch(&sim));
    for _ in 0..30 {
        sim.app.world_mut().write_message(GimbalCommand { pitch_deg: -30.0 });
        sim.step();
    }
    assert!((pitch(&sim) - -30.0).abs() < 1e-4, "{}", pitch(&sim));
    // The published frames' pose follows: the optical axis is 30° less steep (the body tilts a
    // little as it flies, so within 2°).
    let after = axis(&sim);
    let steep = |v: bevy::math::Vec3| (-v.z / v.truncate().length()).atan().to_degrees();
    assert!((steep(before) - steep(after) - 30.0).abs() < 2.0, "{} -> {}", steep(before), steep(after));
    // Out of range and non-finite asks: clamped, ignored.
    for _ in 0..60 {
        sim.app.world_mut().write_message(GimbalCommand { pitch_deg: 40.0 });
        sim.step();
    }
    assert_eq!(pitch(&sim), 0.0);
    sim.app.world_mut().write_message(GimbalCommand { pitch_deg: f32::NAN });
    sim.step();
    assert_eq!(pitch(&sim), 0.0);
}

//! Every shipped configuration loads and validates; the default has every section.
use ehc::config::{default_config_path, load, project_root};

#[test]
fn every_shipped_scenario_loads() {
    let dir = project_root().join("configs/scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let cfg = load(&default_config_path(), Some(&path)).unwrap_or_else(|e| panic!("{e}"));
            assert!(!cfg.sim.herds.is_empty(), "{} has no elephants", path.display());
            let flies =
                cfg.mission.mode == ehc_mission::MissionMode::Herd || !cfg.mission.waypoints.is_empty();
            assert!(flies, "{} has no mission", path.display());
            count += 1;
        }
    }
    assert!(count >= 2);
}

#[test]
fn the_base_configuration_alone_is_valid() {
    let cfg = load(&default_config_path(), None).unwrap();
    assert_eq!(cfg.core.step_hz, 30.0);
    assert_eq!(cfg.sim.drone.mass_kg, 2.02);
    assert_eq!(cfg.sim.battery.capacity_mah, 12000.0);
    assert!(cfg.sim.herds.is_empty());
}

#[test]
fn association_defaults_in_the_file_are_the_evaluated_ones() {
    // The MOT15 figures in the README were measured with `AssociationConfig::default()`.
    let cfg = load(&default_config_path(), None).unwrap();
    assert_eq!(cfg.association, ehc_association::AssociationConfig::default());
}

#[test]
fn tracker_defaults_in_the_file_are_the_benchmarked_ones() {
    // The speed and accuracy figures in the README were measured with `FlowConfig::default()`.
    let cfg = load(&default_config_path(), None).unwrap();
    assert_eq!(cfg.tracker, ehc_tracker::FlowConfig::default());
}

#[test]
fn mavlink_defaults_in_the_file_are_the_crates() {
    // The `[mavlink]` comments cite the sources of `MavlinkConfig::default()`.
    let cfg = load(&default_config_path(), None).unwrap();
    assert_eq!(cfg.mavlink, ehc_mavlink::MavlinkConfig::default());
}

#[test]
fn camera_and_sound_defaults_in_the_file_are_the_crates() {
    let cfg = load(&default_config_path(), None).unwrap();
    assert_eq!(cfg.camera, ehc_camera::CameraConfig::default());
    assert_eq!(cfg.sound, ehc::hardware::sound::SoundConfig::default());
}

#[test]
fn the_jetson_configuration_is_a_hardware_one() {
    let cfg = load(&default_config_path(), Some(&project_root().join("configs/jetson.toml")))
        .unwrap_or_else(|e| panic!("{e}"));
    ehc::hardware::check_config(&cfg).unwrap();
    assert_eq!(cfg.core.clock, ehc_core::prelude::ClockMode::WallClock);
    assert!(matches!(cfg.mavlink.parsed_connection().unwrap(), ehc_mavlink::Connection::Serial { .. }));
    assert!(
        matches!(cfg.camera.parsed_source().unwrap(), ehc_camera::CameraSource::Pipeline(p) if p.contains("nvarguscamerasrc"))
    );
    assert_eq!(cfg.detector.execution_provider, ehc_detector::ExecutionProvider::Cuda);
    assert!(cfg.sound.player.iter().any(|a| a == "{wav}"));
    assert!(cfg.tag_radio.serial.path.starts_with("/dev/serial/by-id/"));
}

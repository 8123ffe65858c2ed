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

/// `scenario` overlaid on the default configuration: the error, which must name the file.
fn refused(tag: &str, scenario: &str) -> String {
    let dir = std::env::temp_dir().join(format!("ehc-configs-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{tag}.toml"));
    std::fs::write(&path, scenario).unwrap();
    let err = load(&default_config_path(), Some(&path)).expect_err(scenario).to_string();
    assert!(err.contains(&format!("{tag}.toml")), "{err}");
    err
}

#[test]
fn positions_vertices_and_waypoints_must_be_finite_and_in_the_world() {
    for (tag, text, key) in [
        ("home-nan", "[world]\nhome_m = [nan, 0.0]\n", "world.home_m[0]"),
        ("home-far", "[world]\nhome_m = [1e9, 0.0]\n", "world.home_m[0]"),
        (
            "vertex-nan",
            "[world.protected_area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [nan, 0.0], [100.0, 100.0]]\n",
            "world.protected_area.vertices_m[1][0]",
        ),
        (
            "vertex-far",
            "[world.protected_area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [1e9, 0.0], [100.0, 100.0]]\n",
            "world.protected_area.vertices_m[1][0]",
        ),
        ("centre-nan", "[world.protected_area]\ncenter_m = [0.0, nan]\n", "world.protected_area.center_m[1]"),
        (
            "waypoint-far",
            "[mission]\nmode = \"waypoints\"\n[[mission.waypoints]]\nposition_m = [1e9, 0.0, 20.0]\n",
            "mission.waypoints[0].position_m[0]",
        ),
        (
            "waypoint-nan",
            "[mission]\nmode = \"waypoints\"\n[[mission.waypoints]]\nposition_m = [0.0, nan, 20.0]\n",
            "mission.waypoints[0].position_m[1]",
        ),
    ] {
        let err = refused(tag, text);
        assert!(err.contains(key), "{tag}: {err}");
    }
}

#[test]
fn polygons_must_be_simple_and_of_positive_area() {
    let bow = refused(
        "bow-tie",
        "[world.protected_area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [500.0, 500.0], [500.0, 0.0], [0.0, 500.0]]\n",
    );
    assert!(bow.contains("world.protected_area.vertices_m") && bow.contains("not simple"), "{bow}");
    let flat = refused(
        "zero-area",
        "[world.protected_area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]\n",
    );
    assert!(flat.contains("area"), "{flat}");
    let zone = refused(
        "no-fly-bow",
        "[[mission.failsafe.no_fly_zones]]\nname = \"village\"\nvertices_m = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]\n",
    );
    assert!(zone.contains("mission.failsafe.no_fly_zones[0].vertices_m"), "{zone}");
}

#[test]
fn collars_without_keys_are_an_error() {
    let err = refused("no-keys", "[tag_radio]\nkeys = []\n");
    assert!(err.contains("tag_radio.keys") && err.contains("collar"), "{err}");
    // No collars, no keys needed.
    let dir = std::env::temp_dir().join(format!("ehc-configs-nokeys-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ok.toml");
    std::fs::write(&path, "[tag_radio]\nkeys = []\n[sim.tags]\ncollared = \"none\"\n").unwrap();
    load(&default_config_path(), Some(&path)).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn fault_windows_are_checked_and_named() {
    let err = refused(
        "fault-window",
        "[[sim.faults]]\nkind = \"camera\"\nstart_s = 100.0\nend_s = 50.0\n[[sim.faults]]\nkind = \"gps_jump\"\nstart_s = 1.0\nhdop = 3.0\n",
    );
    assert!(err.contains("sim.faults[0].end_s") && err.contains("sim.faults[1].hdop"), "{err}");
    let err = refused("fault-kind", "[[sim.faults]]\nkind = \"gremlins\"\nstart_s = 1.0\n");
    assert!(err.contains("sim.faults") && err.contains("gremlins"), "{err}");
}

#[test]
fn a_config_file_is_read_up_to_its_size_limit_only() {
    // `/dev/zero` would grow memory without end if read whole.
    let zero = std::path::Path::new("/dev/zero");
    if zero.exists() {
        let err = load(&default_config_path(), Some(zero)).unwrap_err().to_string();
        assert!(err.contains("/dev/zero") && err.contains("larger than"), "{err}");
    }
}

//! The simulator's autopilot profiles against the test autopilot's (`mavlink_peer.py`): the
//! same waypoint patrol (climb to 10 m, a 30 m leg, land) flown in `ehc sim` with
//! `[sim.drone] autopilot = "ardupilot"` and by the MAVLink backend against the peer's
//! ArduCopter profile must agree on each phase's duration within 20%: the climb (arm → 9 m,
//! through ArduPilot's own takeoff to 5 m), the leg (1 m → 29 m east) and touchdown → disarm
//! (`DISARM_DELAY`). The ideal profile (the simulator's default) is shown not to.
//!
//! pymavlink comes from `scripts/setup.sh` (`vendor/pymavlink-venv`) or `EHC_PYTHON`.
use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use ehc::config::EhcConfig;
use ehc::run::Simulation;
use ehc_core::prelude::*;
use ehc_flight::FlightEnvelopePlugin;
use ehc_mavlink::{MavlinkConfig, MavlinkPlugin};
use ehc_mission::{ScriptedMission, ScriptedMissionPlugin};
use serde_json::Value;

const PATROL: &str = "
[scenario]
name = 'patrol'
description = 'climb, a 30 m leg, land'
duration_s = 200.0
[sim.wind]
steady_m_s = [0.0, 0.0, 0.0]
gust_std_m_s = 0.0
[mission]
mode = 'waypoints'
[[mission.waypoints]]
position_m = [0.0, 0.0, 10.0]
hold_s = 2.0
[[mission.waypoints]]
position_m = [30.0, 0.0, 10.0]
[[mission.waypoints]]
position_m = [30.0, 0.0, 0.0]
land = true
";

/// Phase durations, seconds: climb (arm → 9 m), leg (1 m → 29 m east), touchdown → disarm.
#[derive(Debug, Clone, Copy)]
struct Phases {
    climb_s: f64,
    leg_s: f64,
    disarm_s: f64,
}

/// The phases of a trajectory sampled as (t, east, up, armed, landed).
fn phases(samples: &[(f64, f64, f64, bool, bool)]) -> Phases {
    let first = |p: &dyn Fn(&(f64, f64, f64, bool, bool)) -> bool, from: f64| {
        samples.iter().find(|s| s.0 >= from && p(s)).unwrap_or_else(|| panic!("phase never reached")).0
    };
    let armed = first(&|s| s.3, 0.0);
    let high = first(&|s| s.2 >= 9.0, armed);
    let leg_start = first(&|s| s.1 >= 1.0, high);
    let leg_end = first(&|s| s.1 >= 29.0, leg_start);
    let touchdown = first(&|s| s.4, leg_end);
    let disarmed = first(&|s| !s.3, touchdown);
    Phases { climb_s: high - armed, leg_s: leg_end - leg_start, disarm_s: disarmed - touchdown }
}

fn simulated(cfg: &EhcConfig) -> Phases {
    let mut sim = Simulation::new(cfg);
    let mut samples = Vec::new();
    let half_height = f64::from(cfg.sim.drone.half_extents_m[2]);
    while sim.time_s() < 200.0 {
        sim.step();
        let d = &sim.truth().drone;
        samples.push((
            sim.time_s(),
            f64::from(d.position_m.x),
            f64::from(d.position_m.z) - half_height,
            d.armed,
            d.landed && samples.iter().any(|s: &(f64, f64, f64, bool, bool)| s.2 > 5.0),
        ));
        if sim.app.world().resource::<ScriptedMission>().complete && !d.armed {
            break;
        }
    }
    phases(&samples)
}

fn python() -> PathBuf {
    let python = std::env::var_os("EHC_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("vendor/pymavlink-venv/bin/python"),
        PathBuf::from,
    );
    assert!(
        Command::new(&python)
            .args(["-c", "import pymavlink.mavutil"])
            .output()
            .is_ok_and(|o| o.status.success()),
        "no Python with pymavlink at {}: run scripts/setup.sh or set EHC_PYTHON",
        python.display()
    );
    python
}

/// The patrol flown by the MAVLink backend and the waypoint mission against the peer.
fn against_the_peer(cfg: &EhcConfig) -> Phases {
    let mavlink = MavlinkConfig { connection: "udpin:127.0.0.1:0".into(), ..cfg.mavlink.clone() };
    let plugin = MavlinkPlugin::open(&mavlink).unwrap();
    let port = plugin.local_addr().unwrap().port();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
        .add_plugins(FlightEnvelopePlugin(cfg.flight.clone()))
        .add_plugins(plugin)
        .add_plugins(ScriptedMissionPlugin(cfg.mission.clone()))
        .insert_resource(cfg.world.clone());
    let dir = common::temp_dir("autopilot-timing");
    let (report, stop) = (dir.join("peer.json"), dir.join("stop"));
    let mut peer = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("plugins/ehc_mavlink/tests/mavlink_peer.py"))
        .args(["--connect", &format!("udpout:127.0.0.1:{port}"), "--profile", "ardupilot"])
        .args([
            "--duration",
            "200",
            "--report",
            report.to_str().unwrap(),
            "--stop-file",
            stop.to_str().unwrap(),
        ])
        .spawn()
        .unwrap();
    // Until the patrol is flown and the vehicle disarmed on the ground (bounded).
    let start = Instant::now();
    let mut n = 0u32;
    let mut armed_once = false;
    loop {
        app.update();
        n += 1;
        let done = app.world().resource::<ScriptedMission>().complete;
        let messages = app.world().resource::<Messages<VehicleState>>();
        let mut cursor = messages.get_cursor();
        if let Some(v) = cursor.read(messages).last() {
            armed_once |= v.armed;
            if done && armed_once && !v.armed {
                break;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(150), "the patrol did not end within 150 s");
        let due = start + Duration::from_secs_f64(f64::from(n) / 30.0);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
    std::fs::write(&stop, b"").unwrap();
    assert!(peer.wait().unwrap().success());
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let events = r["events"].as_array().unwrap();
    let touchdown =
        events.iter().find(|e| e["what"] == "touchdown").expect("touchdown")["t"].as_f64().unwrap();
    let samples: Vec<(f64, f64, f64, bool, bool)> = r["trajectory"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let t = s[0].as_f64().unwrap();
            (t, s[2].as_f64().unwrap(), s[3].as_f64().unwrap(), s[4].as_bool().unwrap(), t >= touchdown)
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    phases(&samples)
}

fn within(sim: f64, peer: f64, share: f64) -> bool {
    (sim - peer).abs() <= share * peer
}

#[test]
fn the_ardupilot_profile_agrees_with_the_test_autopilot_within_20_percent() {
    let mut cfg = common::config_from("timing", PATROL);
    cfg.sim.drone.autopilot = ehc_sim::config::SimAutopilot::Ardupilot;
    let sim = simulated(&cfg);
    let peer = against_the_peer(&cfg);
    eprintln!("sim {sim:?}\npeer {peer:?}");
    for (name, s, p) in [
        ("climb", sim.climb_s, peer.climb_s),
        ("leg", sim.leg_s, peer.leg_s),
        ("touchdown → disarm", sim.disarm_s, peer.disarm_s),
    ] {
        assert!(within(s, p, 0.2), "{name}: sim {s:.1} s, peer {p:.1} s (sim {sim:?}, peer {peer:?})");
    }
    // The ideal autopilot disarms 2 s after the touchdown, not ArduPilot's 10.
    cfg.sim.drone.autopilot = ehc_sim::config::SimAutopilot::Ideal;
    let ideal = simulated(&cfg);
    assert!(!within(ideal.disarm_s, peer.disarm_s, 0.2), "ideal {ideal:?}");
}

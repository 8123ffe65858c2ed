//! The MAVLink backend against an autopilot that ehc did not write: `mavlink_peer.py`, built on
//! pymavlink, plays PX4 or ArduPilot over UDP loopback and reports what it decoded.
//!
//! pymavlink comes from `scripts/setup.sh` (a pinned version in `vendor/pymavlink-venv`; `make
//! test` runs setup first), or from the interpreter named by `EHC_PYTHON`. Without it these
//! tests fail, naming `scripts/setup.sh`: they never skip.
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant, SystemTime};

use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_flight::{FlightEnvelope, FlightEnvelopePlugin};
use ehc_mavlink::{MavlinkConfig, MavlinkPlugin, MavlinkStatus};
use serde_json::Value;

fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python with pymavlink: `$EHC_PYTHON`, else `vendor/pymavlink-venv/bin/python`.
fn python() -> PathBuf {
    let (python, from) = match std::env::var_os("EHC_PYTHON") {
        Some(p) => (PathBuf::from(p), "EHC_PYTHON"),
        None => (project_root().join("vendor/pymavlink-venv/bin/python"), "the default path"),
    };
    let ok = Command::new(&python)
        .args(["-c", "import pymavlink.mavutil"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "no Python with pymavlink at {} ({from}): run scripts/setup.sh (it installs the pinned \
         pymavlink into vendor/pymavlink-venv) or point EHC_PYTHON at one",
        python.display()
    );
    python
}

struct Peer {
    child: Child,
    report: PathBuf,
    started: SystemTime,
}

impl Peer {
    fn start(port: u16, firmware: &str, duration_s: f64, extra: &[&str]) -> Peer {
        let report =
            std::env::temp_dir().join(format!("ehc-mavlink-peer-{}-{firmware}.json", std::process::id()));
        let _ = std::fs::remove_file(&report);
        let started = SystemTime::now();
        let child = Command::new(python())
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavlink_peer.py"))
            .args(["--connect", &format!("udpout:127.0.0.1:{port}"), "--firmware", firmware])
            .args(["--duration", &duration_s.to_string(), "--report", report.to_str().unwrap()])
            .args(extra)
            .spawn()
            .expect("start mavlink_peer.py");
        Peer { child, report, started }
    }

    fn report(mut self) -> Value {
        let status = self.child.wait().expect("wait for the peer");
        assert!(status.success(), "mavlink_peer.py failed: {status}");
        let text = std::fs::read_to_string(&self.report).expect("peer report");
        serde_json::from_str(&text).expect("peer report is JSON")
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the app saw, with the wall-clock time of each event.
#[derive(Resource, Default)]
struct Seen {
    events: Vec<(SystemTime, MissionEvent)>,
    states: Vec<VehicleState>,
}

/// Plays the mission's part: asks to climb while low, then flies forward and right, turning.
fn driver(
    states: MessageReader<VehicleState>,
    mut out: MessageWriter<VelocityCommand>,
    mut last: Local<Option<VehicleState>>,
) {
    let mut states = states;
    if let Some(s) = states.read().last() {
        *last = Some(*s);
    }
    let cmd = match *last {
        Some(s) if s.armed && s.position_m.z > 1.5 => {
            VelocityCommand { forward_m_s: 2.0, right_m_s: 0.5, up_m_s: 0.0, yaw_rate_rad_s: 0.1 }
        }
        _ => VelocityCommand { up_m_s: 1.0, ..VelocityCommand::HOLD },
    };
    out.write(cmd);
}

fn record(
    mut events: MessageReader<MissionEvent>,
    mut states: MessageReader<VehicleState>,
    mut seen: ResMut<Seen>,
) {
    let now = SystemTime::now();
    seen.events.extend(events.read().map(|e| (now, e.clone())));
    seen.states.extend(states.read().copied());
}

fn app(cfg: &MavlinkConfig) -> (App, u16) {
    let plugin = MavlinkPlugin::open(cfg).expect("open the MAVLink link");
    let port = plugin.local_addr().expect("udp").port();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
        .add_plugins(FlightEnvelopePlugin(FlightEnvelope::default()))
        .add_plugins(plugin)
        .insert_resource(WorldConfig {
            base: GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 },
            home_m: [0.0, 0.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
        })
        .init_resource::<Seen>()
        .add_systems(FixedUpdate, driver.in_set(EhcPhase::Control))
        .add_systems(FixedUpdate, record.in_set(EhcPhase::Act));
    (app, port)
}

/// Step the app in real time (30 Hz) for `seconds`.
fn run_for(app: &mut App, seconds: f64) {
    let start = Instant::now();
    let mut n = 0u32;
    while start.elapsed().as_secs_f64() < seconds {
        app.update();
        n += 1;
        let due = start + Duration::from_secs_f64(f64::from(n) / 30.0);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
}

fn kinds(seen: &Seen) -> Vec<String> {
    seen.events.iter().map(|(_, e)| e.kind.clone()).collect()
}

fn event_unix_s(seen: &Seen, kind: &str) -> Option<f64> {
    seen.events
        .iter()
        .find(|(_, e)| e.kind == kind)
        .map(|(t, _)| t.duration_since(SystemTime::UNIX_EPOCH).unwrap().as_secs_f64())
}

#[test]
fn ardupilot_peer_sees_guided_arm_takeoff_and_a_10_hz_body_frame_stream_then_goes_silent() {
    let cfg = MavlinkConfig {
        connection: "udpin:127.0.0.1:0".into(),
        // Longer than the peer's 1 s heartbeat period plus its loop's jitter, short for the test.
        link_timeout_s: 1.5,
        command_ack_timeout_s: 0.4,
        takeoff_altitude_m: 2.0,
        ..Default::default()
    };
    let (mut app, port) = app(&cfg);
    // The peer ignores the first arm command, so ehc must resend it; it goes silent at 5 s.
    let peer = Peer::start(port, "ardupilot", 7.5, &["--silent-after", "5.0", "--drop-arm-acks", "1"]);
    let python_started = peer.started;
    run_for(&mut app, 8.0);
    let r = peer.report();
    let seen = app.world().resource::<Seen>();
    let status = app.world().resource::<MavlinkStatus>().clone();

    // What pymavlink decoded from ehc.
    let types = &r["message_types"];
    for t in ["HEARTBEAT", "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"] {
        assert!(types[t].as_u64().unwrap_or(0) > 0, "peer never decoded {t}: {types}");
    }
    assert_eq!(r["receive_errors"], 0, "pymavlink found bad frames from ehc");
    let hb = r["heartbeats"].as_array().unwrap();
    assert!((5..=8).contains(&hb.len()), "1 Hz heartbeats over ~7 s: {}", hb.len());
    assert_eq!(hb[0]["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(hb[0]["autopilot"], 8, "MAV_AUTOPILOT_INVALID");
    assert_eq!(hb[0]["src"], serde_json::json!([1, 191]));

    let cmds = r["commands"].as_array().unwrap();
    let names: Vec<&str> = cmds.iter().map(|c| c["name"].as_str().unwrap()).collect();
    let flight: Vec<&Value> = cmds.iter().filter(|c| c["name"] != "MAV_CMD_SET_MESSAGE_INTERVAL").collect();
    let seq: Vec<(&str, u64, &str)> = flight
        .iter()
        .map(|c| {
            (c["name"].as_str().unwrap(), c["confirmation"].as_u64().unwrap(), c["result"].as_str().unwrap())
        })
        .collect();
    assert_eq!(
        seq,
        [
            ("MAV_CMD_DO_SET_MODE", 0, "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", 0, "dropped"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", 1, "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_NAV_TAKEOFF", 0, "MAV_RESULT_ACCEPTED"),
        ],
        "{names:?}"
    );
    assert_eq!(flight[0]["params"][1], 4.0, "GUIDED");
    assert_eq!(flight[3]["params"][6], 2.0, "takeoff to 2 m above home");
    assert!(cmds.iter().all(|c| c["target"] == serde_json::json!([1, 1])));
    assert_eq!(names.iter().filter(|n| **n == "MAV_CMD_SET_MESSAGE_INTERVAL").count(), 5, "{names:?}");

    let sp = &r["setpoints"];
    let rate = sp["rate_hz"].as_f64().unwrap();
    assert!(rate >= 10.0, "setpoint rate {rate} Hz");
    assert!((18.0..=22.0).contains(&rate), "configured 20 Hz, got {rate}");
    assert!(sp["max_gap_s"].as_f64().unwrap() < 0.2, "a gap in the stream: {sp:?}", sp = sp["max_gap_s"]);
    assert_eq!(sp["type_masks"], serde_json::json!([1479]), "velocity + yaw rate only");
    assert_eq!(sp["frames"], serde_json::json!([8]), "MAV_FRAME_BODY_NED");
    assert_eq!(sp["targets"], serde_json::json!([[1, 1]]));
    let last = &sp["last"];
    assert_eq!(
        (last["vx"].as_f64(), last["vy"].as_f64(), last["vz"].as_f64()),
        (Some(2.0), Some(0.5), Some(0.0))
    );
    assert!((last["yaw_rate"].as_f64().unwrap() - 0.1).abs() < 1e-6);
    let climbs = sp["all"].as_array().unwrap().iter().filter(|s| s["vz"] == -1.0).count();
    assert!(climbs > 10, "the climb was streamed before takeoff: {climbs}");
    assert_eq!(r["final"]["armed"], true);

    // What ehc decoded from pymavlink: the peer flies (2, 0.5) m/s body at heading 30°, so in
    // ENU east = 2 sin 30° + 0.5 cos 30° = 1.433, north = 2 cos 30° − 0.5 sin 30° = 1.482.
    let moving = seen.states.iter().rev().find(|s| s.velocity_m_s.length() > 1.0).expect("flying states");
    assert!((moving.velocity_m_s - Vec3::new(1.433, 1.482, 0.0)).length() < 0.03, "{moving:?}");
    assert!((moving.heading_rad - 30f32.to_radians()).abs() < 1e-4);
    assert!(moving.armed && !moving.landed);
    assert!(
        moving.position_m.z > 1.5 && moving.position_m.x > 0.0 && moving.position_m.y > 0.0,
        "{moving:?}"
    );
    assert!((moving.battery.voltage_v - 24.1).abs() < 1e-4 && (moving.battery.remaining - 0.87).abs() < 1e-4);
    let first = seen.states.first().unwrap();
    assert!(first.landed && !first.armed, "{first:?}");

    // The silence: fc_link_lost within the configured timeout of the last heartbeat.
    let k = kinds(seen);
    for want in ["fc_connected", "fc_armed", "fc_link_lost"] {
        assert!(k.iter().any(|x| x == want), "no {want} in {k:?}");
    }
    let unix0 = r["unix_t0"].as_f64().unwrap();
    let last_hb = unix0 + r["last_heartbeat_sent_s"].as_f64().unwrap();
    let lost = event_unix_s(seen, "fc_link_lost").unwrap();
    let delay = lost - last_hb;
    assert!((1.5..1.8).contains(&delay), "link lost {delay:.3} s after the last heartbeat (timeout 1.5 s)");
    assert!(!status.connected && status.counters.link_losses == 1, "{status:?}");
    assert!(python_started.elapsed().unwrap() < Duration::from_secs(20));
}

#[test]
fn px4_peer_accepts_offboard_only_after_the_stream_and_then_arms() {
    let cfg = MavlinkConfig { connection: "udpin:127.0.0.1:0".into(), ..Default::default() };
    let (mut app, port) = app(&cfg);
    let peer = Peer::start(port, "px4", 4.5, &[]);
    run_for(&mut app, 4.8);
    let r = peer.report();
    let seen = app.world().resource::<Seen>();
    let cmds = r["commands"].as_array().unwrap();
    let flight: Vec<&Value> = cmds.iter().filter(|c| c["name"] != "MAV_CMD_SET_MESSAGE_INTERVAL").collect();
    let seq: Vec<(&str, &str)> =
        flight.iter().map(|c| (c["name"].as_str().unwrap(), c["result"].as_str().unwrap())).collect();
    // The default 1.5 s of streaming satisfies PX4's "more than a second" on the first try.
    assert_eq!(
        seq,
        [
            ("MAV_CMD_DO_SET_MODE", "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", "MAV_RESULT_ACCEPTED")
        ]
    );
    assert_eq!(
        (flight[0]["params"][0].as_f64(), flight[0]["params"][1].as_f64()),
        (Some(1.0), Some(6.0)),
        "OFFBOARD"
    );
    let first_sp = r["setpoints"]["first_t"].as_f64().unwrap();
    let mode_t = flight[0]["t"].as_f64().unwrap();
    assert!(mode_t - first_sp > 1.0, "OFFBOARD asked {:.2} s into the stream", mode_t - first_sp);
    assert!(r["setpoints"]["rate_hz"].as_f64().unwrap() >= 10.0);
    assert_eq!(r["final"]["armed"], true);
    assert_eq!(r["final"]["custom_mode"], 6 << 16);
    let k = kinds(seen);
    assert!(k.iter().any(|x| x == "fc_armed"), "{k:?}");
    assert!(!k.iter().any(|x| x == "fc_mode_refused" || x == "fc_arming_failed"), "{k:?}");
    // PX4 climbs on the velocity setpoint itself: the peer left the ground.
    assert!(r["final"]["up_m"].as_f64().unwrap() > 0.5, "{}", r["final"]);
}

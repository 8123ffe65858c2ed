//! The MAVLink backend against an autopilot that ehc did not write: `mavlink_peer.py`, built on
//! pymavlink, plays ArduCopter or PX4 (its `--profile`: each rule cites the autopilot's source
//! or documentation) over UDP loopback and reports what it decoded and did.
//!
//! Every test waits for the event it asserts, with a generous bound, never for a fixed time:
//! the app is stepped in real time until its condition holds, then the peer is told to stop
//! (a stop file) and its report read.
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

/// The most any one wait may take, seconds: far beyond what each needs on an idle machine.
const BOUND_S: f64 = 60.0;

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
    stop_file: PathBuf,
    silent_file: PathBuf,
}

impl Peer {
    /// The peer as `profile` (`ardupilot`, `px4`) with `extra` options, sending to `port`.
    fn start(port: u16, profile: &str, extra: &[&str]) -> Peer {
        let tag = format!("ehc-mavlink-peer-{}-{port}-{profile}", std::process::id());
        let dir = std::env::temp_dir();
        let (report, stop_file, silent_file) = (
            dir.join(format!("{tag}.json")),
            dir.join(format!("{tag}.stop")),
            dir.join(format!("{tag}.silent")),
        );
        for f in [&report, &stop_file, &silent_file] {
            let _ = std::fs::remove_file(f);
        }
        let child = Command::new(python())
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavlink_peer.py"))
            .args(["--connect", &format!("udpout:127.0.0.1:{port}"), "--profile", profile])
            .args(["--duration", &(2.0 * BOUND_S).to_string(), "--report", report.to_str().unwrap()])
            .args([
                "--stop-file",
                stop_file.to_str().unwrap(),
                "--silent-file",
                silent_file.to_str().unwrap(),
            ])
            .args(extra)
            .spawn()
            .expect("start mavlink_peer.py");
        Peer { child, report, stop_file, silent_file }
    }

    /// From now on the peer sends nothing (a dead link).
    fn go_silent(&self) {
        std::fs::write(&self.silent_file, b"").unwrap();
    }

    /// Stop the peer and read its report.
    fn finish(self) -> Value {
        std::fs::write(&self.stop_file, b"").unwrap();
        self.wait_exit()
    }

    /// Wait for the peer to end by itself (`--exit-on`) and read its report.
    fn wait_exit(mut self) -> Value {
        let deadline = Instant::now() + Duration::from_secs_f64(BOUND_S);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "mavlink_peer.py did not stop within {BOUND_S} s");
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(status.success(), "mavlink_peer.py failed: {status}");
        let text = std::fs::read_to_string(&self.report).expect("peer report");
        let _ = std::fs::remove_file(&self.stop_file);
        let _ = std::fs::remove_file(&self.silent_file);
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

/// Whether the driver flies (false: it sends nothing, as a stopped autonomy).
#[derive(Resource)]
struct Driving(bool);

/// Plays the mission's part: asks to climb while low, then flies forward and right, turning.
fn driver(
    states: MessageReader<VehicleState>,
    driving: Res<Driving>,
    mut out: MessageWriter<VelocityCommand>,
    mut last: Local<Option<VehicleState>>,
) {
    let mut states = states;
    if let Some(s) = states.read().last() {
        *last = Some(*s);
    }
    if !driving.0 {
        return;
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

fn ehc_app(cfg: &MavlinkConfig) -> (App, u16) {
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
        .insert_resource(Driving(true))
        .add_systems(FixedUpdate, driver.in_set(EhcPhase::Control))
        .add_systems(FixedUpdate, record.in_set(EhcPhase::Act));
    (app, port)
}

fn cfg() -> MavlinkConfig {
    MavlinkConfig { connection: "udpin:127.0.0.1:0".into(), ..Default::default() }
}

/// Step the app in real time (30 Hz) until `done` holds; panics naming `what` after [`BOUND_S`].
fn run_until(app: &mut App, what: &str, done: impl Fn(&World) -> bool) {
    let start = Instant::now();
    let mut n = 0u32;
    while !done(app.world()) {
        assert!(
            start.elapsed().as_secs_f64() < BOUND_S,
            "{what}: not within {BOUND_S} s; events {:?}",
            kinds(app.world().resource::<Seen>())
        );
        app.update();
        n += 1;
        let due = start + Duration::from_secs_f64(f64::from(n) / 30.0);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
}

fn kinds(seen: &Seen) -> Vec<String> {
    seen.events.iter().map(|(_, e)| e.kind.clone()).collect()
}

fn has_event(world: &World, kind: &str) -> bool {
    world.resource::<Seen>().events.iter().any(|(_, e)| e.kind == kind)
}

fn reasons<'a>(seen: &'a Seen, kind: &str) -> Vec<&'a str> {
    seen.events.iter().filter(|(_, e)| e.kind == kind).map(|(_, e)| e.reason.as_str()).collect()
}

fn airborne(world: &World) -> bool {
    world.resource::<Seen>().states.iter().any(|s| s.armed && s.position_m.z > 1.5)
}

fn event_unix_s(seen: &Seen, kind: &str) -> Option<f64> {
    seen.events
        .iter()
        .find(|(_, e)| e.kind == kind)
        .map(|(t, _)| t.duration_since(SystemTime::UNIX_EPOCH).unwrap().as_secs_f64())
}

/// The peer's events named `what`.
fn peer_events<'a>(r: &'a Value, what: &str) -> Vec<&'a Value> {
    r["events"].as_array().unwrap().iter().filter(|e| e["what"] == what).collect()
}

fn peer_event_t(r: &Value, what: &str) -> Option<f64> {
    peer_events(r, what).first().and_then(|e| e["t"].as_f64())
}

/// The peer's COMMAND_LONGs other than telemetry-rate requests: (name, confirmation, result).
fn flight_commands(r: &Value) -> Vec<(String, u64, String)> {
    r["commands"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| {
            c["name"] != "MAV_CMD_SET_MESSAGE_INTERVAL" && c["name"] != "MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE"
        })
        .map(|c| {
            (
                c["name"].as_str().unwrap().to_string(),
                c["confirmation"].as_u64().unwrap(),
                c["result"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Why 1: ArduCopter replaces a running GUIDED takeoff by velocity control on any velocity
/// target, and velocity control keeps a landed vehicle at ground idle. So nothing may be streamed
/// from MAV_CMD_NAV_TAKEOFF until the vehicle is airborne; then the sortie flies. Why 9: the link
/// loss is awaited, not assumed after a fixed time.
#[test]
fn ardupilot_takes_off_with_no_setpoint_from_the_takeoff_command_until_airborne_then_the_link_dies() {
    let cfg = MavlinkConfig {
        // Longer than the peer's 1 s heartbeat period plus its loop's jitter, short for the test.
        link_timeout_s: 1.5,
        command_ack_timeout_s: 0.4,
        takeoff_altitude_m: 2.0,
        ..cfg()
    };
    let (mut app, port) = ehc_app(&cfg);
    // The peer ignores the first arm command, so ehc must resend it.
    let peer = Peer::start(port, "ardupilot", &["--drop-arm-acks", "1"]);
    // The peer flies (2, 0.5) m/s body at heading 30°, so in ENU east = 2 sin 30° + 0.5 cos 30°
    // = 1.433, north = 2 cos 30° − 0.5 sin 30° = 1.482: wait until ehc reads it back.
    let flying = Vec2::new(1.433, 1.482);
    let settled = move |s: &VehicleState| {
        s.armed && s.position_m.z > 1.5 && (s.velocity_m_s.truncate() - flying).length() < 0.05
    };
    run_until(&mut app, "airborne and flying forward", |w| w.resource::<Seen>().states.iter().any(settled));
    peer.go_silent();
    run_until(&mut app, "fc_link_lost, in the status too", |w| {
        has_event(w, "fc_link_lost") && !w.resource::<MavlinkStatus>().connected
    });
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let status = app.world().resource::<MavlinkStatus>().clone();

    // What pymavlink decoded from ehc.
    let types = &r["message_types"];
    for t in ["HEARTBEAT", "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_REQUEST_READ"] {
        assert!(types[t].as_u64().unwrap_or(0) > 0, "peer never decoded {t}: {types}");
    }
    assert_eq!(r["receive_errors"], 0, "pymavlink found bad frames from ehc");
    let hb = r["heartbeats"].as_array().unwrap();
    assert!(hb.len() >= 3, "1 Hz heartbeats: {}", hb.len());
    assert_eq!(hb[0]["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(hb[0]["autopilot"], 8, "MAV_AUTOPILOT_INVALID");
    assert_eq!(hb[0]["src"], serde_json::json!([1, 191]));

    let seq = flight_commands(&r);
    let seq: Vec<(&str, u64, &str)> = seq.iter().map(|(n, c, r)| (n.as_str(), *c, r.as_str())).collect();
    assert_eq!(
        seq,
        [
            ("MAV_CMD_DO_SET_MODE", 0, "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", 0, "dropped"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", 1, "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_NAV_TAKEOFF", 0, "MAV_RESULT_ACCEPTED"),
        ],
    );
    let cmds = r["commands"].as_array().unwrap();
    let takeoff = cmds.iter().find(|c| c["name"] == "MAV_CMD_NAV_TAKEOFF").unwrap();
    assert_eq!(takeoff["params"][6], 2.0, "takeoff to 2 m above home");
    assert!(cmds.iter().all(|c| c["target"] == serde_json::json!([1, 1])));
    let intervals = cmds.iter().filter(|c| c["name"] == "MAV_CMD_SET_MESSAGE_INTERVAL").count();
    assert_eq!(intervals, 7, "position, attitude, battery ×2, landed state, GPS, home");

    // The takeoff ran to its end: no setpoint from the command until it was done.
    assert!(peer_events(&r, "takeoff_cancelled").is_empty(), "{}", r["events"]);
    let sent = takeoff["t"].as_f64().unwrap();
    let lift_off = peer_event_t(&r, "lift_off").expect("it left the ground");
    let reached = peer_event_t(&r, "takeoff_reached").expect("the takeoff reached its height");
    assert!(sent < lift_off && lift_off < reached);
    let sp = &r["setpoints"];
    let all = sp["all"].as_array().unwrap();
    let during: Vec<f64> =
        all.iter().map(|s| s["t"].as_f64().unwrap()).filter(|t| (sent..reached).contains(t)).collect();
    assert!(during.is_empty(), "{} setpoints during the takeoff ({sent:.2}..{reached:.2} s)", during.len());
    assert!(status.counters.setpoints_withheld > 0, "{status:?}");
    assert_eq!(r["flight"]["arms"], 1, "one arming, no loop");
    let k = kinds(seen);
    let at = |x: &str| k.iter().position(|y| y == x).unwrap_or_else(|| panic!("no {x} in {k:?}"));
    assert!(at("fc_armed") < at("fc_airborne"), "{k:?}");
    assert!(!k.iter().any(|x| x == "fc_takeoff_failed" || x == "fc_arming_failed"), "{k:?}");

    // Then the stream, at 20 Hz, in the body frame.
    let after: Vec<f64> = all.iter().map(|s| s["t"].as_f64().unwrap()).filter(|t| *t > reached).collect();
    let rate = (after.len() - 1) as f64 / (after.last().unwrap() - after[0]);
    assert!((18.0..=22.0).contains(&rate), "configured 20 Hz, got {rate}");
    assert_eq!(sp["type_masks"], serde_json::json!([1479]), "velocity + yaw rate only");
    assert_eq!(sp["frames"], serde_json::json!([8]), "MAV_FRAME_BODY_NED");
    assert_eq!(sp["targets"], serde_json::json!([[1, 1]]));
    let last = &sp["last"];
    assert_eq!(
        (last["vx"].as_f64(), last["vy"].as_f64(), last["vz"].as_f64()),
        (Some(2.0), Some(0.5), Some(0.0))
    );
    assert!((last["yaw_rate"].as_f64().unwrap() - 0.1).abs() < 1e-6);
    // The climb that asked for arming was streamed before the takeoff command, none during it.
    let climbs: Vec<f64> = all.iter().filter(|s| s["vz"] == -1.0).map(|s| s["t"].as_f64().unwrap()).collect();
    assert!(!climbs.is_empty() && climbs[0] < sent, "{climbs:?}");
    assert_eq!(r["final"]["armed"], true);

    // What ehc decoded from pymavlink: the velocity (awaited above), heading, position, battery.
    let moving = *seen.states.iter().find(|s| settled(s)).unwrap();
    assert!((moving.heading_rad - 30f32.to_radians()).abs() < 1e-4);
    assert!(moving.armed && !moving.landed);
    assert!(
        moving.position_m.z > 1.5 && moving.position_m.x > 0.0 && moving.position_m.y > 0.0,
        "{moving:?}"
    );
    assert!((moving.battery.voltage_v - 24.1).abs() < 1e-4 && (moving.battery.remaining - 0.87).abs() < 1e-4);
    let first = seen.states.first().unwrap();
    assert!(first.landed && !first.armed, "{first:?}");

    // The silence: fc_link_lost no sooner than the timeout after the last heartbeat.
    let last_hb = r["unix_t0"].as_f64().unwrap() + r["last_heartbeat_sent_s"].as_f64().unwrap();
    let delay = event_unix_s(seen, "fc_link_lost").unwrap() - last_hb;
    assert!((1.5..3.0).contains(&delay), "link lost {delay:.3} s after the last heartbeat (timeout 1.5 s)");
    assert!(!status.connected && status.counters.link_losses == 1, "{status:?}");
}

/// Why 1, the failure: a takeoff that never leaves the ground is a failed takeoff, said once,
/// and not tried again while the climb is still asked (ArduPilot then disarms by itself after
/// DISARM_DELAY; today's code re-armed and re-tried 8–9 times).
#[test]
fn a_takeoff_that_never_leaves_the_ground_is_failed_once_and_not_retried() {
    let cfg = MavlinkConfig { takeoff_timeout_s: 3.0, arm_retry_after_s: 0.5, ..cfg() };
    let (mut app, port) = ehc_app(&cfg);
    let peer = Peer::start(port, "ardupilot", &["--takeoff-stuck", "--param", "DISARM_DELAY=5"]);
    run_until(&mut app, "fc_takeoff_failed", |w| has_event(w, "fc_takeoff_failed"));
    // The autopilot's own disarm, then three more heartbeats' worth of chances to re-arm.
    run_until(&mut app, "the autopilot's disarm", |w| {
        has_event(w, "fc_armed") && w.resource::<Seen>().states.last().is_some_and(|s| !s.armed)
    });
    let heard = app.world().resource::<MavlinkStatus>().counters.heartbeats_received;
    run_until(&mut app, "3 more heartbeats", |w| {
        w.resource::<MavlinkStatus>().counters.heartbeats_received >= heard + 3
    });
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let failed = reasons(seen, "fc_takeoff_failed");
    assert_eq!(failed.len(), 1, "{:?}", kinds(seen));
    assert!(failed[0].contains("not airborne 3 s after the takeoff was accepted"), "{failed:?}");
    assert_eq!(r["flight"]["arms"], 1, "armed once, no loop: {:?}", flight_commands(&r));
    let takeoffs = flight_commands(&r).iter().filter(|c| c.0 == "MAV_CMD_NAV_TAKEOFF").count();
    assert_eq!(takeoffs, 1);
    assert_eq!(app.world().resource::<MavlinkStatus>().arming, "TakeoffFailed");
    assert_eq!(peer_events(&r, "disarm")[0]["why"], "DISARM_DELAY");
    // Nothing was streamed into the takeoff (the velocity target would have cancelled it) until
    // it was given up; then the stream holds the landed vehicle at ground idle.
    let accepted = peer_event_t(&r, "takeoff_accepted").unwrap();
    if let Some(cancelled) = peer_event_t(&r, "takeoff_cancelled") {
        assert!(cancelled - accepted >= 2.9, "a setpoint {:.2} s into the takeoff", cancelled - accepted);
    }
}

/// Why 1, the other failure: the vehicle disarms during the takeoff.
#[test]
fn a_disarm_during_the_takeoff_is_a_failed_takeoff() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(port, "ardupilot", &["--disarm-in-takeoff", "1.5", "--takeoff-stuck"]);
    run_until(&mut app, "fc_takeoff_failed", |w| has_event(w, "fc_takeoff_failed"));
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let failed = reasons(seen, "fc_takeoff_failed");
    assert!(failed.len() == 1 && failed[0].contains("disarmed during the takeoff"), "{failed:?}");
    assert_eq!(r["flight"]["arms"], 1, "{:?}", flight_commands(&r));
}

/// Why 2: until its EKF has an origin ArduPilot sends GLOBAL_POSITION_INT at 0°, 0° (8 900 km
/// from the farm); that is no position: nothing is published, nothing arms, and the log says
/// what is missing.
#[test]
fn no_position_is_published_or_armed_on_before_the_ekf_origin() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(port, "ardupilot", &["--origin-after", "3"]);
    run_until(&mut app, "airborne", airborne);
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let origin = peer_event_t(&r, "origin").expect("the peer's origin");
    let far = seen.states.iter().filter(|s| s.position_m.truncate().length() > 1000.0).count();
    assert_eq!(far, 0, "{far} vehicle states far from the farm: {:?}", seen.states.first());
    let incomplete = reasons(seen, "fc_state_incomplete");
    assert!(incomplete.iter().any(|r| r.contains("EKF origin")), "{incomplete:?}");
    assert!(has_event(app.world(), "fc_state_complete"));
    let cmds = r["commands"].as_array().unwrap();
    let mode = cmds.iter().find(|c| c["name"] == "MAV_CMD_DO_SET_MODE").unwrap()["t"].as_f64().unwrap();
    assert!(mode >= origin, "GUIDED asked at {mode:.2} s, before the origin at {origin:.2} s");
    assert!(
        flight_commands(&r).iter().all(|c| c.2 != "MAV_RESULT_DENIED"),
        "no arming refused for want of a position: {:?}",
        flight_commands(&r)
    );
}

/// Why 3: a battery not yet reported is unknown, not empty: no state carries a charge before
/// the first SYS_STATUS.
#[test]
fn the_battery_is_unknown_until_the_first_sys_status() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(port, "ardupilot", &["--battery-after", "3"]);
    run_until(&mut app, "airborne", airborne);
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    assert!(!seen.states.is_empty());
    let unknown = seen.states.iter().filter(|s| (s.battery.remaining - 0.87).abs() > 1e-4).count();
    assert_eq!(
        unknown, 0,
        "{unknown} states with a battery the autopilot never reported: {:?}",
        seen.states[0]
    );
    let incomplete = reasons(seen, "fc_state_incomplete");
    assert!(incomplete.iter().any(|r| r.contains("battery")), "{incomplete:?}");
    assert!(r["message_types"]["COMMAND_LONG"].as_u64().unwrap() > 0);
}

/// Why 7: the failsafe parameters are read at start, and each unsafe one is named with what to
/// set; safe ones are quiet. ArduPilot's defaults are unsafe for a companion computer.
#[test]
fn failsafe_parameters_are_read_at_start_and_the_unsafe_ones_named() {
    let (mut app, port) = ehc_app(&cfg());
    app.insert_resource(Driving(false));
    let peer = Peer::start(port, "ardupilot", &[]);
    run_until(&mut app, "fc_params_read", |w| has_event(w, "fc_params_read"));
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let unsafe_ = reasons(seen, "fc_param_unsafe");
    assert_eq!(unsafe_.len(), 3, "{unsafe_:?}");
    assert!(unsafe_.iter().any(|w| w.contains("SYSID_MYGCS = 255") && w.contains("set SYSID_MYGCS = 1")));
    assert!(unsafe_.iter().any(|w| w.contains("FS_GCS_ENABLE = 0")));
    assert!(unsafe_.iter().any(|w| w.contains("GUID_TIMEOUT = 3")));
    let asked: Vec<&str> =
        r["params_requested"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    for p in ["SYSID_MYGCS", "FS_GCS_ENABLE", "GUID_TIMEOUT"] {
        assert!(asked.contains(&p), "{asked:?}");
    }

    let (mut app, port) = ehc_app(&cfg());
    app.insert_resource(Driving(false));
    let peer = Peer::start(
        port,
        "ardupilot",
        &["--param", "SYSID_MYGCS=1", "--param", "FS_GCS_ENABLE=1", "--param", "GUID_TIMEOUT=0.5"],
    );
    run_until(&mut app, "fc_params_read", |w| has_event(w, "fc_params_read"));
    peer.finish();
    let seen = app.world().resource::<Seen>();
    assert!(reasons(seen, "fc_param_unsafe").is_empty(), "{:?}", reasons(seen, "fc_param_unsafe"));

    // PX4 sends integer parameters bytewise: COM_OBL_RC_ACT = 7 (disarm) must read as 7.
    let (mut app, port) = ehc_app(&cfg());
    app.insert_resource(Driving(false));
    let peer = Peer::start(port, "px4", &["--param", "COM_OBL_RC_ACT=7"]);
    run_until(&mut app, "fc_params_read", |w| has_event(w, "fc_params_read"));
    peer.finish();
    let seen = app.world().resource::<Seen>();
    let unsafe_ = reasons(seen, "fc_param_unsafe");
    assert!(unsafe_.len() == 1 && unsafe_[0].contains("COM_OBL_RC_ACT = 7"), "{unsafe_:?}");
    assert!(reasons(seen, "fc_params_read")[0].contains("COM_OF_LOSS_T = 1"));
}

/// Flies until the ArduPilot takeoff is done and the stream flies the vehicle forward.
fn flying_forward(w: &World) -> bool {
    has_event(w, "fc_airborne")
        && w.resource::<Seen>().states.iter().any(|s| s.velocity_m_s.truncate().length() > 1.0)
}

/// Why 7, what a dead ehc leaves: GUIDED flies the last velocity for GUID_TIMEOUT, then hovers,
/// still in GUIDED; with SYSID_MYGCS = ehc's system id and FS_GCS_ENABLE = 1 it is an RTL
/// FS_GCS_TIMEOUT after ehc's last heartbeat (the peer's model of ArduCopter).
#[test]
fn with_sysid_mygcs_set_a_dead_ehc_is_an_rtl() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(
        port,
        "ardupilot",
        &["--param", "SYSID_MYGCS=1", "--param", "FS_GCS_ENABLE=1", "--exit-on", "gcs_failsafe"],
    );
    run_until(&mut app, "flying forward", flying_forward);
    drop(app);
    let r = peer.wait_exit();
    let last_sp = r["setpoints"]["last_t"].as_f64().unwrap();
    let timeout = peer_event_t(&r, "setpoint_timeout").expect("GUID_TIMEOUT");
    assert!(
        (3.0..3.5).contains(&(timeout - last_sp)),
        "hover {:.2} s after the last setpoint",
        timeout - last_sp
    );
    let fs = peer_events(&r, "gcs_failsafe");
    assert_eq!(fs.len(), 1, "{}", r["events"]);
    let silent = fs[0]["silent_s"].as_f64().unwrap();
    assert!(
        (5.0..6.5).contains(&silent),
        "RTL after {silent:.1} s without ehc's heartbeat (FS_GCS_TIMEOUT 5 s)"
    );
    assert_eq!(peer_events(&r, "mode").last().unwrap()["custom_mode"], 6, "RTL");
}

/// Why 7, the default: SYSID_MYGCS = 255 is not ehc, so even with FS_GCS_ENABLE = 1 the GCS
/// failsafe never fires; the vehicle hovers in GUIDED (watched to 4 s past GUID_TIMEOUT, beyond
/// FS_GCS_TIMEOUT after ehc's last heartbeat).
#[test]
fn without_sysid_mygcs_a_dead_ehc_leaves_the_vehicle_hovering_in_guided() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(
        port,
        "ardupilot",
        &["--param", "FS_GCS_ENABLE=1", "--exit-on", "setpoint_timeout", "--exit-on-delay", "4"],
    );
    run_until(&mut app, "flying forward", flying_forward);
    drop(app);
    let r = peer.wait_exit();
    assert!(peer_events(&r, "gcs_failsafe").is_empty(), "{}", r["events"]);
    assert_eq!(r["final"]["custom_mode"], 4, "still GUIDED");
    assert_eq!(r["final"]["armed"], true);
}

/// The PX4 profile: OFFBOARD only after the stream, then it arms and climbs on the setpoints.
#[test]
fn px4_accepts_offboard_only_after_the_stream_and_takes_off_on_the_setpoints() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(port, "px4", &[]);
    run_until(&mut app, "airborne", airborne);
    let r = peer.finish();
    let seen = app.world().resource::<Seen>();
    let seq = flight_commands(&r);
    let seq: Vec<(&str, &str)> = seq.iter().map(|(n, _, r)| (n.as_str(), r.as_str())).collect();
    // The default 1.5 s of streaming satisfies PX4's "more than a second" on the first try.
    assert_eq!(
        seq,
        [
            ("MAV_CMD_DO_SET_MODE", "MAV_RESULT_ACCEPTED"),
            ("MAV_CMD_COMPONENT_ARM_DISARM", "MAV_RESULT_ACCEPTED")
        ]
    );
    let cmds = r["commands"].as_array().unwrap();
    let mode = cmds.iter().find(|c| c["name"] == "MAV_CMD_DO_SET_MODE").unwrap();
    assert_eq!((mode["params"][0].as_f64(), mode["params"][1].as_f64()), (Some(1.0), Some(6.0)), "OFFBOARD");
    let first_sp = r["setpoints"]["first_t"].as_f64().unwrap();
    let mode_t = mode["t"].as_f64().unwrap();
    assert!(mode_t - first_sp > 1.0, "OFFBOARD asked {:.2} s into the stream", mode_t - first_sp);
    assert!(r["setpoints"]["rate_hz"].as_f64().unwrap() >= 10.0);
    assert_eq!(r["final"]["armed"], true);
    assert_eq!(r["final"]["custom_mode"], 6 << 16);
    let k = kinds(seen);
    assert!(k.iter().any(|x| x == "fc_armed"), "{k:?}");
    assert!(!k.iter().any(|x| x == "fc_mode_refused" || x == "fc_arming_failed"), "{k:?}");
    assert!(peer_event_t(&r, "lift_off").is_some(), "{}", r["events"]);
}

/// The PX4 profile's offboard-loss rule: the autonomy stops, the stream stops after the hold,
/// and COM_OF_LOSS_T later PX4 leaves OFFBOARD for its loss action; ehc reports the mode lost.
#[test]
fn px4_leaves_offboard_when_the_stream_stops() {
    let (mut app, port) = ehc_app(&cfg());
    let peer = Peer::start(port, "px4", &[]);
    run_until(&mut app, "airborne", airborne);
    app.insert_resource(Driving(false));
    run_until(&mut app, "fc_mode_lost", |w| has_event(w, "fc_mode_lost"));
    let r = peer.finish();
    let loss = peer_event_t(&r, "offboard_loss").expect("offboard loss");
    let last_sp = r["setpoints"]["last_t"].as_f64().unwrap();
    assert!(
        (1.0..2.5).contains(&(loss - last_sp)),
        "offboard lost {:.2} s after the last setpoint",
        loss - last_sp
    );
    assert_eq!(r["final"]["custom_mode"], (4 << 16) | (3 << 24), "AUTO LOITER (COM_OBL_RC_ACT 0)");
    let lost = reasons(app.world().resource::<Seen>(), "fc_mode_lost");
    assert!(lost[0].contains("OFFBOARD"), "{lost:?}");
}

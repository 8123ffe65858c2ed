//! `ehc run` end to end with all three hardware paths faked by real transports: an autopilot
//! played by pymavlink (`plugins/ehc_mavlink/tests/mavlink_peer.py`, which ehc did not write,
//! as ArduCopter or PX4 by its `--profile`) on UDP loopback, the XBee as a pty pair carrying
//! sealed collar reports, and the camera as a video file (Debian opencv-doc's vtest.avi). A
//! collar reports from inside the farm; the ground base dispatches; the drone arms and takes off
//! (PX4: setpoint stream, OFFBOARD, arm; ArduPilot: GUIDED, arm, NAV_TAKEOFF, no setpoint until
//! airborne), flies to the tag, switches the camera on and runs the detector and tracker on the
//! frames, finds no elephant (vtest shows people), gives up, flies home, lands and disarms;
//! `--once` then ends the run. A waypoint patrol flies the same way in `mode = "waypoints"`.
//! The tests assert on what the autopilot decoded and did and on ehc's own log.
//!
//! pymavlink comes from `scripts/setup.sh` (`vendor/pymavlink-venv`) or `EHC_PYTHON`; without it
//! the test fails naming the setup script.
use crate::common;

use std::fs::File;
use std::io::Write;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ehc_core::messages::FixQuality;
use ehc_core::world::GeoOrigin;
use ehc_gps::geodesy::EnuFrame;
use ehc_tag_radio::xbee::ReceivePacket;
use ehc_tag_radio::{ApiMode, TagKey, TagPayload, WakeState, XbeeFrame};
use serde_json::Value;

const BASE: GeoOrigin = GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 };
/// Tag 1's key in configs/default.toml.
const TAG1_KEY: &str = "5f1c0d2e9a8b7c6d5e4f30211203f4e5d6c7b8a99a8b7c6d5e4f302112030405";
/// Where the collar is, ENU metres from the base (inside the 500 m farm).
const TAG_AT: [f64; 2] = [45.0, 30.0];

fn python() -> PathBuf {
    let python = std::env::var_os("EHC_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("vendor/pymavlink-venv/bin/python"),
        PathBuf::from,
    );
    let ok = Command::new(&python)
        .args(["-c", "import pymavlink.mavutil"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(ok, "no Python with pymavlink at {}: run scripts/setup.sh or set EHC_PYTHON", python.display());
    python
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The XBee: a pty pair; ehc opens the slave, the test writes the collar's frames to the master.
fn pty() -> (File, String, OwnedFd) {
    let pair = nix::pty::openpty(None, None).expect("openpty");
    let path = nix::unistd::ttyname(&pair.slave).expect("ttyname");
    (File::from(pair.master), path.to_string_lossy().into_owned(), pair.slave)
}

/// Waits until ehc has opened the pty's slave end and made it raw (until then the line
/// discipline would cook the bytes: CR to NL, echo).
fn wait_until_raw(slave: &OwnedFd) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        let t = nix::sys::termios::tcgetattr(slave).expect("tcgetattr");
        if !t.local_flags.contains(nix::sys::termios::LocalFlags::ICANON) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("ehc did not open the XBee's pty within 30 s");
}

/// Writes one sealed report from tag 1 at [`TAG_AT`] every second until `stop`, once ehc has
/// opened the port.
fn collar(mut master: File, slave: OwnedFd, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u32> {
    std::thread::spawn(move || {
        wait_until_raw(&slave);
        let key = TagKey::from_hex(TAG1_KEY).unwrap();
        let fix =
            EnuFrame::at_origin(&BASE).enu_to_geodetic(nalgebra::Vector3::new(TAG_AT[0], TAG_AT[1], 0.0));
        let mut sequence = 0;
        while !stop.load(Ordering::Relaxed) {
            sequence += 1;
            let payload = TagPayload {
                tag_id: 1,
                sequence,
                gps_time_unix_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap()
                    .as_secs() as u32,
                lat_e7: (fix.lat_deg * 1e7).round() as i32,
                lon_e7: (fix.lon_deg * 1e7).round() as i32,
                alt_cm: 18_000,
                hdop_centi: 110,
                satellites: 9,
                fix: FixQuality::Gps,
                battery_mv: 3900,
                wake: WakeState::Awake,
            };
            let frame = XbeeFrame::ReceivePacket(ReceivePacket {
                src_addr64: 0x0013_A200_4000_0001,
                src_addr16: 0x0001,
                options: 0x01,
                payload: payload.seal(&key).to_vec(),
            });
            // A write error means ehc closed the port: the run is over.
            if master.write_all(&frame.encode(ApiMode::Escaped).unwrap()).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_secs(1));
        }
        sequence
    })
}

fn wait_with_timeout(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// What one `ehc run` against the fakes left behind.
struct Flight {
    /// `events.jsonl`.
    events: Vec<Value>,
    /// `run.json`.
    run: Value,
    /// The autopilot's report.
    peer: Value,
    /// ehc's console.
    stdout: String,
    /// Collar reports written to the pty.
    reports_sent: u32,
}

impl Flight {
    fn kinds(&self) -> Vec<&str> {
        self.events.iter().map(|e| e["kind"].as_str().unwrap()).collect()
    }
}

/// Runs `ehc run EHC_ARGS` (with `extra_toml` overlaid) against the pymavlink autopilot as
/// `profile` (with `PEER_ARGS`), a pty XBee carrying tag 1's reports from [`TAG_AT`], and
/// vtest.avi as the camera.
fn fly(
    tag: &str,
    profile: &str,
    mode: &str,
    ehc_args: &[&str],
    peer_args: &[&str],
    extra_toml: &str,
) -> Flight {
    assert!(Path::new(common::VTEST).exists(), "{} missing: run scripts/setup.sh", common::VTEST);
    let dir = common::temp_dir(tag);
    let port = free_udp_port();
    let (master, slave_path, _slave) = pty();
    let overlay = format!(
        r#"
[scenario]
name = "hardware-e2e"
description = "ehc run against pymavlink, a pty XBee and a video file"
duration_s = 120.0
stop_when_landed = true

[world]
home_m = [0.0, 0.0]

[mavlink]
connection = "udpin:127.0.0.1:{port}"

[tag_radio.serial]
path = "{slave_path}"

[camera]
source = "file:{vtest}"
loop_file = true

[detector]
backend = "onnx"

[sim.camera]
output = "pixels"

[mission]
mode = "{mode}"
landing_speed_m_s = 1.5

[mission.herd]
cruise_altitude_m = 10.0
herd_altitude_m = 8.0
search_after_s = 3.0
acquire_timeout_s = 6.0
# The video has no elephants and the fake collar reports every second: the sortie is to end in
# Acquire, so the drone must not herd on the collar (`tag_only_after_s`), and the collar counts
# as stale between its reports (a fresh collar keeps Acquire from giving up).
tag_only_after_s = 3600.0
tag_stale_after_s = 0.5

[mission.failsafe]
min_altitude_m = 5.0
{extra_toml}
"#,
        vtest = common::VTEST
    );
    let config = dir.join("hardware-e2e.toml");
    std::fs::write(&config, overlay).unwrap();
    let out = dir.join("out");

    let mut ehc = Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(["run"])
        .args(ehc_args)
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start ehc run");
    // ehc binds its UDP port and opens the pty first thing; then the autopilot and the collar.
    std::thread::sleep(Duration::from_millis(1500));
    let report = dir.join("peer.json");
    let mut peer = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("plugins/ehc_mavlink/tests/mavlink_peer.py"))
        .args(["--connect", &format!("udpout:127.0.0.1:{port}"), "--profile", profile])
        .args(["--duration", "140", "--fly-yaw", "--exit-after-landing", "3"])
        .args(peer_args)
        .arg("--report")
        .arg(&report)
        .spawn()
        .expect("start mavlink_peer.py");
    let stop = Arc::new(AtomicBool::new(false));
    let reporter = collar(master, _slave.try_clone().unwrap(), stop.clone());

    let status = wait_with_timeout(&mut ehc, Duration::from_secs(170), "ehc run");
    stop.store(true, Ordering::Relaxed);
    let reports_sent = reporter.join().unwrap();
    let peer_status = wait_with_timeout(&mut peer, Duration::from_secs(30), "mavlink_peer.py");
    let output = ehc.wait_with_output().unwrap();
    let (stdout, stderr) = common::text(&output);
    assert!(status.success(), "ehc run failed: {status}\n{stdout}\n{stderr}");
    assert!(peer_status.success(), "the peer failed: {peer_status}");
    let events: Vec<Value> = std::fs::read_to_string(out.join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let run: Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let peer: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    Flight { events, run, peer, stdout, reports_sent }
}

#[test]
fn a_short_sortie_runs_end_to_end_on_fake_devices() {
    let f = fly("hardware-run", "px4", "herd", &["--once", "--duration", "150"], &[], "");
    let Flight { events, run, peer: p, stdout, reports_sent } = &f;
    let reports_sent = *reports_sent;
    // ehc's log: the whole sortie, in order, every line with its reason.
    let kinds = f.kinds();
    let at = |k: &str| kinds.iter().position(|x| *x == k).unwrap_or_else(|| panic!("no {k} in {kinds:?}"));
    let order = ["fc_connected", "dispatch", "transit", "acquire", "target_not_found", "land", "landed"];
    let positions: Vec<usize> = order.iter().map(|k| at(k)).collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "{kinds:?}");
    assert!(at("fc_armed") < at("transit"), "{kinds:?}");
    assert!(events.iter().all(|e| !e["reason"].as_str().unwrap().is_empty()));
    assert!(!kinds.iter().any(|k| k.starts_with("fc_link") || *k == "fc_mode_lost"), "{kinds:?}");

    // ehc's summary: every device was used.
    assert_eq!(run["ended_because"], "mission_over", "{run:#}");
    assert_eq!(run["final_state"], "Idle");
    assert_eq!(run["sorties_completed"], 1);
    assert_eq!(run["failsafes"], serde_json::json!([]));
    let d = &run["devices"];
    assert!(d["tag_reports"].as_u64().unwrap() >= 3, "{d:#}");
    assert!(d["tag_reports"].as_u64().unwrap() <= u64::from(reports_sent));
    assert_eq!(d["tag_packets_rejected"], 0);
    assert!(d["camera_frames_published"].as_u64().unwrap() >= 30, "{d:#}");
    assert!(d["detector_runs"].as_u64().unwrap() >= 5, "{d:#}");
    // vtest's pedestrians are tracked (as persons: not a target).
    assert!(d["max_tracks"].as_u64().unwrap() >= 1, "{d:#}");
    assert_eq!(d["fc_firmware"], "PX4");
    let [sent, accepted, failed] = [0, 1, 2].map(|i| d["fc_commands"][i].as_u64().unwrap());
    assert!(accepted >= 2 && sent >= accepted && failed == 0, "{d:#}");
    // The console says it too.
    assert!(stdout.contains("ended by mission_over") && stdout.contains("Land → Idle"), "{stdout}");
    assert!(run["vehicle"]["landed"].as_bool().unwrap() && !run["vehicle"]["armed"].as_bool().unwrap());

    // What the autopilot decoded: the PX4 sequence, the stream, and the flight it flew.
    let names: Vec<&str> =
        p["commands"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    let set_mode = names.iter().position(|n| *n == "MAV_CMD_DO_SET_MODE").expect("mode change");
    let arm = names.iter().position(|n| *n == "MAV_CMD_COMPONENT_ARM_DISARM").expect("arm");
    assert!(set_mode < arm, "{names:?}");
    let sp = &p["setpoints"];
    assert_eq!(sp["type_masks"], serde_json::json!([1479]), "velocity + yaw rate only");
    assert_eq!(sp["frames"], serde_json::json!([8]), "MAV_FRAME_BODY_NED");
    assert!(sp["rate_hz"].as_f64().unwrap() >= 10.0, "{}", sp["rate_hz"]);
    let f = &p["flight"];
    assert!(f["max_up_m"].as_f64().unwrap() > 8.0, "{f}");
    let reached = f["max_distance_m"].as_f64().unwrap();
    assert!(reached > 15.0, "it flew toward the tag: {reached} m");
    let fin = &p["final"];
    assert!(!fin["armed"].as_bool().unwrap() && fin["up_m"].as_f64().unwrap() < 0.2, "{fin}");
    let home_error = fin["north_m"].as_f64().unwrap().hypot(fin["east_m"].as_f64().unwrap());
    assert!(home_error < 2.5, "landed {home_error:.1} m from home");
    assert_eq!(p["receive_errors"], 0);
    // The mission's gimbal pitch reached the autopilot's gimbal manager (MAVLink gimbal v2).
    assert!(names.contains(&"MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE"), "{names:?}");
    let pitchyaw = p["message_types"]["GIMBAL_MANAGER_SET_PITCHYAW"].as_u64().unwrap_or(0);
    assert!(pitchyaw >= 50, "{pitchyaw} GIMBAL_MANAGER_SET_PITCHYAW decoded");
}

#[test]
fn an_autopilot_gone_silent_in_flight_is_a_lost_link_and_the_mission_stops_commanding() {
    // The autopilot stops sending 10 s in (after take-off); ehc must say so within
    // `link_timeout_s` (3 s), go to LinkLost, and stop streaming setpoints.
    let silent_after = 10.0;
    let f = fly(
        "hardware-link-lost",
        "px4",
        "herd",
        &["--duration", "22"],
        &["--silent-after", "10", "--duration", "24"],
        "",
    );
    let kinds = f.kinds();
    let at = |k: &str| kinds.iter().position(|x| *x == k).unwrap_or_else(|| panic!("no {k} in {kinds:?}"));
    assert!(at("fc_armed") < at("fc_link_lost"), "{kinds:?}");
    let lost: Vec<&Value> = f.events.iter().filter(|e| e["kind"] == "fc_link_lost").collect();
    // The backend's event and the mission's transition, which quotes it.
    assert_eq!(lost.len(), 2, "{kinds:?}");
    let mission = lost[1]["reason"].as_str().unwrap();
    assert!(mission.contains("→ LinkLost") && mission.contains("HEARTBEAT"), "{mission}");
    assert_eq!(f.run["final_state"], "LinkLost", "{:#}", f.run);
    assert_eq!(f.run["ended_because"], "duration");
    assert!(f.run["failsafes"].as_array().unwrap().iter().any(|x| x == "fc_link_lost"), "{:#}", f.run);
    assert_eq!(f.run["devices"]["fc_connected"], false);
    // Measured on the autopilot's clock: the link was declared lost 3-4.5 s after its last
    // heartbeat, and the stream stopped within the hold time after that.
    let p = &f.peer;
    let last_heartbeat = p["last_heartbeat_sent_s"].as_f64().unwrap();
    assert!(last_heartbeat <= silent_after && last_heartbeat > silent_after - 1.1, "{last_heartbeat}");
    let last_setpoint = p["setpoints"]["last_t"].as_f64().unwrap();
    assert!(last_setpoint > silent_after, "it was streaming when the link went: {last_setpoint}");
    assert!(last_setpoint < last_heartbeat + 3.0 + 1.5 + 0.5 + 0.5, "still streaming at {last_setpoint} s");
    assert!(p["flight"]["max_up_m"].as_f64().unwrap() > 5.0);
    assert!(f.stdout.contains("ended by duration"), "{}", f.stdout);
}

/// The peer's events named `what`.
fn peer_events<'a>(peer: &'a Value, what: &str) -> Vec<&'a Value> {
    peer["events"].as_array().unwrap().iter().filter(|e| e["what"] == what).collect()
}

fn peer_t(peer: &Value, what: &str) -> f64 {
    peer_events(peer, what).first().unwrap_or_else(|| panic!("no {what} in {}", peer["events"]))["t"]
        .as_f64()
        .unwrap()
}

/// Event `kind`'s mission time, the `n`-th of that kind.
fn event_t(events: &[Value], kind: &str, n: usize) -> f64 {
    events.iter().filter(|e| e["kind"] == kind).nth(n).unwrap_or_else(|| panic!("no {kind} #{n}"))["time_s"]
        .as_f64()
        .unwrap()
}

/// The same sortie against the ArduCopter profile, booting as ArduPilot does: no EKF origin
/// (0°, 0°) for 4 s, no SYS_STATUS for 3 s. Why 1: the takeoff is not cancelled by a setpoint;
/// Why 2, 3: nothing dispatches or arms before the state is complete, and no battery failsafe
/// fires on a battery never reported; Why 5: each transition once, one sortie.
#[test]
fn the_same_sortie_flies_against_ardupilot() {
    let f = fly(
        "hardware-ardupilot",
        "ardupilot",
        "herd",
        &["--once", "--duration", "150"],
        &["--origin-after", "4", "--battery-after", "3"],
        "",
    );
    let kinds = f.kinds();
    let at = |k: &str| kinds.iter().position(|x| *x == k).unwrap_or_else(|| panic!("no {k} in {kinds:?}"));
    let order =
        ["fc_state_complete", "dispatch", "fc_armed", "fc_airborne", "transit", "acquire", "land", "landed"];
    let positions: Vec<usize> = order.iter().map(|k| at(k)).collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "{kinds:?}");
    for once in ["dispatch", "transit", "acquire", "land", "landed", "fc_armed"] {
        assert_eq!(kinds.iter().filter(|k| **k == once).count(), 1, "{once}: {kinds:?}");
    }
    assert!(!kinds.iter().any(|k| k.starts_with("fc_takeoff_failed") || *k == "takeoff_failed"), "{kinds:?}");
    let run = &f.run;
    assert_eq!(run["ended_because"], "mission_over", "{run:#}");
    assert_eq!(run["final_state"], "Idle");
    assert_eq!(run["sorties_completed"], 1);
    assert_eq!(run["failsafes"], serde_json::json!([]));
    assert_eq!(run["devices"]["fc_firmware"], "ArduPilot");
    let p = &f.peer;
    assert!(peer_events(p, "takeoff_cancelled").is_empty(), "{}", p["events"]);
    assert_eq!(p["flight"]["arms"], 1);
    assert!(p["flight"]["max_up_m"].as_f64().unwrap() > 8.0);
    assert_eq!(peer_events(p, "disarm")[0]["why"], "DISARM_DELAY");
    // Nothing was asked of the autopilot before its origin.
    let origin = peer_t(p, "origin");
    let first =
        p["commands"].as_array().unwrap().iter().find(|c| c["name"] == "MAV_CMD_DO_SET_MODE").unwrap();
    assert!(first["t"].as_f64().unwrap() > origin, "GUIDED asked before the EKF origin");
    // The startup check named ArduPilot's unsafe defaults.
    assert_eq!(f.events.iter().filter(|e| e["kind"] == "fc_param_unsafe").count(), 3, "{kinds:?}");
}

/// A waypoint patrol against the ArduCopter profile at its 10 Hz telemetry. Why 4: a 3 s hold
/// lasts 3 s; Why 6: `--once` ends the run and `run.json` describes it.
#[test]
fn a_waypoint_patrol_holds_its_seconds_and_once_ends_it() {
    let waypoints = r#"
[[mission.waypoints]]
position_m = [0.0, 0.0, 10.0]
hold_s = 3.0

[[mission.waypoints]]
position_m = [30.0, 0.0, 10.0]

[[mission.waypoints]]
position_m = [30.0, 0.0, 0.0]
land = true
"#;
    let f =
        fly("hardware-waypoints", "ardupilot", "waypoints", &["--once", "--duration", "150"], &[], waypoints);
    let kinds = f.kinds();
    let run = &f.run;
    assert_eq!(run["ended_because"], "mission_over", "{run:#}\n{kinds:?}");
    assert_eq!(run["final_state"], "waypoints complete");
    let v = &run["vehicle"];
    assert!(v["landed"].as_bool().unwrap() && !v["armed"].as_bool().unwrap(), "{run:#}");
    assert!((v["position_m"][0].as_f64().unwrap() - 30.0).abs() < 3.0, "{v}");
    assert!((v["battery"].as_f64().unwrap() - 0.87).abs() < 1e-3, "{v}");
    let wanted = ["waypoint_reached", "hold_done", "waypoint_reached", "landed", "mission_complete"];
    let mission: Vec<&str> = kinds.iter().copied().filter(|k| wanted.contains(k)).collect();
    assert_eq!(mission, wanted, "{kinds:?}");
    let held = event_t(&f.events, "hold_done", 0) - event_t(&f.events, "waypoint_reached", 0);
    assert!((held - 3.0).abs() < 0.3, "a 3 s hold lasted {held:.2} s");
    let p = &f.peer;
    assert!(peer_events(p, "takeoff_cancelled").is_empty(), "{}", p["events"]);
    // ArduCopter's DISARM_DELAY after the touchdown.
    let disarm = peer_events(p, "disarm");
    assert_eq!(disarm[0]["why"], "DISARM_DELAY");
    let delay = disarm[0]["t"].as_f64().unwrap() - peer_t(p, "touchdown");
    assert!((9.9..11.0).contains(&delay), "disarmed {delay:.1} s after the touchdown");
}

/// `ehc run` with `extra` TOML overlaid on a config whose devices exist (a pty XBee, the
/// video file); returns its stderr after it fails.
fn run_fails_with(tag: &str, extra: &str) -> String {
    let dir = common::temp_dir(tag);
    let (_master, slave_path, _slave) = pty();
    let mut table: toml::Table = format!(
        "[mavlink]\nconnection = \"udpin:127.0.0.1:0\"\n[tag_radio.serial]\npath = \"{slave_path}\"\n\
         [camera]\nsource = \"file:{}\"\n[detector]\nbackend = \"onnx\"\n[sim.camera]\noutput = \"pixels\"\n",
        common::VTEST
    )
    .parse()
    .unwrap();
    ehc_core::config::merge_tables(&mut table, extra.parse().unwrap());
    let config = dir.join("c.toml");
    std::fs::write(&config, toml::to_string(&table).unwrap()).unwrap();
    let out = dir.join("out");
    let o = common::ehc(&[
        "run",
        "--duration",
        "5",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (_, stderr) = common::text(&o);
    assert!(!o.status.success(), "{tag}: ehc run should have failed");
    assert_eq!(stderr.matches("error:").count(), 1, "{stderr}");
    stderr
}

#[test]
fn a_missing_device_or_the_simulated_detector_is_a_clear_error() {
    let e = run_fails_with("hw-no-xbee", "[tag_radio.serial]\npath = \"/dev/ehc-no-such-xbee\"\n");
    assert!(e.contains("tag radio") && e.contains("/dev/ehc-no-such-xbee"), "{e}");
    let e = run_fails_with("hw-no-camera", "[camera]\nsource = \"file:/nonexistent/cam.avi\"\n");
    assert!(
        e.contains("camera") && e.contains("/nonexistent/cam.avi") && e.contains("does not exist"),
        "{e}"
    );
    let e = run_fails_with("hw-bad-fc", "[mavlink]\nconnection = \"serial:/dev/ehc-no-such-uart:921600\"\n");
    assert!(e.contains("flight controller") && e.contains("/dev/ehc-no-such-uart"), "{e}");
    assert_eq!(e.matches("No such file or directory").count(), 1, "said once: {e}");
    let e = run_fails_with(
        "hw-sim-detector",
        "[detector]\nbackend = \"simulated\"\n[sim.camera]\noutput = \"truth\"\n",
    );
    assert!(e.contains("real detector") && e.contains("backend = \"onnx\""), "{e}");
    let e = run_fails_with("hw-no-model", "[detector]\nmodel = \"/nonexistent/ssd.onnx\"\n");
    assert!(e.contains("/nonexistent/ssd.onnx"), "{e}");
}

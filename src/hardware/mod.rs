//! `ehc run`: the autonomy schedule of `ehc sim`, unchanged, against real devices.
//!
//! Only the backends differ: the MAVLink flight controller ([`ehc_mavlink`]), the serial XBee
//! ([`ehc_tag_radio::SerialXbeePlugin`]), the OpenCV camera ([`ehc_camera`]) with its
//! `[camera]` calibration as the `CameraGeometry`, and the bee-sound player ([`sound`]). The
//! clock is the wall clock (`FixedUpdate` catches up with real time) whatever `[core] clock`
//! says, and the detector must be the network (`[detector] backend = "onnx"`).
//!
//! A run writes, in its output directory, `events.jsonl` (every `MissionEvent` as it happens,
//! flushed line by line, so a crash or power cut loses nothing already said) and, when it
//! stops, `run.json` ([`HardwareSummary`]: why it stopped, the mission's state and failsafes,
//! and each device's counters). It stops on SIGINT/SIGTERM (systemd), after `--duration`, or
//! with `--once` when the mission is over and the vehicle is on the ground, disarmed. Stopping
//! in flight only stops the setpoint stream: the autopilot's offboard-loss failsafe then flies
//! (PX4 COM_OBL_RC_ACT, ArduPilot GUID_TIMEOUT); the log says so.
pub mod sound;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use bevy::prelude::*;
use bevy::state::app::StatesPlugin;
use bevy::transform::TransformPlugin;
use ehc_camera::{VideoCaptureCamera, VideoCaptureCameraPlugin};
use ehc_core::prelude::*;
use ehc_detector::DetectorBackend;
use ehc_mavlink::{MavlinkPlugin, MavlinkStatus};
use ehc_mission::{MissionState, ScriptedMission, Sortie};
use ehc_tag_radio::{RadioLinkStats, SerialLinkStats, SerialXbeePlugin};
use serde::Serialize;

use crate::app::{DetectorUnavailable, EhcAutonomyPlugins, FlowInput};
use crate::config::EhcConfig;
use sound::{SoundPlayerPlugin, SoundStatus};

/// How `ehc run` runs.
#[derive(Debug, Clone)]
pub struct HardwareOptions {
    /// Where `events.jsonl`, `run.json` and the sound clip go.
    pub out_dir: PathBuf,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
    /// Stop when the mission is over and the vehicle is landed and disarmed.
    pub once: bool,
    /// Print mission events on stdout as they happen.
    pub echo_events: bool,
    /// Set from outside (a signal handler) to stop.
    pub stop: Arc<AtomicBool>,
}

/// Device counters at the end of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DeviceCounters {
    /// Camera frames captured by the capture thread.
    pub camera_frames_captured: u64,
    /// Camera frames published to the autonomy.
    pub camera_frames_published: u64,
    /// Camera reopenings after a drop.
    pub camera_reconnects: u64,
    /// Detector runs finished (`Detections` messages).
    pub detector_runs: u64,
    /// Most tracks in one frame.
    pub max_tracks: usize,
    /// XBee: bytes read, reconnects, disconnects.
    pub serial_bytes_read: u64,
    /// Serial device losses.
    pub serial_disconnects: u64,
    /// Serial reopenings.
    pub serial_reconnects: u64,
    /// Tag reports accepted.
    pub tag_reports: u64,
    /// Tag packets refused (any reason).
    pub tag_packets_rejected: u64,
    /// MAVLink: the autopilot's heartbeat is current at the end.
    pub fc_connected: bool,
    /// Firmware heard.
    pub fc_firmware: String,
    /// Setpoints sent.
    pub fc_setpoints_sent: u64,
    /// Commands sent / accepted / failed.
    pub fc_commands: [u64; 3],
    /// Link losses.
    pub fc_link_losses: u64,
    /// Bee-sound switch-ons and player starts.
    pub sound_switched_on: u64,
    /// Player starts.
    pub sound_player_starts: u64,
}

/// `run.json`.
#[derive(Debug, Clone, Serialize)]
pub struct HardwareSummary {
    /// Why the run stopped: `signal`, `duration`, `mission_over`.
    pub ended_because: String,
    /// Wall-clock seconds run.
    pub wall_seconds: f64,
    /// Control steps run.
    pub steps: u64,
    /// The mission's state at the end.
    pub final_state: String,
    /// Sorties flown back to the pad, and aborted on it.
    pub sorties_completed: u32,
    /// Sorties aborted before take-off.
    pub sorties_aborted: u32,
    /// Failsafes that fired, in order.
    pub failsafes: Vec<String>,
    /// Mission events logged.
    pub events: u64,
    /// The last vehicle state: armed, landed, position (ENU m), battery.
    pub vehicle: Option<VehicleSummary>,
    /// Devices.
    pub devices: DeviceCounters,
    /// Peak resident memory (VmHWM), MB.
    pub peak_memory_mb: Option<f64>,
}

/// The vehicle at the end.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleSummary {
    /// Armed.
    pub armed: bool,
    /// Landed.
    pub landed: bool,
    /// ENU position, metres.
    pub position_m: [f32; 3],
    /// Charge left, 0..1.
    pub battery: f32,
}

/// One line of `events.jsonl`.
#[derive(Serialize)]
struct EventLine<'a> {
    time_s: f64,
    unix_s: f64,
    kind: &'a str,
    reason: &'a str,
}

/// The event log and the perception counters.
#[derive(Resource)]
struct HardwareLog {
    out: BufWriter<File>,
    echo: bool,
    events: u64,
    detector_runs: u64,
    max_tracks: usize,
    write_failed: bool,
    /// The latest vehicle state, whatever the mission.
    vehicle: Option<VehicleState>,
}

fn log_events(
    mut log: ResMut<HardwareLog>,
    mut states: MessageReader<VehicleState>,
    mut events: MessageReader<MissionEvent>,
    mut detections: MessageReader<Detections>,
    mut tracks: MessageReader<Tracks>,
) {
    let log = &mut *log;
    if let Some(v) = states.read().last() {
        log.vehicle = Some(*v);
    }
    log.detector_runs += detections.read().count() as u64;
    if let Some(n) = tracks.read().map(|t| t.tracks.len()).max() {
        log.max_tracks = log.max_tracks.max(n);
    }
    for e in events.read() {
        log.events += 1;
        if log.echo {
            println!("[t={:8.2} s] {}: {}", e.stamp_s, e.kind, e.reason);
        }
        let unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let line = EventLine { time_s: e.stamp_s, unix_s, kind: &e.kind, reason: &e.reason };
        let written = serde_json::to_writer(&mut log.out, &line)
            .map_err(std::io::Error::other)
            .and_then(|()| log.out.write_all(b"\n"))
            .and_then(|()| log.out.flush());
        if let Err(err) = written
            && !std::mem::replace(&mut log.write_failed, true)
        {
            log::error!(target: "ehc", "cannot write events.jsonl: {err}; events still go to the console");
        }
    }
}

/// Check what `ehc run` needs of `cfg` before opening any device.
pub fn check_config(cfg: &EhcConfig) -> Result<()> {
    if cfg.detector.backend != DetectorBackend::Onnx {
        bail!(
            "ehc run needs the real detector: set [detector] backend = \"onnx\" (the configuration says {:?}, which reads the simulator's truth)",
            cfg.detector.backend
        );
    }
    if !cfg.sim.faults.is_empty() {
        log::warn!(target: "ehc", "[[sim.faults]] is set but ignored by ehc run (it is for simulations)");
    }
    Ok(())
}

/// The app `ehc run` steps: the autonomy plus the hardware backends, devices opened. Every
/// device that cannot be opened is an error naming it.
pub fn hardware_app(cfg: &EhcConfig, out_dir: &Path, echo_events: bool) -> Result<App> {
    check_config(cfg)?;
    let mut cfg = cfg.clone();
    cfg.core.clock = ClockMode::WallClock;
    let mavlink = MavlinkPlugin::open(&cfg.mavlink).context("flight controller ([mavlink] connection)")?;
    let xbee = SerialXbeePlugin::open(&cfg.tag_radio.serial, cfg.tag_radio.api_mode)
        .context("tag radio ([tag_radio.serial] path)")?;
    let camera = VideoCaptureCameraPlugin::from_config(&cfg.camera).context("camera ([camera] source)")?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("cannot create {}", out_dir.display()))?;
    let events_path = out_dir.join("events.jsonl");
    let events =
        File::create(&events_path).with_context(|| format!("cannot create {}", events_path.display()))?;

    let mut app = App::new();
    app.add_plugins((MinimalPlugins, StatesPlugin, TransformPlugin))
        .add_plugins(EhcCorePlugin { config: cfg.core.clone() })
        .insert_resource(cfg.world.clone())
        .insert_resource(cfg.camera.geometry());
    EhcAutonomyPlugins(&cfg).add_with(&mut app, FlowInput::Pixels);
    if let Some(why) = app.world().get_resource::<DetectorUnavailable>() {
        bail!("detector: {}", why.0);
    }
    app.add_plugins(mavlink)
        .add_plugins(xbee)
        .add_plugins(camera)
        .add_plugins(SoundPlayerPlugin { config: cfg.sound.clone(), dir: out_dir.to_path_buf() })
        .insert_resource(HardwareLog {
            out: BufWriter::new(events),
            echo: echo_events,
            events: 0,
            detector_runs: 0,
            max_tracks: 0,
            write_failed: false,
            vehicle: None,
        })
        .add_systems(FixedPostUpdate, log_events);
    app.finish();
    app.cleanup();
    Ok(app)
}

/// The mission has nothing more to do (herding: a sortie flown back to Idle, or the flight
/// controller flying by itself; waypoints: all flown) and the vehicle is landed and disarmed.
fn mission_over(world: &World) -> bool {
    let herding = match (world.get_resource::<Sortie>(), world.get_resource::<State<MissionState>>()) {
        (Some(sortie), Some(state)) => sortie.over(*state.get()),
        _ => false,
    };
    let scripted = world.get_resource::<ScriptedMission>().is_some_and(|m| m.complete);
    let vehicle = world.resource::<HardwareLog>().vehicle;
    (herding || scripted) && vehicle.is_some_and(|v| v.landed && !v.armed)
}

/// The mission's state for `run.json`: the herding state, or where the waypoints are.
fn mission_state_name(world: &World) -> String {
    if let Some(s) = world.get_resource::<State<MissionState>>() {
        return s.get().name().into();
    }
    match world.get_resource::<ScriptedMission>() {
        Some(m) if m.complete => "waypoints complete".into(),
        Some(m) => format!("waypoint {}", m.current),
        None => "none".into(),
    }
}

/// Run `cfg` on the hardware until a signal, the duration, or (with `once`) the mission's end.
pub fn run_hardware(cfg: &EhcConfig, options: &HardwareOptions) -> Result<HardwareSummary> {
    let mut app = hardware_app(cfg, &options.out_dir, options.echo_events)?;
    let period = Duration::from_secs_f64(1.0 / cfg.core.step_hz);
    let started = Instant::now();
    let mut next = started;
    let ended_because = loop {
        app.update();
        if options.stop.load(Ordering::Relaxed) {
            break "signal";
        }
        if options.duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            break "duration";
        }
        if options.once && mission_over(app.world()) {
            break "mission_over";
        }
        next += period;
        let now = Instant::now();
        match next.checked_duration_since(now) {
            Some(wait) => std::thread::sleep(wait),
            // Behind (a slow step): do not try to catch up with a burst of updates; the fixed
            // schedule runs the steps the elapsed time owes.
            None => next = now,
        }
    };
    let summary = summarise(&app, ended_because, started.elapsed().as_secs_f64());
    if summary.vehicle.as_ref().is_some_and(|v| !v.landed) {
        log::warn!(target: "ehc", "stopped in flight: the setpoint stream ends and the autopilot's offboard-loss failsafe takes over");
    }
    let path = options.out_dir.join("run.json");
    crate::output::write_atomic(&path, serde_json::to_string_pretty(&summary)?.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(summary)
}

fn summarise(app: &App, ended_because: &str, wall_seconds: f64) -> HardwareSummary {
    let world = app.world();
    let sortie = world.get_resource::<Sortie>().cloned().unwrap_or_default();
    let state = mission_state_name(world);
    let log = world.resource::<HardwareLog>();
    let camera = world.resource::<VideoCaptureCamera>();
    let serial = world.resource::<SerialLinkStats>();
    let radio = world.resource::<RadioLinkStats>();
    let fc = world.resource::<MavlinkStatus>();
    let sound = world.resource::<SoundStatus>();
    HardwareSummary {
        ended_because: ended_because.into(),
        wall_seconds,
        steps: world.resource::<ControlStep>().index.wrapping_add(1),
        final_state: state,
        sorties_completed: sortie.completed,
        sorties_aborted: sortie.aborted,
        failsafes: sortie.failsafe.acted_names(),
        events: log.events,
        vehicle: log.vehicle.map(|v| VehicleSummary {
            armed: v.armed,
            landed: v.landed,
            position_m: v.position_m.to_array(),
            battery: v.battery.remaining,
        }),
        devices: DeviceCounters {
            camera_frames_captured: camera.captured(),
            camera_frames_published: camera.published,
            camera_reconnects: camera.reconnects(),
            detector_runs: log.detector_runs,
            max_tracks: log.max_tracks,
            serial_bytes_read: serial.bytes_read,
            serial_disconnects: serial.disconnects,
            serial_reconnects: serial.reconnects,
            tag_reports: radio.tag_reports,
            tag_packets_rejected: radio.rejected.total(),
            fc_connected: fc.connected,
            fc_firmware: fc.firmware.into(),
            fc_setpoints_sent: fc.counters.setpoints_sent,
            fc_commands: [
                fc.counters.commands_sent,
                fc.counters.commands_accepted,
                fc.counters.commands_failed,
            ],
            fc_link_losses: fc.counters.link_losses,
            sound_switched_on: sound.switched_on,
            sound_player_starts: sound.player_starts,
        },
        peak_memory_mb: crate::run::peak_rss_bytes().map(|b| b as f64 / 1e6),
    }
}

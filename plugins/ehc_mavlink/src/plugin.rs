//! The Bevy side: an I/O thread owns the transport and the [`AutopilotLink`]; channels carry
//! setpoints and requests to it and telemetry, events and status back. No system ever waits.
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use crossbeam_channel::{Receiver, Sender, TryRecvError};
use ehc_core::prelude::*;
use ehc_flight::FlightSystems;
use ehc_gps::geodesy::{EnuFrame, Geodetic};

use crate::autopilot::{AutopilotLink, FlightRequest, LinkCounters, LinkEvent, Telemetry};
use crate::codec::{DecoderStats, FrameDecoder, FrameEncoder};
use crate::config::{ConnectionParseError, MavlinkConfig};
use crate::frames::{attitude_enu_from_ned_euler, compass_heading, ned_to_enu};
use crate::transport::{Transport, TransportError};

/// How long one read of the transport may wait: the loop's resolution for the heartbeat, the
/// setpoint stream and command timeouts, milliseconds.
const READ_TIMEOUT: Duration = Duration::from_millis(5);

/// Messages from the I/O thread that may wait for the app (about 10 s of telemetry).
const FROM_LINK_CAPACITY: usize = 512;

/// How often the thread reports [`MavlinkStatus`].
const STATUS_PERIOD_S: f64 = 0.2;

/// The backend could not start.
#[derive(Debug, thiserror::Error)]
pub enum MavlinkError {
    /// `mavlink.connection` is malformed.
    #[error(transparent)]
    Connection(#[from] ConnectionParseError),
    /// The socket or device could not be opened.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The I/O thread could not be started.
    #[error("mavlink {connection}: cannot start the I/O thread: {source}")]
    Thread {
        /// The connection string.
        connection: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Ask the autopilot for something (arm, takeoff, land, return to launch, companion mode).
/// Written by the autonomy or an operator in `Control`; sent in `Act`. The outcome comes back
/// as a `MissionEvent` only when it fails.
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct MavlinkRequest(pub FlightRequest);

/// What the link to the autopilot is doing (updated five times a second).
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct MavlinkStatus {
    /// The autopilot's HEARTBEAT is current.
    pub connected: bool,
    /// Its system and component id, once heard.
    pub target: Option<(u8, u8)>,
    /// `PX4`, `ArduPilot`, or empty while unknown.
    pub firmware: &'static str,
    /// Armed, as its HEARTBEAT says.
    pub armed: bool,
    /// HEARTBEAT custom_mode.
    pub custom_mode: u32,
    /// The arming sequence's step (`Idle`, `Prestream`, …).
    pub arming: String,
    /// Protocol counters.
    pub counters: LinkCounters,
    /// Framing counters.
    pub decoder: DecoderStats,
    /// Frames that could not be written (no peer yet, device lost).
    pub frames_not_sent: u64,
    /// Transport errors (read or write).
    pub io_errors: u64,
}

enum ToLink {
    Setpoint(VelocityCommand),
    Request(FlightRequest),
    Gimbal(f32),
}

enum FromLink {
    Telemetry(Telemetry),
    Event(LinkEvent),
    Status(Box<MavlinkStatus>),
}

/// The running link: channels to the I/O thread, which stops when this is dropped.
#[derive(Resource)]
pub struct MavlinkLink {
    to: Sender<ToLink>,
    from: Receiver<FromLink>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    connection: String,
    local_addr: Option<std::net::SocketAddr>,
}

impl std::fmt::Debug for MavlinkLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MavlinkLink").field("connection", &self.connection).finish()
    }
}

impl Drop for MavlinkLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl MavlinkLink {
    /// Open `cfg.connection` and start the I/O thread.
    pub fn open(cfg: &MavlinkConfig) -> Result<Self, MavlinkError> {
        let connection = cfg.parsed_connection()?;
        let transport = Transport::open(&connection, READ_TIMEOUT)?;
        let local_addr = transport.local_addr();
        let (to, to_rx) = crossbeam_channel::unbounded();
        // Bounded: an app that stops stepping loses telemetry, not memory.
        let (from_tx, from) = crossbeam_channel::bounded(FROM_LINK_CAPACITY);
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = stop.clone();
        let thread_cfg = cfg.clone();
        let thread = std::thread::Builder::new()
            .name("ehc-mavlink".into())
            .spawn(move || io_loop(transport, thread_cfg, to_rx, from_tx, thread_stop))
            .map_err(|source| MavlinkError::Thread { connection: cfg.connection.clone(), source })?;
        Ok(Self { to, from, stop, thread: Some(thread), connection: cfg.connection.clone(), local_addr })
    }

    /// The connection string.
    pub fn connection(&self) -> &str {
        &self.connection
    }

    /// The local UDP address (for `udpin:127.0.0.1:0` in tests).
    pub fn local_addr(&self) -> Option<std::net::SocketAddr> {
        self.local_addr
    }
}

fn io_loop(
    mut transport: Transport,
    cfg: MavlinkConfig,
    to_rx: Receiver<ToLink>,
    from_tx: Sender<FromLink>,
    stop: Arc<AtomicBool>,
) {
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let mut link = AutopilotLink::new(cfg.clone(), now());
    let mut decoder = FrameDecoder::new();
    let mut encoder = FrameEncoder::new(cfg.system_id, cfg.component_id);
    // The largest UDP payload: a datagram longer than the buffer would be cut.
    let mut buf = vec![0u8; 65_536];
    let mut decoded = Vec::new();
    let mut status = MavlinkStatus::default();
    let mut next_status_s = 0.0;
    while !stop.load(Ordering::Relaxed) {
        match transport.recv(&mut buf) {
            Ok(0) => {}
            Ok(n) if transport.is_datagram() => decoder.push_datagram(&buf[..n], &mut decoded),
            Ok(n) => decoder.push(&buf[..n], &mut decoded),
            Err(e) => {
                status.io_errors += 1;
                log::warn!(target: "ehc_mavlink", "mavlink {}: read failed: {e}", cfg.connection);
            }
        }
        let t = now();
        for d in decoded.drain(..) {
            link.on_message(t, &d.header, &d.message);
        }
        loop {
            match to_rx.try_recv() {
                Ok(ToLink::Setpoint(cmd)) => link.set_setpoint(t, cmd),
                Ok(ToLink::Gimbal(pitch_deg)) => link.set_gimbal_pitch(pitch_deg),
                Ok(ToLink::Request(req)) => {
                    if let Err(why) = link.request(req) {
                        let _ = from_tx
                            .send(FromLink::Event(LinkEvent { kind: "fc_command_rejected", reason: why }));
                    }
                }
                Err(TryRecvError::Empty) => break,
                // The app is gone.
                Err(TryRecvError::Disconnected) => return,
            }
        }
        for msg in link.poll(t) {
            let bytes = encoder.encode(&msg);
            match transport.send(&bytes) {
                Ok(true) => {}
                Ok(false) => status.frames_not_sent += 1,
                Err(e) => {
                    status.frames_not_sent += 1;
                    status.io_errors += 1;
                    log::warn!(target: "ehc_mavlink", "mavlink {}: write failed: {e}", cfg.connection);
                }
            }
        }
        for e in link.take_events() {
            let _ = from_tx.try_send(FromLink::Event(e));
        }
        if let Some(tel) = link.take_telemetry() {
            let _ = from_tx.try_send(FromLink::Telemetry(tel));
        }
        if t >= next_status_s {
            next_status_s = t + STATUS_PERIOD_S;
            status.connected = link.link_up();
            status.target = link.target();
            status.firmware = link.firmware().map_or("", |f| f.name());
            status.armed = link.telemetry().armed;
            status.custom_mode = link.telemetry().custom_mode;
            status.arming = format!("{:?}", link.arming());
            status.counters = link.counters();
            status.decoder = decoder.stats();
            let _ = from_tx.try_send(FromLink::Status(Box::new(status.clone())));
        }
    }
}

/// The vehicle state of `t` in the ENU frame `frame` (the ground base).
///
/// East and north are the fix's geodetic position in the base's tangent plane (at the base's
/// height); up is the autopilot's height above its home (`relative_alt`), i.e. above the pad,
/// which is ground level on the flat farm the autonomy assumes (the simulator's convention).
/// GLOBAL_POSITION_INT's `alt` is above mean sea level and `WorldConfig.base` above the
/// ellipsoid; mixing them would need a geoid model and would put a geoid error of metres into
/// the height the mission flies by.
pub fn vehicle_state(t: &Telemetry, frame: &EnuFrame, stamp_s: f64, landed_height_m: f32) -> VehicleState {
    let base = frame.origin();
    let enu = frame.geodetic_to_enu(Geodetic::new(t.lat_deg, t.lon_deg, base.alt_m));
    let [roll, pitch, yaw] = t.attitude_rpy_rad;
    VehicleState {
        stamp_s,
        position_m: Vec3::new(enu.x as f32, enu.y as f32, t.relative_alt_m),
        velocity_m_s: ned_to_enu(Vec3::from_array(t.velocity_ned_m_s)),
        attitude: attitude_enu_from_ned_euler(roll, pitch, yaw),
        heading_rad: compass_heading(yaw),
        battery: t.battery,
        armed: t.armed,
        landed: t.landed(landed_height_m),
    }
}

/// Adds the MAVLink flight-controller backend (see the crate docs).
pub struct MavlinkPlugin {
    link: Mutex<Option<MavlinkLink>>,
    config: MavlinkConfig,
}

impl MavlinkPlugin {
    /// Open the connection in `config` and start its I/O thread.
    pub fn open(config: &MavlinkConfig) -> Result<Self, MavlinkError> {
        Ok(Self { link: Mutex::new(Some(MavlinkLink::open(config)?)), config: config.clone() })
    }

    /// The local UDP address bound (before the plugin is added).
    pub fn local_addr(&self) -> Option<std::net::SocketAddr> {
        self.link.lock().ok()?.as_ref()?.local_addr()
    }
}

/// Public sets of this crate.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MavlinkSystems {
    /// `Sense`: telemetry becomes `VehicleState`, link events become `MissionEvent`s.
    Receive,
    /// `Act`, after `FlightSystems::Guard`: setpoints and requests go to the I/O thread.
    Send,
}

/// The backend's settings, as a resource.
#[derive(Resource, Debug, Clone)]
pub struct MavlinkSettings(pub MavlinkConfig);

impl Plugin for MavlinkPlugin {
    fn build(&self, app: &mut App) {
        let link = self
            .link
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .expect("MavlinkPlugin added to an app twice");
        app.insert_resource(link)
            .insert_resource(MavlinkSettings(self.config.clone()))
            .init_resource::<MavlinkStatus>()
            .add_message::<MavlinkRequest>()
            .configure_sets(FixedUpdate, MavlinkSystems::Receive.in_set(EhcPhase::Sense))
            .configure_sets(
                FixedUpdate,
                MavlinkSystems::Send.in_set(EhcPhase::Act).after(FlightSystems::Guard),
            )
            .add_systems(FixedUpdate, receive_from_link.in_set(MavlinkSystems::Receive))
            .add_systems(FixedUpdate, send_to_link.in_set(MavlinkSystems::Send));
    }
}

#[allow(clippy::too_many_arguments)]
fn receive_from_link(
    link: Res<MavlinkLink>,
    settings: Res<MavlinkSettings>,
    world: Option<Res<WorldConfig>>,
    step: Res<ControlStep>,
    mut status: ResMut<MavlinkStatus>,
    mut frame: Local<Option<(GeoOrigin, EnuFrame)>>,
    mut warned: Local<bool>,
    mut states: MessageWriter<VehicleState>,
    mut events: MessageWriter<MissionEvent>,
    mut fc_events: MessageWriter<FlightControllerEvent>,
    geometry: Option<ResMut<CameraGeometry>>,
) {
    let mut latest = None;
    for msg in link.from.try_iter() {
        match msg {
            FromLink::Telemetry(t) => latest = Some(t),
            FromLink::Event(e) => {
                if let Some(kind) = FlightControllerEventKind::from_name(e.kind) {
                    fc_events.write(FlightControllerEvent {
                        stamp_s: step.elapsed_s(),
                        kind,
                        reason: e.reason.clone(),
                    });
                }
                events.write(MissionEvent {
                    stamp_s: step.elapsed_s(),
                    kind: e.kind.into(),
                    reason: e.reason,
                });
            }
            FromLink::Status(s) => *status = *s,
        }
    }
    let Some(t) = latest else { return };
    // The camera's geometry follows the gimbal's reported pitch.
    if let (Some(mut g), Some(pitch)) = (geometry, t.gimbal_pitch_deg)
        && g.gimbal_pitch_deg != pitch
    {
        g.gimbal_pitch_deg = pitch;
    }
    let Some(world) = world else {
        if !std::mem::replace(&mut *warned, true) {
            log::error!(target: "ehc_mavlink", "no WorldConfig resource: vehicle state cannot be placed in ENU and is not published");
        }
        return;
    };
    let enu = EnuFrame::cached(&mut frame, &world.base);
    states.write(vehicle_state(&t, enu, step.elapsed_s(), settings.0.landed_height_m));
}

fn send_to_link(
    link: Res<MavlinkLink>,
    mut commands: MessageReader<VelocityCommand>,
    mut requests: MessageReader<MavlinkRequest>,
    mut gimbal: MessageReader<GimbalCommand>,
) {
    if let Some(cmd) = commands.read().last() {
        let _ = link.to.send(ToLink::Setpoint(*cmd));
    }
    if let Some(g) = gimbal.read().last() {
        let _ = link.to.send(ToLink::Gimbal(g.pitch_deg));
    }
    for r in requests.read() {
        let _ = link.to.send(ToLink::Request(r.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::attitude_enu_from_ned_euler;
    use mavlink::dialects::common::GpsFixType;

    #[test]
    fn telemetry_becomes_the_simulators_vehicle_state() {
        let base = GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 };
        let frame = EnuFrame::at_origin(&base);
        let t = Telemetry {
            // 1e-4° north and east of the base.
            lat_deg: 7.9571,
            lon_deg: 80.7601,
            alt_amsl_m: 250.0,
            relative_alt_m: 12.5,
            velocity_ned_m_s: [3.0, -1.0, -0.5],
            attitude_rpy_rad: [0.0, 0.0, 90f32.to_radians()],
            battery: BatteryState { voltage_v: 24.1, current_a: 30.0, remaining: 0.8, consumed_mah: 1200.0 },
            armed: true,
            custom_mode: 0,
            landed_state: None,
            has_position: true,
            has_attitude: true,
            gimbal_pitch_deg: None,
            gps_fix: Some(GpsFixType::GPS_FIX_TYPE_3D_FIX),
            origin_known: true,
            battery_known: true,
        };
        let vs = vehicle_state(&t, &frame, 4.0, 0.3);
        // By hand: the meridian radius at 7.957° is M = a(1−e²)/(1−e² sin²φ)^1.5 = 6 336 657 m,
        // so 1e-4° north is 11.0596 m; the parallel radius N cos φ = 6 378 550 × 0.990372 =
        // 6 317 140 m gives 11.0255 m east.
        assert!((vs.position_m.y - 11.0596).abs() < 0.01, "{:?}", vs.position_m);
        assert!((vs.position_m.x - 11.0255).abs() < 0.01, "{:?}", vs.position_m);
        assert_eq!(vs.position_m.z, 12.5);
        assert_eq!(vs.velocity_m_s, Vec3::new(-1.0, 3.0, 0.5));
        assert!((vs.heading_rad - 90f32.to_radians()).abs() < 1e-6);
        assert!((vs.attitude * Vec3::X - Vec3::X).length() < 1e-5, "nose east");
        assert_eq!(vs.attitude, attitude_enu_from_ned_euler(0.0, 0.0, 90f32.to_radians()));
        assert!(vs.armed && !vs.landed);
        assert_eq!(vs.battery.consumed_mah, 1200.0);
        let on_pad = Telemetry { relative_alt_m: 0.1, velocity_ned_m_s: [0.0; 3], ..t };
        assert!(vehicle_state(&on_pad, &frame, 4.0, 0.3).landed);
    }
}

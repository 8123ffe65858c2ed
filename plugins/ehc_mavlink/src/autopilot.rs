//! The MAVLink protocol with one autopilot, as plain Rust driven by a clock: no I/O, no Bevy.
//!
//! [`AutopilotLink`] takes decoded messages ([`on_message`](AutopilotLink::on_message)),
//! setpoints and requests from the autonomy, and the time; [`poll`](AutopilotLink::poll)
//! returns what to send now. What it does (sources in `configs/default.toml`):
//!
//! * **Heartbeat** out every `1 / heartbeat_rate_hz` (MAV_TYPE_ONBOARD_CONTROLLER,
//!   MAV_AUTOPILOT_INVALID: a companion computer, not a second autopilot).
//! * **Autopilot discovery**: the first HEARTBEAT whose `autopilot` is not INVALID (from
//!   `target_system` if set) names the target system/component and the firmware (PX4 = 12,
//!   ArduPilot = 3, unless `autopilot` is forced). Only that component's telemetry is used
//!   (a gimbal's ATTITUDE is not the vehicle's).
//! * **Link loss**: no HEARTBEAT from it for `link_timeout_s` → event `fc_link_lost`; the next
//!   one → `fc_link_restored`.
//! * **Telemetry**: HEARTBEAT (armed flag, custom mode), GLOBAL_POSITION_INT, ATTITUDE,
//!   SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT, HOME_POSITION /
//!   GPS_GLOBAL_ORIGIN merged into one [`Telemetry`]; on connect the rates are asked for with
//!   MAV_CMD_SET_MESSAGE_INTERVAL. It is handed on only once complete ([`Telemetry::missing`]):
//!   a position only after a 3-D fix and an EKF origin (ArduPilot sends GLOBAL_POSITION_INT at
//!   0°, 0° until its EKF has one), a battery only after the first report of the charge left;
//!   until then `fc_state_incomplete` names what is missing (and nothing arms).
//! * **Commands** go out one at a time as COMMAND_LONG (the MAVLink command protocol: a
//!   component handles one command at a time). No COMMAND_ACK within `command_ack_timeout_s`
//!   → resent with `confirmation` + 1, up to `command_retries` times, then `fc_command_timeout`.
//!   MAV_RESULT_IN_PROGRESS waits one more timeout without resending; any other result than
//!   ACCEPTED → `fc_command_rejected` (`fc_mode_refused` for a mode change).
//! * **Setpoints**: the latest velocity command is streamed at `setpoint_rate_hz` as
//!   SET_POSITION_TARGET_LOCAL_NED (frame and type mask: [`crate::frames`]) while the autonomy
//!   refreshed it within `setpoint_hold_s`; then the stream stops and the autopilot's own
//!   offboard-loss failsafe takes over (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT).
//! * **Arming and takeoff, per autopilot** (the profile is the firmware named by the
//!   HEARTBEAT): a setpoint asking to climb (> 0.1 m/s) while the vehicle is landed, disarmed
//!   and its state complete starts the sequence.
//!   - PX4: keep streaming for `offboard_prestream_s` (PX4 refuses OFFBOARD without a setpoint
//!     stream), OFFBOARD, arm; the climbing setpoints then take off.
//!   - ArduPilot: GUIDED, arm, MAV_CMD_NAV_TAKEOFF to `takeoff_altitude_m`, and **no setpoint
//!     from the takeoff command until the vehicle is airborne** (EXTENDED_SYS_STATE IN_AIR;
//!     without it, 90% of the takeoff height): ArduCopter replaces a running takeoff by velocity control on
//!     any velocity target, and velocity control holds a landed vehicle at ground idle
//!     (`ArduCopter/mode_guided.cpp`), after which it disarms (`DISARM_DELAY`).
//!     Not airborne within `takeoff_timeout_s`, or disarmed meanwhile → `fc_takeoff_failed`,
//!     and no new attempt until the autonomy stops asking for a climb.
//!
//!   A step that is refused or times out ends the sequence (`fc_arming_failed`); it is tried
//!   again after `arm_retry_after_s` while the climb is still asked.
//! * **Failsafe parameters**: once the firmware is known, PARAM_REQUEST_READ for the
//!   parameters that decide what the autopilot does when ehc stops (ArduPilot `SYSID_MYGCS`,
//!   `FS_GCS_ENABLE`, `GUID_TIMEOUT`; PX4 `COM_OF_LOSS_T`, `COM_OBL_RC_ACT`); each unsafe
//!   value → `fc_param_unsafe` saying what to set (the table: `docs/jetson.md`).
//! * **Mode watch**: armed in our mode and the HEARTBEAT reports another (a pilot took over,
//!   a failsafe) → `fc_mode_lost`, once; nothing seizes the vehicle back.
//! * **Gimbal** (MAVLink gimbal protocol v2), once the autonomy asks for a pitch
//!   ([`AutopilotLink::set_gimbal_pitch`]): MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE takes primary
//!   control (sysid/compid −2: "set itself in control"), then GIMBAL_MANAGER_SET_PITCHYAW is
//!   streamed at [`GIMBAL_RATE_HZ`] (pitch locked to the horizon, yaw following the vehicle).
//!   A refused or unanswered configure → `fc_gimbal_unavailable`, once, and no more gimbal
//!   messages (a fixed camera keeps its configured pitch). GIMBAL_DEVICE_ATTITUDE_STATUS from
//!   any component of the vehicle gives [`Telemetry::gimbal_pitch_deg`].
use std::collections::VecDeque;

use ehc_core::messages::{BatteryState, VelocityCommand};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MessageData};

use crate::config::{AutopilotKind, MavlinkConfig};
use crate::frames::{BodyNedVelocity, type_mask};

/// GIMBAL_MANAGER_SET_PITCHYAW stream rate, Hz (a gimbal's own loop follows between messages;
/// the framing asks for a new pitch at most every frame).
pub const GIMBAL_RATE_HZ: f64 = 10.0;

/// A climb faster than this, m/s, while landed and disarmed asks for arming (as the simulator).
pub const ARM_CLIMB_THRESHOLD_M_S: f32 = 0.1;

/// Without EXTENDED_SYS_STATE, an ArduPilot takeoff is done at this share of its height.
pub const AIRBORNE_SHARE_OF_TAKEOFF: f32 = 0.9;

/// PX4 custom mode: main mode in bits 16..24, sub mode in bits 24..32 (PX4 `px4_custom_mode.h`).
pub mod px4 {
    /// `PX4_CUSTOM_MAIN_MODE_AUTO`.
    pub const MAIN_AUTO: u8 = 4;
    /// `PX4_CUSTOM_MAIN_MODE_OFFBOARD`.
    pub const MAIN_OFFBOARD: u8 = 6;
    /// `PX4_CUSTOM_SUB_MODE_AUTO_LOITER`.
    pub const SUB_AUTO_LOITER: u8 = 3;
    /// `PX4_CUSTOM_SUB_MODE_AUTO_RTL`.
    pub const SUB_AUTO_RTL: u8 = 5;
    /// `PX4_CUSTOM_SUB_MODE_AUTO_LAND`.
    pub const SUB_AUTO_LAND: u8 = 6;

    /// The main mode of a HEARTBEAT `custom_mode`.
    pub fn main_mode(custom_mode: u32) -> u8 {
        (custom_mode >> 16) as u8
    }
    /// The sub mode of a HEARTBEAT `custom_mode`.
    pub fn sub_mode(custom_mode: u32) -> u8 {
        (custom_mode >> 24) as u8
    }
}

/// ArduCopter flight modes (`Copter::Mode::Number`, ArduPilot `mode.h`).
pub mod ardupilot {
    /// GUIDED: the companion computer flies.
    pub const GUIDED: u32 = 4;
    /// RTL.
    pub const RTL: u32 = 6;
    /// LAND.
    pub const LAND: u32 = 9;
}

/// A firmware whose modes we know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Firmware {
    /// PX4.
    Px4,
    /// ArduPilot.
    Ardupilot,
}

impl Firmware {
    /// Name for events.
    pub fn name(self) -> &'static str {
        match self {
            Firmware::Px4 => "PX4",
            Firmware::Ardupilot => "ArduPilot",
        }
    }

    /// The mode in which a companion computer flies the vehicle.
    pub fn companion_mode_name(self) -> &'static str {
        match self {
            Firmware::Px4 => "OFFBOARD",
            Firmware::Ardupilot => "GUIDED",
        }
    }

    /// Whether `custom_mode` (HEARTBEAT) is the companion mode.
    pub fn in_companion_mode(self, custom_mode: u32) -> bool {
        match self {
            Firmware::Px4 => px4::main_mode(custom_mode) == px4::MAIN_OFFBOARD,
            Firmware::Ardupilot => custom_mode == ardupilot::GUIDED,
        }
    }

    /// MAV_CMD_DO_SET_MODE parameters 1..3 for the companion mode.
    fn companion_mode_params(self) -> [f32; 3] {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        match self {
            Firmware::Px4 => [custom, px4::MAIN_OFFBOARD as f32, 0.0],
            Firmware::Ardupilot => [custom, ardupilot::GUIDED as f32, 0.0],
        }
    }
}

/// The vehicle as its telemetry describes it (SI units, MAVLink frames).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Telemetry {
    /// WGS84 latitude, degrees (GLOBAL_POSITION_INT).
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, metres.
    pub alt_amsl_m: f64,
    /// Height above the autopilot's home, metres.
    pub relative_alt_m: f32,
    /// Velocity, NED m/s.
    pub velocity_ned_m_s: [f32; 3],
    /// Roll, pitch, yaw, radians (ATTITUDE; FRD body relative to NED).
    pub attitude_rpy_rad: [f32; 3],
    /// Battery (SYS_STATUS, BATTERY_STATUS).
    pub battery: BatteryState,
    /// Motors armed (HEARTBEAT base_mode).
    pub armed: bool,
    /// HEARTBEAT custom_mode.
    pub custom_mode: u32,
    /// EXTENDED_SYS_STATE landed state, if the autopilot sends it.
    pub landed_state: Option<MavLandedState>,
    /// A GLOBAL_POSITION_INT has arrived.
    pub has_position: bool,
    /// An ATTITUDE has arrived.
    pub has_attitude: bool,
    /// The gimbal's pitch below the horizon, degrees (GIMBAL_DEVICE_ATTITUDE_STATUS), once heard.
    pub gimbal_pitch_deg: Option<f32>,
    /// GPS_RAW_INT's fix type, once heard.
    pub gps_fix: Option<GpsFixType>,
    /// The autopilot has a home or an EKF origin (HOME_POSITION or GPS_GLOBAL_ORIGIN heard):
    /// before that its GLOBAL_POSITION_INT is not a position (ArduPilot sends 0°, 0°).
    pub origin_known: bool,
    /// The charge left has been reported (SYS_STATUS or BATTERY_STATUS with a known
    /// `battery_remaining`): before that `battery.remaining` is not a measurement.
    pub battery_known: bool,
}

impl Telemetry {
    /// On the ground: EXTENDED_SYS_STATE's landed state where the autopilot sends it, else
    /// disarmed, or armed below `landed_height_m` above home and slower than 0.3 m/s.
    pub fn landed(&self, landed_height_m: f32) -> bool {
        match self.landed_state {
            Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND) => true,
            Some(MavLandedState::MAV_LANDED_STATE_UNDEFINED) | None => {
                let [n, e, d] = self.velocity_ned_m_s;
                !self.armed || (self.relative_alt_m < landed_height_m && (n * n + e * e + d * d).sqrt() < 0.3)
            }
            Some(_) => false,
        }
    }

    /// What the vehicle state still lacks, in words; empty once it is complete. Nothing acts
    /// on a state that is not: no position before a 3-D fix and an origin (and never 0°, 0°),
    /// no battery before the first report of the charge left.
    pub fn missing(&self) -> Vec<String> {
        let mut missing = Vec::new();
        let fix = self.gps_fix.map_or(0, |f| f as u8);
        if fix < GpsFixType::GPS_FIX_TYPE_3D_FIX as u8 {
            missing.push(match self.gps_fix {
                Some(f) => format!("a 3-D GPS fix (GPS_RAW_INT says {f:?})"),
                None => "a 3-D GPS fix (no GPS_RAW_INT yet)".to_string(),
            });
        }
        if !self.origin_known {
            missing.push("the EKF origin (no HOME_POSITION or GPS_GLOBAL_ORIGIN yet)".to_string());
        }
        if !self.has_position {
            missing.push("a position (no GLOBAL_POSITION_INT yet)".to_string());
        } else if self.lat_deg == 0.0 && self.lon_deg == 0.0 {
            missing.push("a position (GLOBAL_POSITION_INT at 0°, 0°: the EKF has no origin)".to_string());
        }
        if !self.has_attitude {
            missing.push("an attitude (no ATTITUDE yet)".to_string());
        }
        if !self.battery_known {
            missing.push("the battery's charge (no SYS_STATUS yet)".to_string());
        }
        missing
    }

    /// Off the ground by the autopilot's own account: EXTENDED_SYS_STATE says in the air
    /// (ArduCopter reports TAKEOFF until its takeoff has reached the commanded height, then
    /// IN_AIR: `Copter::landed_state`), or, where it says nothing, at least `height_m` above home.
    pub fn airborne(&self, height_m: f32) -> bool {
        match self.landed_state {
            Some(MavLandedState::MAV_LANDED_STATE_IN_AIR) => true,
            Some(MavLandedState::MAV_LANDED_STATE_UNDEFINED) | None => self.relative_alt_m >= height_m,
            Some(_) => false,
        }
    }
}

/// Something the autonomy should know, as a `MissionEvent` kind and reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkEvent {
    /// `fc_connected`, `fc_link_lost`, `fc_link_restored`, `fc_command_rejected`,
    /// `fc_command_timeout`, `fc_mode_refused`, `fc_arming_failed`, `fc_armed`, `fc_mode_lost`,
    /// `fc_takeoff_failed`, `fc_airborne`, `fc_gimbal_unavailable`, `fc_state_incomplete`,
    /// `fc_state_complete`, `fc_param_unsafe`, `fc_params_read`.
    pub kind: &'static str,
    /// Human-readable.
    pub reason: String,
}

/// A command the autonomy (or an operator) asks of the autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlightRequest {
    /// Arm the motors.
    Arm,
    /// Disarm (refused by the autopilot in flight).
    Disarm,
    /// Take off to this height above home, metres.
    Takeoff {
        /// Metres above home.
        altitude_m: f32,
    },
    /// Land where it is.
    Land,
    /// Fly home and land (the autopilot's RTL).
    ReturnToLaunch,
    /// Enter OFFBOARD (PX4) / GUIDED (ArduPilot).
    CompanionMode,
}

/// Why a command is in the queue, to route its outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Purpose {
    /// A telemetry rate request.
    Telemetry,
    /// A step of the arming sequence.
    Sequence,
    /// An explicit [`FlightRequest`].
    Request,
    /// Taking control of the gimbal.
    Gimbal,
}

/// Who steers the gimbal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GimbalControl {
    /// Not asked for yet.
    Idle,
    /// MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE sent.
    Configuring,
    /// We do: pitch setpoints are streamed.
    InControl,
    /// Refused or unanswered: the camera stays as it is.
    Unavailable,
}

#[derive(Debug, Clone, Copy)]
struct PendingCommand {
    command: MavCmd,
    params: [f32; 7],
    purpose: Purpose,
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    pending: PendingCommand,
    /// Sends so far (1 = the first).
    sends: u32,
    deadline_s: f64,
}

/// Where the arming sequence is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmingStep {
    /// Not arming.
    Idle,
    /// PX4: streaming setpoints before asking for OFFBOARD, since this time.
    Prestream {
        /// When the climb was first asked.
        since_s: f64,
    },
    /// Waiting for the mode change's ACK.
    Mode,
    /// Waiting for the arm command's ACK.
    Arm,
    /// ArduPilot: waiting for the takeoff command's ACK (setpoints held back).
    Takeoff,
    /// ArduPilot: the takeoff runs; setpoints are held back (ArduCopter replaces a running
    /// takeoff by velocity control on any velocity target, and velocity control keeps a landed
    /// vehicle at ground idle) until it is airborne. Failed if not airborne by `until_s`, or if
    /// it disarms.
    Climbing {
        /// The takeoff has failed if still not airborne then.
        until_s: f64,
        /// Heartbeats received when the takeoff was accepted: a later one that says disarmed is
        /// a disarm during the takeoff (the arm was accepted before).
        heartbeats_before: u64,
    },
    /// The takeoff failed: nothing is tried again until the autonomy stops asking for a climb.
    TakeoffFailed,
    /// Accepted; waiting for the HEARTBEAT to say armed, until this time.
    Confirm {
        /// Give up then.
        until_s: f64,
    },
    /// Failed; no new attempt before this time.
    Backoff {
        /// Retry then.
        until_s: f64,
    },
}

impl ArmingStep {
    /// Whether the setpoint stream is held back in this step.
    pub fn holds_setpoints(self) -> bool {
        matches!(self, ArmingStep::Takeoff | ArmingStep::Climbing { .. })
    }
}

/// A failsafe parameter read from the autopilot at start, and what makes its value unsafe for
/// a companion computer that flies by velocity setpoints (see `docs/jetson.md`).
#[derive(Debug)]
struct ParamRule {
    name: &'static str,
    /// Why `value` is unsafe, if it is.
    unsafe_because: fn(value: f32, cfg: &MavlinkConfig) -> Option<String>,
}

/// ArduCopter: the GCS failsafe counts only heartbeats from `SYSID_MYGCS` (ArduPilot
/// `GCS_MAVLink/GCS_Common.cpp`, `handle_heartbeat`; failsafe in `ArduCopter/events.cpp`),
/// `FS_GCS_ENABLE` = 0 disables it, and `GUID_TIMEOUT` is how long GUIDED flies the last
/// velocity target before zeroing it and hovering (`ArduCopter/mode_guided.cpp`,
/// `velaccel_control_run`, `get_timeout_ms`).
const ARDUPILOT_PARAMS: &[ParamRule] = &[
    ParamRule {
        name: "SYSID_MYGCS",
        unsafe_because: |v, cfg| {
            (v.round() as i64 != i64::from(cfg.system_id)).then(|| {
                format!(
                    "SYSID_MYGCS = {v} but ehc sends as system {id}: ArduPilot's GCS failsafe counts only SYSID_MYGCS's heartbeats and never sees ehc stop; set SYSID_MYGCS = {id}",
                    id = cfg.system_id
                )
            })
        },
    },
    ParamRule {
        name: "FS_GCS_ENABLE",
        unsafe_because: |v, _| {
            (v.round() == 0.0).then(|| {
                "FS_GCS_ENABLE = 0: no GCS failsafe, so a dead ehc leaves the vehicle hovering in GUIDED; set FS_GCS_ENABLE = 1 (RTL)".to_string()
            })
        },
    },
    ParamRule {
        name: "GUID_TIMEOUT",
        unsafe_because: |v, _| {
            (v > MAX_SAFE_SETPOINT_TIMEOUT_S).then(|| {
                format!(
                    "GUID_TIMEOUT = {v} s: after ehc's stream stops, GUIDED flies the last velocity that long before it hovers; set it to at most {MAX_SAFE_SETPOINT_TIMEOUT_S} s"
                )
            })
        },
    },
];

/// PX4: `COM_OF_LOSS_T` is how long OFFBOARD waits for a setpoint before its offboard-loss
/// action `COM_OBL_RC_ACT` (PX4 docs, "Offboard Mode"; parameter reference: 0 Position,
/// 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm).
const PX4_PARAMS: &[ParamRule] = &[
    ParamRule {
        name: "COM_OF_LOSS_T",
        unsafe_because: |v, _| {
            (v > MAX_SAFE_SETPOINT_TIMEOUT_S).then(|| {
                format!(
                    "COM_OF_LOSS_T = {v} s: OFFBOARD flies the last setpoint that long after ehc's stream stops; set it to at most {MAX_SAFE_SETPOINT_TIMEOUT_S} s"
                )
            })
        },
    },
    ParamRule {
        name: "COM_OBL_RC_ACT",
        unsafe_because: |v, _| match v.round() as i64 {
            0 | 3 | 4 | 5 => None,
            1 | 2 => Some(format!(
                "COM_OBL_RC_ACT = {v}: the offboard-loss action is a manual mode, which needs a pilot on the sticks; set 5 (Hold), 3 (Return) or 4 (Land)"
            )),
            _ => Some(format!(
                "COM_OBL_RC_ACT = {v}: the offboard-loss action terminates or disarms in flight; set 5 (Hold), 3 (Return) or 4 (Land)"
            )),
        },
    },
];

/// A setpoint timeout longer than this flies a stale command too far, seconds (at 10 m/s, 10 m).
pub const MAX_SAFE_SETPOINT_TIMEOUT_S: f32 = 1.0;

/// Unanswered PARAM_REQUEST_READs are resent after this long, seconds…
const PARAM_RESEND_S: f64 = 2.0;

/// …up to this many sends, then reported.
const PARAM_SENDS: u32 = 3;

/// Counters of what the link did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Heartbeats sent.
    pub heartbeats_sent: u64,
    /// Heartbeats received from the autopilot.
    pub heartbeats_received: u64,
    /// Setpoints sent.
    pub setpoints_sent: u64,
    /// Setpoints held back during an ArduPilot takeoff.
    pub setpoints_withheld: u64,
    /// COMMAND_LONGs sent, resends included.
    pub commands_sent: u64,
    /// Commands acknowledged as accepted.
    pub commands_accepted: u64,
    /// Commands refused or never acknowledged.
    pub commands_failed: u64,
    /// Times the link was lost.
    pub link_losses: u64,
}

/// One autopilot, the protocol state with it. See the module docs.
#[derive(Debug)]
pub struct AutopilotLink {
    cfg: MavlinkConfig,
    started_s: f64,
    target: Option<(u8, u8)>,
    firmware: Option<Firmware>,
    last_heartbeat_s: Option<f64>,
    link_up: bool,
    next_heartbeat_s: f64,
    telemetry: Telemetry,
    telemetry_fresh: bool,
    setpoint: Option<(VelocityCommand, f64)>,
    stream_since_s: Option<f64>,
    next_setpoint_s: f64,
    queue: VecDeque<PendingCommand>,
    in_flight: Option<InFlight>,
    arming: ArmingStep,
    mode_lost_reported: bool,
    was_in_companion_mode: bool,
    events: Vec<LinkEvent>,
    counters: LinkCounters,
    gimbal_goal_deg: Option<f32>,
    gimbal: GimbalControl,
    next_gimbal_s: f64,
    /// The failsafe parameters asked for, with their values once read.
    params: Vec<(&'static ParamRule, Option<f32>)>,
    /// When they were last asked for, and how many times.
    params_asked: Option<(f64, u32)>,
    /// What the vehicle state lacked when last said (None: not said yet).
    missing_said: Option<Vec<String>>,
}

fn mav_result_name(r: MavResult) -> String {
    format!("{r:?}")
}

impl AutopilotLink {
    /// A link that starts at `now_s` (seconds on any monotonic clock).
    pub fn new(cfg: MavlinkConfig, now_s: f64) -> Self {
        Self {
            cfg,
            started_s: now_s,
            target: None,
            firmware: None,
            last_heartbeat_s: None,
            link_up: false,
            next_heartbeat_s: now_s,
            telemetry: Telemetry::default(),
            telemetry_fresh: false,
            setpoint: None,
            stream_since_s: None,
            next_setpoint_s: now_s,
            queue: VecDeque::new(),
            in_flight: None,
            arming: ArmingStep::Idle,
            mode_lost_reported: false,
            was_in_companion_mode: false,
            events: Vec::new(),
            counters: LinkCounters::default(),
            gimbal_goal_deg: None,
            gimbal: GimbalControl::Idle,
            next_gimbal_s: now_s,
            params: Vec::new(),
            params_asked: None,
            missing_said: None,
        }
    }

    /// Ask the gimbal for `pitch_deg` below the horizon (negative down); see the module docs.
    pub fn set_gimbal_pitch(&mut self, pitch_deg: f32) {
        if pitch_deg.is_finite() {
            self.gimbal_goal_deg = Some(pitch_deg.clamp(-90.0, 30.0));
        }
    }

    /// The autopilot's system and component id, once heard.
    pub fn target(&self) -> Option<(u8, u8)> {
        self.target
    }

    /// Its firmware, once known.
    pub fn firmware(&self) -> Option<Firmware> {
        self.firmware
    }

    /// Whether its HEARTBEAT is current.
    pub fn link_up(&self) -> bool {
        self.link_up
    }

    /// The merged telemetry so far.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// The arming sequence's step.
    pub fn arming(&self) -> ArmingStep {
        self.arming
    }

    /// Counters.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<LinkEvent> {
        std::mem::take(&mut self.events)
    }

    /// The telemetry, if position or attitude changed since the last call and the vehicle
    /// state is complete ([`Telemetry::missing`]). Whenever what is missing changes, an event
    /// says so: `fc_state_incomplete` naming each missing piece, `fc_state_complete` once
    /// nothing is.
    pub fn take_telemetry(&mut self) -> Option<Telemetry> {
        if !std::mem::take(&mut self.telemetry_fresh) {
            return None;
        }
        let missing = self.telemetry.missing();
        if self.missing_said.as_ref() != Some(&missing) {
            if missing.is_empty() {
                self.event(
                    "fc_state_complete",
                    "vehicle state complete: position, attitude and battery are published".into(),
                );
            } else {
                self.warn_event(
                    "fc_state_incomplete",
                    format!(
                        "vehicle state withheld (no dispatch, no arming) until it has {}",
                        missing.join(", ")
                    ),
                );
            }
            self.missing_said = Some(missing.clone());
        }
        missing.is_empty().then_some(self.telemetry)
    }

    fn event(&mut self, kind: &'static str, reason: String) {
        log::info!(target: "ehc_mavlink", "{kind}: {reason}");
        self.events.push(LinkEvent { kind, reason });
    }

    fn warn_event(&mut self, kind: &'static str, reason: String) {
        log::warn!(target: "ehc_mavlink", "{kind}: {reason}");
        self.events.push(LinkEvent { kind, reason });
    }

    /// A PARAM_VALUE: one of the failsafe parameters asked for at start, judged.
    fn on_param_value(&mut self, p: &PARAM_VALUE_DATA) {
        let name = String::from_utf8_lossy(&p.param_id[..]).trim_end_matches('\0').to_string();
        let Some(slot) = self.params.iter_mut().find(|(rule, _)| rule.name == name) else { return };
        if slot.1.is_some() {
            return;
        }
        // PX4 sends integer parameters bytewise in the float (MAV_PROTOCOL_CAPABILITY_PARAM_
        // ENCODE_BYTEWISE); ArduPilot casts them (PARAM_ENCODE_C_CAST).
        let integer = matches!(
            p.param_type,
            MavParamType::MAV_PARAM_TYPE_INT32
                | MavParamType::MAV_PARAM_TYPE_UINT32
                | MavParamType::MAV_PARAM_TYPE_INT16
                | MavParamType::MAV_PARAM_TYPE_UINT16
                | MavParamType::MAV_PARAM_TYPE_INT8
                | MavParamType::MAV_PARAM_TYPE_UINT8
        );
        let value = if integer && self.firmware == Some(Firmware::Px4) {
            p.param_value.to_bits() as i32 as f32
        } else {
            p.param_value
        };
        slot.1 = Some(value);
        let rule = slot.0;
        match (rule.unsafe_because)(value, &self.cfg) {
            Some(why) => self.warn_event("fc_param_unsafe", why),
            None => log::info!(target: "ehc_mavlink", "{} = {value}: safe", rule.name),
        }
        if self.params.iter().all(|(_, v)| v.is_some()) {
            let all: Vec<String> =
                self.params.iter().map(|(r, v)| format!("{} = {}", r.name, v.unwrap_or(f32::NAN))).collect();
            self.event("fc_params_read", format!("failsafe parameters: {}", all.join(", ")));
        }
    }

    /// PARAM_REQUEST_READ for the failsafe parameters not read yet: once the firmware is
    /// known, again every [`PARAM_RESEND_S`] up to [`PARAM_SENDS`] times, then the unanswered
    /// ones are reported.
    fn ask_params(&mut self, now_s: f64, sys: u8, comp: u8, out: &mut Vec<MavMessage>) {
        let Some(fw) = self.firmware else { return };
        if self.params_asked.is_none() {
            let rules = match fw {
                Firmware::Ardupilot => ARDUPILOT_PARAMS,
                Firmware::Px4 => PX4_PARAMS,
            };
            self.params = rules.iter().map(|r| (r, None)).collect();
        }
        let sends = match self.params_asked {
            None => 0,
            Some((at, n)) if n < PARAM_SENDS && now_s - at >= PARAM_RESEND_S => n,
            Some((at, n)) if n == PARAM_SENDS && now_s - at >= PARAM_RESEND_S => {
                self.params_asked = Some((at, n + 1));
                let unanswered: Vec<&str> =
                    self.params.iter().filter(|(_, v)| v.is_none()).map(|(r, _)| r.name).collect();
                if !unanswered.is_empty() {
                    self.warn_event(
                        "fc_param_unsafe",
                        format!(
                            "failsafe parameters unanswered after {PARAM_SENDS} requests: {} (check them by hand, docs/jetson.md)",
                            unanswered.join(", ")
                        ),
                    );
                }
                return;
            }
            Some(_) => return,
        };
        self.params_asked = Some((now_s, sends + 1));
        for (rule, _) in self.params.iter().filter(|(_, v)| v.is_none()) {
            out.push(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: sys,
                target_component: comp,
                param_id: rule.name.into(),
            }));
        }
    }

    /// A message from the link.
    pub fn on_message(&mut self, now_s: f64, header: &MavHeader, msg: &MavMessage) {
        let sys = header.system_id as u8;
        let comp = header.component_id;
        if let MavMessage::HEARTBEAT(hb) = msg {
            self.discover(sys, comp, hb);
        }
        // The gimbal is its own component of the vehicle's system.
        if let MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(g) = msg
            && self.target.is_some_and(|(s, _)| s == sys)
        {
            let [w, x, y, z] = g.q;
            let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin().to_degrees();
            if pitch.is_finite() {
                self.telemetry.gimbal_pitch_deg = Some(pitch);
            }
            return;
        }
        if self.target != Some((sys, comp)) {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(now_s, hb),
            MavMessage::GLOBAL_POSITION_INT(p) => {
                let t = &mut self.telemetry;
                t.lat_deg = f64::from(p.lat) * 1e-7;
                t.lon_deg = f64::from(p.lon) * 1e-7;
                t.alt_amsl_m = f64::from(p.alt) * 1e-3;
                t.relative_alt_m = p.relative_alt as f32 * 1e-3;
                t.velocity_ned_m_s = [f32::from(p.vx) * 0.01, f32::from(p.vy) * 0.01, f32::from(p.vz) * 0.01];
                t.has_position = true;
                self.telemetry_fresh = true;
            }
            MavMessage::ATTITUDE(a) if [a.roll, a.pitch, a.yaw].iter().all(|v| v.is_finite()) => {
                self.telemetry.attitude_rpy_rad = [a.roll, a.pitch, a.yaw];
                self.telemetry.has_attitude = true;
                self.telemetry_fresh = true;
            }
            MavMessage::SYS_STATUS(s) => {
                let b = &mut self.telemetry.battery;
                // UINT16_MAX, −1: not known (MAVLink SYS_STATUS field docs).
                if s.voltage_battery != u16::MAX {
                    b.voltage_v = f32::from(s.voltage_battery) * 1e-3;
                }
                if s.current_battery >= 0 {
                    b.current_a = f32::from(s.current_battery) * 0.01;
                }
                if s.battery_remaining >= 0 {
                    b.remaining = f32::from(s.battery_remaining) * 0.01;
                    self.telemetry.battery_known = true;
                }
            }
            MavMessage::BATTERY_STATUS(s) if s.id == 0 => {
                let b = &mut self.telemetry.battery;
                if s.current_consumed >= 0 {
                    b.consumed_mah = s.current_consumed as f32;
                }
                let cells: Vec<u16> = s.voltages.iter().copied().filter(|&mv| mv != u16::MAX).collect();
                if !cells.is_empty() {
                    b.voltage_v = cells.iter().map(|&mv| f32::from(mv)).sum::<f32>() * 1e-3;
                }
                if s.current_battery >= 0 {
                    b.current_a = f32::from(s.current_battery) * 0.01;
                }
                if s.battery_remaining >= 0 {
                    b.remaining = f32::from(s.battery_remaining) * 0.01;
                    self.telemetry.battery_known = true;
                }
            }
            MavMessage::EXTENDED_SYS_STATE(s) => self.telemetry.landed_state = Some(s.landed_state),
            MavMessage::GPS_RAW_INT(g) => self.telemetry.gps_fix = Some(g.fix_type),
            MavMessage::HOME_POSITION(_) | MavMessage::GPS_GLOBAL_ORIGIN(_) => {
                self.telemetry.origin_known = true
            }
            MavMessage::PARAM_VALUE(p) => self.on_param_value(p),
            MavMessage::COMMAND_ACK(ack) => self.on_ack(now_s, ack),
            _ => {}
        }
    }

    fn discover(&mut self, sys: u8, comp: u8, hb: &HEARTBEAT_DATA) {
        if self.target.is_some() || hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
            return;
        }
        if self.cfg.target_system != 0 && self.cfg.target_system != sys {
            return;
        }
        let firmware = match (self.cfg.autopilot, hb.autopilot) {
            (AutopilotKind::Px4, _) => Some(Firmware::Px4),
            (AutopilotKind::Ardupilot, _) => Some(Firmware::Ardupilot),
            (AutopilotKind::Auto, MavAutopilot::MAV_AUTOPILOT_PX4) => Some(Firmware::Px4),
            (AutopilotKind::Auto, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA) => Some(Firmware::Ardupilot),
            (AutopilotKind::Auto, _) => None,
        };
        self.target = Some((sys, comp));
        self.firmware = firmware;
        let fw = firmware.map_or_else(
            || format!("{:?} (modes unknown: set mavlink.autopilot)", hb.autopilot),
            |f| f.name().to_string(),
        );
        self.event("fc_connected", format!("MAVLink autopilot {sys}/{comp}: {fw}, {:?}", hb.mavtype));
        if self.cfg.telemetry_rate_hz > 0.0 {
            let fast_us = 1e6 / self.cfg.telemetry_rate_hz;
            for (id, interval_us) in [
                (GLOBAL_POSITION_INT_DATA::ID, fast_us),
                (ATTITUDE_DATA::ID, fast_us),
                (SYS_STATUS_DATA::ID, 1e6),
                (BATTERY_STATUS_DATA::ID, 1e6),
                // The landed state gates the ArduPilot takeoff's end: as fast as the position.
                (EXTENDED_SYS_STATE_DATA::ID, fast_us),
                (GPS_RAW_INT_DATA::ID, 1e6),
                (HOME_POSITION_DATA::ID, 1e6),
            ] {
                self.queue.push_back(PendingCommand {
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    params: [id as f32, interval_us as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
                    purpose: Purpose::Telemetry,
                });
            }
        }
    }

    fn on_heartbeat(&mut self, now_s: f64, hb: &HEARTBEAT_DATA) {
        self.counters.heartbeats_received += 1;
        self.last_heartbeat_s = Some(now_s);
        if !self.link_up {
            self.link_up = true;
            if self.counters.link_losses > 0 {
                self.event("fc_link_restored", "MAVLink: the autopilot's HEARTBEAT is back".into());
            }
        }
        let was_armed = self.telemetry.armed;
        self.telemetry.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        self.telemetry.custom_mode = hb.custom_mode;
        if let Some(fw) = self.firmware {
            let ours = fw.in_companion_mode(hb.custom_mode);
            if ours {
                self.mode_lost_reported = false;
            } else if was_armed
                && self.telemetry.armed
                && !self.mode_lost_reported
                && self.was_in_companion_mode
            {
                self.mode_lost_reported = true;
                self.event(
                    "fc_mode_lost",
                    format!(
                        "{} left {} (custom mode {:#x}): the autopilot or a pilot has control",
                        fw.name(),
                        fw.companion_mode_name(),
                        hb.custom_mode
                    ),
                );
            }
            self.was_in_companion_mode = ours;
        }
        if self.telemetry.armed && !was_armed {
            self.event("fc_armed", "MAVLink: the autopilot reports armed".into());
        }
    }

    fn on_ack(&mut self, now_s: f64, ack: &COMMAND_ACK_DATA) {
        let Some(mut f) = self.in_flight else { return };
        if ack.command != f.pending.command {
            return;
        }
        match ack.result {
            MavResult::MAV_RESULT_ACCEPTED => {
                self.in_flight = None;
                self.counters.commands_accepted += 1;
                self.command_done(now_s, f.pending, Ok(()));
            }
            MavResult::MAV_RESULT_IN_PROGRESS => {
                f.deadline_s = now_s + self.cfg.command_ack_timeout_s;
                self.in_flight = Some(f);
            }
            other => {
                self.in_flight = None;
                self.counters.commands_failed += 1;
                self.command_done(now_s, f.pending, Err(format!("refused: {}", mav_result_name(other))));
            }
        }
    }

    fn command_done(&mut self, now_s: f64, cmd: PendingCommand, outcome: Result<(), String>) {
        if cmd.purpose == Purpose::Gimbal {
            // Not a flight matter: the mission flies on with a fixed camera.
            match outcome {
                Ok(()) => self.gimbal = GimbalControl::InControl,
                Err(why) => {
                    self.gimbal = GimbalControl::Unavailable;
                    self.event(
                        "fc_gimbal_unavailable",
                        format!("gimbal manager: configure {why}; the camera keeps its pitch"),
                    );
                }
            }
            return;
        }
        let is_mode = cmd.command == MavCmd::MAV_CMD_DO_SET_MODE;
        if let Err(why) = &outcome {
            let kind = match (is_mode, why.starts_with("refused")) {
                (true, _) => "fc_mode_refused",
                (false, true) => "fc_command_rejected",
                (false, false) => "fc_command_timeout",
            };
            self.event(kind, format!("{:?} {why}", cmd.command));
        }
        if cmd.purpose != Purpose::Sequence {
            return;
        }
        let fw = self.firmware;
        match (outcome, self.arming, fw) {
            (Err(why), step, _) => {
                self.arming = ArmingStep::Backoff { until_s: now_s + self.cfg.arm_retry_after_s };
                self.event(
                    "fc_arming_failed",
                    format!(
                        "arming sequence stopped at {step:?}: {:?} {why}; retrying in {} s",
                        cmd.command, self.cfg.arm_retry_after_s
                    ),
                );
            }
            (Ok(()), ArmingStep::Mode, _) => {
                self.arming = ArmingStep::Arm;
                self.push_front(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    Purpose::Sequence,
                );
            }
            (Ok(()), ArmingStep::Arm, Some(Firmware::Ardupilot)) => {
                self.arming = ArmingStep::Takeoff;
                let p = self.takeoff_params(self.cfg.takeoff_altitude_m);
                self.push_front(MavCmd::MAV_CMD_NAV_TAKEOFF, p, Purpose::Sequence);
            }
            (Ok(()), ArmingStep::Takeoff, _) => {
                self.arming = ArmingStep::Climbing {
                    until_s: now_s + self.cfg.takeoff_timeout_s,
                    heartbeats_before: self.counters.heartbeats_received,
                };
            }
            (Ok(()), ArmingStep::Arm, _) => {
                self.arming = ArmingStep::Confirm { until_s: now_s + self.cfg.arm_retry_after_s };
            }
            _ => {}
        }
    }

    fn push_front(&mut self, command: MavCmd, params: [f32; 7], purpose: Purpose) {
        self.queue.push_front(PendingCommand { command, params, purpose });
    }

    /// MAV_CMD_NAV_TAKEOFF parameters: param7 is the altitude — above home for ArduPilot in
    /// GUIDED, AMSL for PX4 (home AMSL = GLOBAL_POSITION_INT alt − relative_alt).
    fn takeoff_params(&self, altitude_m: f32) -> [f32; 7] {
        let alt = match self.firmware {
            Some(Firmware::Px4) => {
                let home_amsl = self.telemetry.alt_amsl_m - f64::from(self.telemetry.relative_alt_m);
                (home_amsl + f64::from(altitude_m)) as f32
            }
            _ => altitude_m,
        };
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, alt]
    }

    /// The latest velocity command from the autonomy.
    pub fn set_setpoint(&mut self, now_s: f64, cmd: VelocityCommand) {
        if cmd.is_finite() {
            self.setpoint = Some((cmd, now_s));
        }
    }

    /// Queue a request; `Err` says why it cannot be sent (no autopilot, unknown firmware).
    pub fn request(&mut self, req: FlightRequest) -> Result<(), String> {
        if self.target.is_none() {
            return Err(format!("{req:?}: no autopilot heard yet"));
        }
        let fw = self
            .firmware
            .ok_or_else(|| format!("{req:?}: the autopilot's firmware is unknown (set mavlink.autopilot)"));
        let (command, params) = match req {
            FlightRequest::Arm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            FlightRequest::Disarm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
            FlightRequest::Takeoff { altitude_m } => {
                (MavCmd::MAV_CMD_NAV_TAKEOFF, self.takeoff_params(altitude_m))
            }
            FlightRequest::Land => {
                (MavCmd::MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN])
            }
            FlightRequest::ReturnToLaunch => (MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            FlightRequest::CompanionMode => {
                let [a, b, c] = fw?.companion_mode_params();
                (MavCmd::MAV_CMD_DO_SET_MODE, [a, b, c, 0.0, 0.0, 0.0, 0.0])
            }
        };
        self.queue.push_back(PendingCommand { command, params, purpose: Purpose::Request });
        Ok(())
    }

    fn setpoint_live(&self, now_s: f64) -> Option<VelocityCommand> {
        self.setpoint.filter(|(_, at)| now_s - at <= self.cfg.setpoint_hold_s).map(|(c, _)| c)
    }

    /// Advance to `now_s`: timeouts, the arming sequence; returns the messages to send now.
    pub fn poll(&mut self, now_s: f64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        // Link loss.
        if self.link_up && self.last_heartbeat_s.is_some_and(|t| now_s - t > self.cfg.link_timeout_s) {
            self.link_up = false;
            self.counters.link_losses += 1;
            let silent = now_s - self.last_heartbeat_s.unwrap_or(now_s);
            let (sys, comp) = self.target.unwrap_or((0, 0));
            self.event(
                "fc_link_lost",
                format!("MAVLink: no HEARTBEAT from autopilot {sys}/{comp} for {silent:.1} s"),
            );
        }
        // Heartbeat.
        if now_s >= self.next_heartbeat_s {
            self.next_heartbeat_s = advance(self.next_heartbeat_s, 1.0 / self.cfg.heartbeat_rate_hz, now_s);
            self.counters.heartbeats_sent += 1;
            out.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
        }
        let Some((target_sys, target_comp)) = self.target else { return out };
        // Setpoint stream.
        self.ask_params(now_s, target_sys, target_comp, &mut out);
        let live = self.setpoint_live(now_s);
        match live {
            Some(_) if self.arming.holds_setpoints() => {
                if now_s >= self.next_setpoint_s {
                    self.next_setpoint_s =
                        advance(self.next_setpoint_s, 1.0 / self.cfg.setpoint_rate_hz, now_s);
                    self.counters.setpoints_withheld += 1;
                }
            }
            Some(cmd) => {
                if self.stream_since_s.is_none() {
                    self.stream_since_s = Some(now_s);
                    self.next_setpoint_s = now_s;
                }
                if now_s >= self.next_setpoint_s {
                    self.next_setpoint_s =
                        advance(self.next_setpoint_s, 1.0 / self.cfg.setpoint_rate_hz, now_s);
                    self.counters.setpoints_sent += 1;
                    out.push(self.setpoint_message(now_s, target_sys, target_comp, &cmd));
                }
            }
            None => self.stream_since_s = None,
        }
        self.step_arming(now_s, live);
        // The gimbal: take control once, then stream the pitch asked.
        if let Some(goal) = self.gimbal_goal_deg.filter(|_| self.link_up) {
            match self.gimbal {
                GimbalControl::Idle => {
                    self.gimbal = GimbalControl::Configuring;
                    self.queue.push_back(PendingCommand {
                        command: MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
                        params: [-2.0, -2.0, -1.0, -1.0, 0.0, 0.0, 0.0],
                        purpose: Purpose::Gimbal,
                    });
                }
                GimbalControl::InControl if now_s >= self.next_gimbal_s => {
                    self.next_gimbal_s = advance(self.next_gimbal_s, 1.0 / GIMBAL_RATE_HZ, now_s);
                    out.push(MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(GIMBAL_MANAGER_SET_PITCHYAW_DATA {
                        flags: GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_ROLL_LOCK
                            | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_PITCH_LOCK,
                        pitch: goal.to_radians(),
                        yaw: 0.0,
                        pitch_rate: f32::NAN,
                        yaw_rate: f32::NAN,
                        target_system: target_sys,
                        target_component: target_comp,
                        gimbal_device_id: 0,
                    }));
                }
                _ => {}
            }
        }
        // Commands: resend or give up on the one in flight, else start the next.
        if let Some(mut f) = self.in_flight
            && now_s >= f.deadline_s
        {
            if f.sends > self.cfg.command_retries {
                self.in_flight = None;
                self.counters.commands_failed += 1;
                let why = format!("not acknowledged after {} sends", f.sends);
                self.command_done(now_s, f.pending, Err(why));
            } else {
                f.sends += 1;
                f.deadline_s = now_s + self.cfg.command_ack_timeout_s;
                self.in_flight = Some(f);
                self.counters.commands_sent += 1;
                out.push(self.command_message(target_sys, target_comp, &f));
            }
        }
        if self.in_flight.is_none()
            && let Some(pending) = self.queue.pop_front()
        {
            let f = InFlight { pending, sends: 1, deadline_s: now_s + self.cfg.command_ack_timeout_s };
            self.in_flight = Some(f);
            self.counters.commands_sent += 1;
            out.push(self.command_message(target_sys, target_comp, &f));
        }
        out
    }

    fn step_arming(&mut self, now_s: f64, live: Option<VelocityCommand>) {
        let Some(fw) = self.firmware else { return };
        let wants_climb = live.is_some_and(|c| c.up_m_s > ARM_CLIMB_THRESHOLD_M_S);
        let landed_disarmed = !self.telemetry.armed && self.telemetry.landed(self.cfg.landed_height_m);
        match self.arming {
            ArmingStep::Idle
                if wants_climb && landed_disarmed && self.link_up && self.telemetry.missing().is_empty() =>
            {
                match fw {
                    Firmware::Px4 => {
                        self.arming = ArmingStep::Prestream { since_s: self.stream_since_s.unwrap_or(now_s) }
                    }
                    Firmware::Ardupilot => self.start_mode_change(fw),
                }
            }
            ArmingStep::Prestream { since_s } => {
                if !wants_climb {
                    self.arming = ArmingStep::Idle;
                } else if now_s - since_s >= self.cfg.offboard_prestream_s {
                    self.start_mode_change(fw);
                }
            }
            ArmingStep::Confirm { until_s } => {
                if self.telemetry.armed {
                    self.arming = ArmingStep::Idle;
                } else if now_s >= until_s {
                    self.arming = ArmingStep::Backoff { until_s: now_s + self.cfg.arm_retry_after_s };
                    self.event(
                        "fc_arming_failed",
                        "arm accepted but the HEARTBEAT still says disarmed".into(),
                    );
                }
            }
            ArmingStep::Climbing { until_s, heartbeats_before } => {
                let t = self.telemetry;
                let height_m = AIRBORNE_SHARE_OF_TAKEOFF * self.cfg.takeoff_altitude_m;
                if t.armed && t.airborne(height_m) {
                    self.arming = ArmingStep::Idle;
                    self.event(
                        "fc_airborne",
                        format!(
                            "takeoff done at {:.1} m above home: the setpoint stream resumes",
                            t.relative_alt_m
                        ),
                    );
                } else if self.counters.heartbeats_received > heartbeats_before && !t.armed {
                    self.takeoff_failed(format!(
                        "the vehicle disarmed during the takeoff, {:.1} m above home",
                        t.relative_alt_m
                    ));
                } else if now_s >= until_s {
                    self.takeoff_failed(format!(
                        "not airborne {:.0} s after the takeoff was accepted ({:.1} m above home, landed state {:?})",
                        self.cfg.takeoff_timeout_s, t.relative_alt_m, t.landed_state
                    ));
                }
            }
            ArmingStep::TakeoffFailed if !wants_climb => self.arming = ArmingStep::Idle,
            ArmingStep::Backoff { until_s } if now_s >= until_s => self.arming = ArmingStep::Idle,
            _ => {}
        }
    }

    fn takeoff_failed(&mut self, why: String) {
        self.arming = ArmingStep::TakeoffFailed;
        self.warn_event(
            "fc_takeoff_failed",
            format!("{why}: takeoff abandoned, not retried while the climb is still asked"),
        );
    }

    fn start_mode_change(&mut self, fw: Firmware) {
        let [a, b, c] = fw.companion_mode_params();
        self.arming = ArmingStep::Mode;
        self.push_front(MavCmd::MAV_CMD_DO_SET_MODE, [a, b, c, 0.0, 0.0, 0.0, 0.0], Purpose::Sequence);
    }

    // MAV_FRAME_BODY_NED is marked superseded by BODY_FRD in the common dialect, but BODY_FRD
    // tilts with the body and ArduPilot does not take it here; see `crate::frames`.
    #[allow(deprecated)]
    fn setpoint_message(&self, now_s: f64, sys: u8, comp: u8, cmd: &VelocityCommand) -> MavMessage {
        let v = BodyNedVelocity::from(cmd);
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: self.boot_ms(now_s),
            x: 0.0,
            y: 0.0,
            z: 0.0,
            vx: v.vx_m_s,
            vy: v.vy_m_s,
            vz: v.vz_m_s,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: v.yaw_rate_rad_s,
            type_mask: PositionTargetTypemask::from_bits_truncate(type_mask::VELOCITY_AND_YAW_RATE),
            target_system: sys,
            target_component: comp,
            coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
        })
    }

    fn command_message(&self, sys: u8, comp: u8, f: &InFlight) -> MavMessage {
        let p = f.pending.params;
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: f.pending.command,
            target_system: sys,
            target_component: comp,
            // MAVLink command protocol: 0 on the first send, +1 on each resend.
            confirmation: (f.sends - 1).min(255) as u8,
        })
    }

    fn boot_ms(&self, now_s: f64) -> u32 {
        ((now_s - self.started_s).max(0.0) * 1e3) as u64 as u32
    }
}

/// The next tick of a periodic schedule after `now_s`, without bursts after a stall.
fn advance(next_s: f64, period_s: f64, now_s: f64) -> f64 {
    let n = next_s + period_s;
    if n <= now_s { now_s + period_s } else { n }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AP: MavHeader = MavHeader { system_id: 1, component_id: 1, sequence: 0 };

    fn heartbeat(autopilot: MavAutopilot, armed: bool, custom_mode: u32) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_HEXAROTOR,
            autopilot,
            base_mode,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn on_pad() -> MavMessage {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat: 79_570_000,
            lon: 807_600_000,
            alt: 150_000,
            relative_alt: 0,
            ..Default::default()
        })
    }

    fn ack(command: MavCmd, result: MavResult) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
    }

    fn commands(out: &[MavMessage]) -> Vec<COMMAND_LONG_DATA> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_LONG(c) => Some(c.clone()),
                _ => None,
            })
            .collect()
    }

    fn cfg() -> MavlinkConfig {
        MavlinkConfig { telemetry_rate_hz: 0.0, ..Default::default() }
    }

    /// The rest of a complete vehicle state: a 3-D fix, a home, the battery.
    fn fix_home_battery(link: &mut AutopilotLink, t: f64) {
        link.on_message(
            t,
            &AP,
            &MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                ..Default::default()
            }),
        );
        link.on_message(t, &AP, &MavMessage::HOME_POSITION(HOME_POSITION_DATA::default()));
        link.on_message(t, &AP, &MavMessage::ATTITUDE(ATTITUDE_DATA::default()));
        link.on_message(
            t,
            &AP,
            &MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                voltage_battery: 24_000,
                battery_remaining: 80,
                ..Default::default()
            }),
        );
    }

    fn landed_state(state: MavLandedState) -> MavMessage {
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: state,
        })
    }

    /// A minimal autopilot: heartbeats at 1 Hz, a position on the pad, a complete state, and
    /// `answer` for each COMMAND_LONG (None: no ACK). Runs `link` from `t0` to `t1` in 10 ms
    /// ticks.
    fn fly(
        link: &mut AutopilotLink,
        t0: f64,
        t1: f64,
        autopilot: MavAutopilot,
        setpoint: Option<VelocityCommand>,
        answer: &mut dyn FnMut(&COMMAND_LONG_DATA) -> Option<MavResult>,
    ) -> Vec<(f64, MavMessage)> {
        fly_vehicle(link, t0, t1, autopilot, setpoint, answer, Some(1.0))
    }

    /// [`fly`], with EXTENDED_SYS_STATE at each heartbeat: TAKEOFF from an accepted
    /// NAV_TAKEOFF, IN_AIR from `lifts_off_after_s` after it (None: never).
    fn fly_vehicle(
        link: &mut AutopilotLink,
        t0: f64,
        t1: f64,
        autopilot: MavAutopilot,
        setpoint: Option<VelocityCommand>,
        answer: &mut dyn FnMut(&COMMAND_LONG_DATA) -> Option<MavResult>,
        lifts_off_after_s: Option<f64>,
    ) -> Vec<(f64, MavMessage)> {
        let mut sent = Vec::new();
        let mut t = t0;
        let mut next_hb = t0;
        let mut armed = false;
        let mut mode = 0;
        let mut takeoff_at: Option<f64> = None;
        while t < t1 {
            if t >= next_hb {
                next_hb += 1.0;
                link.on_message(t, &AP, &heartbeat(autopilot, armed, mode));
                link.on_message(t, &AP, &on_pad());
                fix_home_battery(link, t);
                let state = match (takeoff_at, lifts_off_after_s) {
                    (Some(at), Some(after)) if t - at >= after => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                    (Some(_), _) => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                    (None, _) => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                };
                link.on_message(t, &AP, &landed_state(state));
            }
            if let Some(sp) = setpoint {
                link.set_setpoint(t, sp);
            }
            for m in link.poll(t) {
                if let MavMessage::COMMAND_LONG(c) = &m
                    && let Some(result) = answer(c)
                {
                    if result == MavResult::MAV_RESULT_ACCEPTED {
                        match c.command {
                            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => armed = c.param1 == 1.0,
                            MavCmd::MAV_CMD_DO_SET_MODE => mode = c.param2 as u32,
                            MavCmd::MAV_CMD_NAV_TAKEOFF => takeoff_at = Some(t),
                            _ => {}
                        }
                    }
                    link.on_message(t, &AP, &ack(c.command, result));
                }
                sent.push((t, m));
            }
            t += 0.01;
        }
        sent
    }

    fn gimbal_status(pitch_deg: f32) -> MavMessage {
        let half = pitch_deg.to_radians() * 0.5;
        MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
            q: [half.cos(), 0.0, half.sin(), 0.0],
            ..Default::default()
        })
    }

    #[test]
    fn the_gimbal_is_configured_once_then_its_pitch_streamed_and_its_attitude_read() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        link.set_gimbal_pitch(-40.0);
        let out = fly(&mut link, 0.0, 2.0, MavAutopilot::MAV_AUTOPILOT_PX4, None, &mut |_| {
            Some(MavResult::MAV_RESULT_ACCEPTED)
        });
        let configures: Vec<&COMMAND_LONG_DATA> = out
            .iter()
            .filter_map(|(_, m)| match m {
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE => {
                    Some(c)
                }
                _ => None,
            })
            .collect();
        assert_eq!(configures.len(), 1);
        assert_eq!((configures[0].param1, configures[0].param2), (-2.0, -2.0), "take primary control");
        let pitches: Vec<(f64, &GIMBAL_MANAGER_SET_PITCHYAW_DATA)> = out
            .iter()
            .filter_map(|(t, m)| match m {
                MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(p) => Some((*t, p)),
                _ => None,
            })
            .collect();
        // About 10 Hz for the ~2 s after the ACK.
        assert!((17..=21).contains(&pitches.len()), "{}", pitches.len());
        let p = pitches[0].1;
        assert!(
            (p.pitch - (-40f32).to_radians()).abs() < 1e-6 && (p.target_system, p.target_component) == (1, 1)
        );
        assert!(
            p.flags.contains(GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_PITCH_LOCK) && p.pitch_rate.is_nan()
        );
        // The gimbal (its own component) reports its attitude.
        let gimbal = MavHeader { system_id: 1, component_id: 154, sequence: 0 };
        link.on_message(2.0, &gimbal, &gimbal_status(-38.5));
        assert!((link.telemetry().gimbal_pitch_deg.unwrap() - -38.5).abs() < 1e-3);
        // From another system: ignored.
        link.on_message(2.0, &MavHeader { system_id: 7, ..gimbal }, &gimbal_status(-10.0));
        assert!((link.telemetry().gimbal_pitch_deg.unwrap() - -38.5).abs() < 1e-3);
    }

    #[test]
    fn a_vehicle_without_a_gimbal_manager_is_told_once_and_flies_on() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        link.set_gimbal_pitch(-40.0);
        let out = fly(&mut link, 0.0, 3.0, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, None, &mut |c| {
            (c.command == MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE)
                .then_some(MavResult::MAV_RESULT_UNSUPPORTED)
        });
        assert!(!out.iter().any(|(_, m)| matches!(m, MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(_))));
        let ev = link.take_events();
        let gimbal: Vec<&LinkEvent> = ev.iter().filter(|e| e.kind == "fc_gimbal_unavailable").collect();
        assert_eq!(gimbal.len(), 1, "{ev:?}");
        // Not a flight failure: nothing the mission would count against arming.
        assert!(!ev.iter().any(|e| e.kind == "fc_command_rejected"), "{ev:?}");
        link.set_gimbal_pitch(-30.0);
        let later = fly(&mut link, 3.0, 4.0, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, None, &mut |_| None);
        assert!(commands(&later.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>()).is_empty());
    }

    const CLIMB: VelocityCommand =
        VelocityCommand { forward_m_s: 0.0, right_m_s: 0.0, up_m_s: 1.0, yaw_rate_rad_s: 0.0 };

    #[test]
    fn heartbeats_at_1_hz_and_link_loss_then_restore() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        let out = fly(&mut link, 0.0, 5.0, MavAutopilot::MAV_AUTOPILOT_PX4, None, &mut |_| None);
        let hbs = out.iter().filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_))).count();
        assert_eq!(hbs, 5, "one per second over 5 s");
        let ev = link.take_events();
        assert_eq!(ev[0].kind, "fc_connected");
        assert!(ev[0].reason.contains("PX4"), "{ev:?}");
        assert_eq!(link.firmware(), Some(Firmware::Px4));
        // Silence: the last heartbeat was at t = 4 s; lost once 3 s have passed, not before.
        // (The failsafe parameters this autopilot never answered are reported meanwhile.)
        let link_events = |link: &mut AutopilotLink| -> Vec<LinkEvent> {
            link.take_events().into_iter().filter(|e| !e.kind.starts_with("fc_param")).collect()
        };
        for t in [5.0, 6.0, 6.99] {
            link.poll(t);
        }
        assert!(link_events(&mut link).is_empty() && link.link_up());
        link.poll(7.02);
        let ev = link_events(&mut link);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].kind, "fc_link_lost");
        assert!(ev[0].reason.contains("3.0 s"), "{ev:?}");
        link.poll(8.0);
        assert!(link.take_events().is_empty(), "reported once");
        link.on_message(9.0, &AP, &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0));
        assert_eq!(link.take_events()[0].kind, "fc_link_restored");
        assert_eq!(link.counters().link_losses, 1);
    }

    #[test]
    fn ardupilot_climb_on_the_pad_sets_guided_arms_and_takes_off() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        let out =
            fly(&mut link, 0.0, 3.0, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, Some(CLIMB), &mut |_| {
                Some(MavResult::MAV_RESULT_ACCEPTED)
            });
        let cmds = commands(&out.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>());
        let seq: Vec<MavCmd> = cmds.iter().map(|c| c.command).collect();
        assert_eq!(
            seq,
            [MavCmd::MAV_CMD_DO_SET_MODE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavCmd::MAV_CMD_NAV_TAKEOFF]
        );
        assert_eq!((cmds[0].param1, cmds[0].param2), (1.0, ardupilot::GUIDED as f32));
        assert_eq!(cmds[1].param1, 1.0);
        assert_eq!(cmds[2].param7, 5.0, "takeoff altitude above home");
        assert!(cmds.iter().all(|c| (c.target_system, c.target_component, c.confirmation) == (1, 1, 0)));
        // Setpoints streamed at 20 Hz, but none from the takeoff command until EXTENDED_SYS_STATE
        // said IN_AIR (the fake vehicle: at the first heartbeat 1 s or more after the takeoff,
        // t = 2 s).
        let takeoff_t = out
            .iter()
            .find(
                |(_, m)| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_NAV_TAKEOFF),
            )
            .unwrap()
            .0;
        let sp: Vec<f64> = out
            .iter()
            .filter_map(|(t, m)| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)).then_some(*t))
            .collect();
        assert!(!sp.iter().any(|t| (takeoff_t..2.0).contains(t)), "a setpoint during the takeoff: {sp:?}");
        let before = sp.iter().filter(|t| **t < takeoff_t).count();
        let after = sp.iter().filter(|t| **t >= 2.0).count();
        assert!(before >= 1 && (19..=21).contains(&after), "{before} before the takeoff, {after} after 2 s");
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) =
            &out.iter().find(|(_, m)| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))).unwrap().1
        else {
            unreachable!()
        };
        assert_eq!(s.type_mask.bits(), 1479);
        assert_eq!(s.vz, -1.0, "climb is negative down");
        let kinds: Vec<&str> = link.take_events().iter().map(|e| e.kind).collect();
        assert!(kinds.contains(&"fc_armed") && kinds.contains(&"fc_airborne"), "{kinds:?}");
        assert_eq!(link.arming(), ArmingStep::Idle, "airborne: sequence done");
        assert!(link.counters().setpoints_withheld > 0);
    }

    #[test]
    fn an_ardupilot_takeoff_not_airborne_in_time_fails_once_and_is_not_retried() {
        let mut link = AutopilotLink::new(MavlinkConfig { takeoff_timeout_s: 2.0, ..cfg() }, 0.0);
        let out = fly_vehicle(
            &mut link,
            0.0,
            12.0,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            Some(CLIMB),
            &mut |_| Some(MavResult::MAV_RESULT_ACCEPTED),
            None,
        );
        let cmds = commands(&out.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>());
        assert_eq!(cmds.len(), 3, "mode, arm, takeoff, and nothing more: {cmds:?}");
        let ev = link.take_events();
        let failed: Vec<&LinkEvent> = ev.iter().filter(|e| e.kind == "fc_takeoff_failed").collect();
        assert_eq!(failed.len(), 1, "{ev:?}");
        assert!(failed[0].reason.contains("not airborne 2 s after"), "{failed:?}");
        assert_eq!(link.arming(), ArmingStep::TakeoffFailed);
        // Setpoints go on once the takeoff is given up (landed, ArduCopter holds ground idle).
        assert!(
            out.iter().any(|(t, m)| *t > 5.0 && matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))
        );
        // The autonomy stops asking: a later climb may try again.
        link.poll(12.6);
        assert_eq!(link.arming(), ArmingStep::Idle);
    }

    #[test]
    fn the_state_is_withheld_until_complete_and_what_is_missing_is_said() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        link.on_message(0.0, &AP, &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, false, 0));
        // ArduPilot before its EKF origin: 0°, 0°, no fix, no battery.
        link.on_message(0.1, &AP, &MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA::default()));
        link.on_message(0.1, &AP, &MavMessage::ATTITUDE(ATTITUDE_DATA::default()));
        assert!(link.take_telemetry().is_none());
        let ev = link.take_events();
        let said = &ev.iter().find(|e| e.kind == "fc_state_incomplete").unwrap().reason;
        for piece in ["3-D GPS fix", "EKF origin", "0°, 0°", "battery"] {
            assert!(said.contains(piece), "{said}");
        }
        // Said again only when what is missing changes.
        link.on_message(0.2, &AP, &MavMessage::ATTITUDE(ATTITUDE_DATA::default()));
        assert!(link.take_telemetry().is_none() && link.take_events().is_empty());
        // A climb is asked: nothing arms on an incomplete state.
        link.set_setpoint(0.3, CLIMB);
        assert!(commands(&link.poll(0.3)).iter().all(|c| c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL));
        assert_eq!(link.arming(), ArmingStep::Idle);
        fix_home_battery(&mut link, 0.4);
        link.on_message(0.4, &AP, &on_pad());
        let t = link.take_telemetry().expect("complete");
        assert!((t.battery.remaining - 0.8).abs() < 1e-6 && t.lat_deg > 7.0);
        assert_eq!(link.take_events()[0].kind, "fc_state_complete");
    }

    fn param(name: &str, value: f32, param_type: MavParamType) -> MavMessage {
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: 3,
            param_index: 0,
            param_id: name.into(),
            param_type,
        })
    }

    #[test]
    fn failsafe_parameters_are_asked_for_and_judged() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        link.on_message(0.0, &AP, &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, false, 0));
        let asked: Vec<String> = link
            .poll(0.0)
            .iter()
            .filter_map(|m| match m {
                MavMessage::PARAM_REQUEST_READ(p) => Some(p.param_id.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect();
        assert_eq!(asked, ["SYSID_MYGCS", "FS_GCS_ENABLE", "GUID_TIMEOUT"]);
        // ArduPilot casts integers to the float.
        link.on_message(0.1, &AP, &param("SYSID_MYGCS", 255.0, MavParamType::MAV_PARAM_TYPE_INT16));
        link.on_message(0.1, &AP, &param("FS_GCS_ENABLE", 1.0, MavParamType::MAV_PARAM_TYPE_INT8));
        // Unanswered: asked again after 2 s.
        let again = link.poll(2.1).iter().filter(|m| matches!(m, MavMessage::PARAM_REQUEST_READ(_))).count();
        assert_eq!(again, 1);
        link.on_message(2.2, &AP, &param("GUID_TIMEOUT", 0.5, MavParamType::MAV_PARAM_TYPE_REAL32));
        let ev = link.take_events();
        let unsafe_: Vec<&str> =
            ev.iter().filter(|e| e.kind == "fc_param_unsafe").map(|e| e.reason.as_str()).collect();
        assert!(unsafe_.len() == 1 && unsafe_[0].contains("SYSID_MYGCS = 255"), "{ev:?}");
        assert!(ev.iter().any(|e| e.kind == "fc_params_read"));
        // PX4 sends integers bytewise.
        let mut px4 = AutopilotLink::new(cfg(), 0.0);
        px4.on_message(0.0, &AP, &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0));
        px4.poll(0.0);
        px4.on_message(
            0.1,
            &AP,
            &param("COM_OBL_RC_ACT", f32::from_bits(7), MavParamType::MAV_PARAM_TYPE_INT32),
        );
        let ev = px4.take_events();
        assert!(
            ev.iter().any(|e| e.kind == "fc_param_unsafe" && e.reason.contains("COM_OBL_RC_ACT = 7")),
            "{ev:?}"
        );
    }

    #[test]
    fn px4_streams_before_offboard_and_a_refused_mode_is_reported_and_retried_later() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        let mut first_mode_at = None;
        let out = fly(&mut link, 0.0, 7.0, MavAutopilot::MAV_AUTOPILOT_PX4, Some(CLIMB), &mut |c| {
            Some(if c.command == MavCmd::MAV_CMD_DO_SET_MODE {
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            } else {
                MavResult::MAV_RESULT_ACCEPTED
            })
        });
        for (t, m) in &out {
            if let MavMessage::COMMAND_LONG(c) = m {
                assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE, "never arms without the mode");
                assert_eq!(c.param2, px4::MAIN_OFFBOARD as f32);
                first_mode_at.get_or_insert(*t);
            }
        }
        let first = first_mode_at.unwrap();
        assert!((1.5..1.6).contains(&first), "OFFBOARD asked after {first} s of streaming (1.5 s prestream)");
        let modes = commands(&out.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>()).len();
        assert_eq!(modes, 2, "refused at 1.5 s, retried after arm_retry_after_s (5 s)");
        let ev = link.take_events();
        let refused: Vec<&LinkEvent> = ev.iter().filter(|e| e.kind == "fc_mode_refused").collect();
        assert_eq!(refused.len(), 2);
        assert!(refused[0].reason.contains("TEMPORARILY_REJECTED"), "{refused:?}");
        assert!(ev.iter().any(|e| e.kind == "fc_arming_failed"));
    }

    #[test]
    fn unacknowledged_commands_are_resent_then_reported() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        fly(&mut link, 0.0, 0.05, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, None, &mut |_| None);
        link.take_events();
        link.request(FlightRequest::Land).unwrap();
        let out = fly(&mut link, 0.05, 6.0, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, None, &mut |_| None);
        let cmds: Vec<(f64, u8)> = out
            .iter()
            .filter_map(|(t, m)| match m {
                MavMessage::COMMAND_LONG(c) => Some((*t, c.confirmation)),
                _ => None,
            })
            .collect();
        assert_eq!(cmds.iter().map(|c| c.1).collect::<Vec<_>>(), [0, 1, 2, 3], "first send + 3 retries");
        for w in cmds.windows(2) {
            assert!((w[1].0 - w[0].0 - 1.0).abs() < 0.02, "1 s ACK timeout: {cmds:?}");
        }
        let ev = link.take_events();
        assert_eq!(ev.len(), 1, "{ev:?}");
        assert_eq!(ev[0].kind, "fc_command_timeout");
        assert!(ev[0].reason.contains("MAV_CMD_NAV_LAND") && ev[0].reason.contains("4 sends"), "{ev:?}");
        // In progress: wait, do not resend.
        link.request(FlightRequest::ReturnToLaunch).unwrap();
        let out = link.poll(6.5);
        assert_eq!(commands(&out).len(), 1);
        link.on_message(
            6.6,
            &AP,
            &ack(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, MavResult::MAV_RESULT_IN_PROGRESS),
        );
        assert!(commands(&link.poll(7.55)).is_empty(), "deadline moved by IN_PROGRESS");
        link.on_message(7.6, &AP, &ack(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, MavResult::MAV_RESULT_ACCEPTED));
        assert!(commands(&link.poll(9.0)).is_empty());
        assert_eq!(link.counters().commands_accepted, 1);
        assert_eq!(link.counters().commands_sent, 5, "4 sends of LAND, 1 of RTL");
    }

    #[test]
    fn the_stream_stops_when_the_autonomy_does_and_telemetry_only_from_the_autopilot() {
        let mut link = AutopilotLink::new(cfg(), 0.0);
        fly(&mut link, 0.0, 0.05, MavAutopilot::MAV_AUTOPILOT_PX4, None, &mut |_| None);
        link.set_setpoint(0.1, VelocityCommand { forward_m_s: 2.0, ..Default::default() });
        let n = |out: &[MavMessage]| {
            out.iter().filter(|m| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))).count()
        };
        let mut streamed = 0;
        let mut t = 0.1;
        while t < 2.0 {
            streamed += n(&link.poll(t));
            t += 0.01;
        }
        assert!((10..=12).contains(&streamed), "0.5 s hold at 20 Hz: {streamed}");
        // A gimbal's ATTITUDE (component 154) is not the vehicle's.
        let gimbal = MavHeader { system_id: 1, component_id: 154, sequence: 0 };
        link.on_message(
            2.0,
            &gimbal,
            &MavMessage::ATTITUDE(ATTITUDE_DATA { yaw: 1.0, ..Default::default() }),
        );
        assert_eq!(link.telemetry().attitude_rpy_rad, [0.0; 3], "the gimbal's yaw is not the vehicle's");
        link.on_message(2.0, &AP, &MavMessage::ATTITUDE(ATTITUDE_DATA { yaw: 1.0, ..Default::default() }));
        assert_eq!(link.telemetry().attitude_rpy_rad, [0.0, 0.0, 1.0]);
        assert!(link.take_telemetry().is_some());
        assert!(link.take_telemetry().is_none(), "nothing new");
    }
}

//! # ehc_mavlink — the flight controller over MAVLink 2 (PX4, ArduPilot)
//!
//! The hardware counterpart of the simulator's drone: the same `VehicleState` comes in, the
//! same `VelocityCommand`s go out, so the autonomy schedule runs unchanged. The paper's DJI N3
//! is discontinued and its SDK needs online activation; PX4 and ArduPilot both speak the open
//! MAVLink protocol, over a UART or UDP. An I/O thread owns the link ([`transport`]: `udpin`,
//! `udpout`, `serial`), frames bytes ([`codec`]: a resynchronising MAVLink 1/2 decoder over
//! the `mavlink` crate's `common` dialect) and runs the protocol ([`autopilot`]: heartbeat,
//! link loss, telemetry, commands with ACK and retries, mode changes, the setpoint stream and
//! the arming sequence); Bevy systems only exchange channel messages with it, so neither a
//! dead link nor a slow autopilot can stall the control step, and no byte received can panic.
//! [`frames`] documents (and tests) the NED/FRD ↔ ENU/FLU conversions.
//!
//! # Reads
//! - `VelocityCommand` (the last of the step; after the flight envelope): streamed at
//!   `setpoint_rate_hz` as SET_POSITION_TARGET_LOCAL_NED, `MAV_FRAME_BODY_NED`, type mask 1479
//!   (velocity and yaw rate), while refreshed within `setpoint_hold_s`. A climb asked while
//!   landed and disarmed, with a complete vehicle state, arms the vehicle, as the simulator does
//!   (PX4: stream, OFFBOARD, arm; ArduPilot: GUIDED, arm, takeoff, and no setpoint until the
//!   vehicle is airborne).
//! - [`MavlinkRequest`]: arm, disarm, takeoff, land, return to launch, companion mode, as
//!   COMMAND_LONG.
//! - `GimbalCommand`: the camera gimbal's pitch (MAVLink gimbal protocol v2: configure for
//!   control, then GIMBAL_MANAGER_SET_PITCHYAW at 10 Hz).
//! - `WorldConfig` (resource): `base` is the ENU origin of the published position.
//!
//! # Writes
//! - `VehicleState`, one per step in which GLOBAL_POSITION_INT or ATTITUDE arrived, once the
//!   state is complete (a 3-D fix, an EKF origin / home, a position that is not 0°, 0°, an
//!   attitude, a battery report): ENU position (east/north from the fix, up = height above the autopilot's home),
//!   ENU velocity, body(FLU)→ENU attitude, compass heading, battery, armed, landed.
//! - The `CameraGeometry` resource's gimbal pitch, from GIMBAL_DEVICE_ATTITUDE_STATUS, when both
//!   exist.
//! - `MissionEvent`s (the log): `fc_connected`, `fc_link_lost` (no HEARTBEAT for
//!   `link_timeout_s`), `fc_link_restored`, `fc_command_rejected`, `fc_command_timeout`,
//!   `fc_mode_refused`, `fc_arming_failed`, `fc_armed`, `fc_mode_lost`, `fc_takeoff_failed`,
//!   each also as a typed `FlightControllerEvent` (for the mission); and, for the log only,
//!   `fc_airborne`, `fc_gimbal_unavailable`, `fc_state_incomplete` / `fc_state_complete` (what
//!   the vehicle state still lacks), `fc_param_unsafe` / `fc_params_read` (the autopilot's
//!   failsafe parameters, read at start).
//! - [`MavlinkStatus`] (resource): link, firmware, mode, arming step, counters.
//!
//! Sound and camera power commands are not the flight controller's; other backends take them.
//!
//! # Runs in
//! [`MavlinkSystems::Receive`] in `EhcPhase::Sense`; [`MavlinkSystems::Send`] in `EhcPhase::Act`,
//! after `ehc_flight::FlightSystems::Guard`. The protocol's own timing (heartbeat, stream rate,
//! ACK timeouts) runs on the I/O thread's wall clock, independent of the step.
//!
//! # Configuration
//! [`MavlinkConfig`], section `[mavlink]` (defaults; sources in `configs/default.toml`):
//! `connection = "udpin:0.0.0.0:14540"`, `system_id = 1`, `component_id = 191`,
//! `target_system = 0` (first autopilot heard), `autopilot = "auto"`, `heartbeat_rate_hz = 1`,
//! `link_timeout_s = 3`, `setpoint_rate_hz = 20`, `setpoint_hold_s = 0.5`,
//! `offboard_prestream_s = 1.5`, `command_ack_timeout_s = 1`, `command_retries = 3`,
//! `arm_retry_after_s = 5`, `takeoff_altitude_m = 5`, `takeoff_timeout_s = 15`,
//! `telemetry_rate_hz = 10`,
//! `landed_height_m = 0.3`.
//!
//! # Example
//! ```no_run
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_mavlink::{MavlinkConfig, MavlinkPlugin};
//!
//! let config = MavlinkConfig { connection: "udpin:0.0.0.0:14540".into(), ..Default::default() };
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
//!     .add_plugins(MavlinkPlugin::open(&config).expect("open the MAVLink link"));
//! app.update();
//! ```
//!
//! # Testing
//! Unit tests cover the frames, the codec (garbage, cuts, bit errors) and the protocol with a
//! synthetic clock; `tests/pymavlink_peer.rs` flies the plugin against `tests/mavlink_peer.py`,
//! an autopilot played by pymavlink (which ehc did not write), over UDP loopback, with the
//! rules of ArduCopter or PX4 (`--profile`, each rule citing the autopilot's source or docs).

pub mod autopilot;
pub mod codec;
pub mod config;
pub mod frames;
mod fuzzing;
mod plugin;
pub mod transport;

pub use autopilot::{AutopilotLink, FlightRequest, LinkEvent, Telemetry};
pub use config::{AutopilotKind, Connection, MavlinkConfig};
pub use plugin::{
    MavlinkError, MavlinkLink, MavlinkPlugin, MavlinkRequest, MavlinkStatus, MavlinkSystems, vehicle_state,
};

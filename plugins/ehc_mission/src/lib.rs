//! # ehc_mission — what the drone does, and why
//!
//! The mission decides where the drone goes, what the camera and the bee sound do, and when to
//! give up. Two missions share one guidance law ([`guidance`]):
//! * the **herding mission** ([`herd_mission`]): the paper's state machine as Bevy `States`
//!   (Idle → Takeoff → Transit → Acquire → Herd → Return → Land, plus LinkLost), dispatched by
//!   the ground base, herding with the visual servo of `ehc_pid` on the geometry of [`herding`]
//!   and the memory of members out of view of [`herd_memory`], on one estimate of the herd from
//!   collar and camera ([`herd_estimate`]) and in the mode of what it senses ([`sensing`]),
//!   guarded by the failsafes of [`failsafe`] (battery reserve, geofence, link loss);
//! * a **scripted waypoint mission** ([`waypoints`], `mode = "waypoints"`) for patrols and tests.
//!
//! Both fly under one **failsafe policy** ([`failsafe_policy`]): a pure function from the
//! step's conditions ([`failsafe_monitor`] gathers them) to the one most severe action (none <
//! warn < hold < return < land < disarm < yield), in every phase from the pad to the landing
//! ([`failsafe_waypoints`] applies it to the waypoints).
//!
//! It also holds the **ground base** ([`ground_base`]): the farm station's geofence that turns
//! collar reports into intrusion events, an alert log and dispatch requests.
//!
//! # Reads
//! `VehicleState`, `TagReport`, `DispatchRequest`, `Tracks`, `ehc_pid::ServoCommand`, the
//! `CameraGeometry` resource (herding); `TagReport` (ground base).
//!
//! # Writes
//! `VelocityCommand`, `SoundCommand`, `CameraCommand`, `MissionEvent` (every transition, with
//! its reason; failsafes), `IntrusionEvent`, `DispatchRequest`; resources
//! [`MissionState`] (Bevy state), [`Sortie`], `ehc_pid::ServoTarget`, [`ScriptedMission`],
//! [`GroundBase`].
//!
//! # Runs in
//! [`GroundBaseSystems`] then [`MissionSystems::Advance`] in `EhcPhase::Decide`;
//! [`MissionSystems::Command`] in `EhcPhase::Control`, after `ehc_pid::ServoSystems::Compute`.
//!
//! # Configuration
//! `[mission]` ([`MissionConfig`]): `mode`, guidance (cruise speed, gains), `[mission.herd]`
//! ([`HerdConfig`], with `[mission.herd.estimate]`), `[mission.failsafe]` ([`FailsafeConfig`]), `[[mission.waypoints]]`;
//! `[ground_base]` ([`GroundBaseConfig`]): geofence margins, herds.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_mission::{MissionConfig, ScriptedMissionPlugin, Waypoint};
//!
//! let mut app = App::new();
//! let mut config = MissionConfig::default();
//! config.waypoints.push(Waypoint { position_m: [0.0, 0.0, 20.0], hold_s: 5.0, bee_sound: false, land: false });
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
//!     .add_plugins(ScriptedMissionPlugin(config));
//! app.update();
//! ```
pub mod failsafe;
pub mod failsafe_monitor;
pub mod failsafe_policy;
pub mod failsafe_waypoints;
pub mod ground_base;
pub mod guidance;
pub mod herd_config;
pub mod herd_estimate;
pub mod herd_memory;
pub mod herd_mission;
pub mod herding;
pub mod sensing;
pub mod waypoints;

pub use ground_base::{GroundBase, GroundBaseConfig, GroundBasePlugin, GroundBaseSystems};
pub use herd_config::{FailsafeConfig, HerdConfig, MissionMode, NoFlyZone};
pub use herd_mission::{HerdMissionPlugin, MissionState, Sortie};
pub use waypoints::{MissionConfig, MissionSystems, ScriptedMission, ScriptedMissionPlugin, Waypoint};

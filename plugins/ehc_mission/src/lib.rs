//! # ehc_mission — what the drone does, and why
//!
//! The mission decides where the drone goes and when the bee sound is on. The full state machine
//! of the paper (Idle → Takeoff → Transit → Acquire → Herd → Return → Land, with failsafes) comes
//! with the mission issue; today this crate provides the piece it will build on: a **scripted
//! waypoint mission** ([`waypoints`]) that flies a list of ENU waypoints (take off, transit, hold
//! with or without the bee sound, land) through the same `VelocityCommand` interface the visual
//! servo will use. It also holds the **ground base** ([`ground_base`]): the farm station's
//! geofence that turns collar reports into intrusion events, an alert log and dispatch requests.
//!
//! # Reads
//! `VehicleState`, `TagReport` (ground base).
//!
//! # Writes
//! `VelocityCommand`, `SoundCommand`, `MissionEvent` (`waypoint_reached`, `landed`,
//! `mission_complete`), `IntrusionEvent`, `DispatchRequest`; resources [`ScriptedMission`],
//! [`GroundBase`].
//!
//! # Runs in
//! [`MissionSystems::Advance`] and [`GroundBaseSystems`] in `EhcPhase::Decide`,
//! [`MissionSystems::Command`] in `EhcPhase::Control`.
//!
//! # Configuration
//! `[mission]` ([`MissionConfig`]): cruise speed, acceptance radius, gains and
//! `[[mission.waypoints]]`; `[ground_base]` ([`GroundBaseConfig`]): geofence margins, herds.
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
pub mod ground_base;
pub mod guidance;
pub mod herd_config;
pub mod herd_mission;
pub mod herding;
pub mod waypoints;

pub use ground_base::{GroundBase, GroundBaseConfig, GroundBasePlugin, GroundBaseSystems};
pub use herd_config::{FailsafeConfig, HerdConfig, MissionMode, NoFlyZone};
pub use herd_mission::{HerdMissionPlugin, MissionState, Sortie};
pub use waypoints::{MissionConfig, MissionSystems, ScriptedMission, ScriptedMissionPlugin, Waypoint};

//! # ehc_core — the contract every ehc plugin shares
//!
//! ehc is one Bevy application whose autonomy (radio, GPS, detector, tracker, association, PID,
//! mission) runs the same way against a simulated world or real hardware. This crate is the only
//! thing those pieces have in common: the phases of the control step, the messages that cross
//! plugin boundaries, the clock, the seeded randomness and the configuration rules.
//!
//! # Schedules and sets
//! All ehc systems run in [`FixedUpdate`](bevy::app::FixedUpdate), in the chained phases of
//! [`EhcPhase`] (see [`schedule`] for the one-page data flow):
//! `Sense → Perceive → Associate → Decide → Control → Act`.
//! A *backend* (the simulator, or a hardware driver) only touches `Sense` (it publishes sensor data)
//! and `Act` (it drains commands). Physics, when simulated, steps in `FixedPostUpdate`, after `Act`.
//!
//! # Reads
//! Nothing: this crate defines types and the clock.
//!
//! # Writes
//! Registers every message in [`messages`], inserts [`SeededRng`] and [`Time<Fixed>`] settings.
//!
//! # Configuration
//! [`CoreConfig`]: `[core]` in `configs/default.toml` (`step_hz`, `seed`, `clock`).
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//!
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 7)));
//! app.add_systems(FixedUpdate, (|| {}).in_set(EhcPhase::Decide));
//! app.update();
//! assert_eq!(app.world().resource::<SeededRng>().seed(), 7);
//! ```

pub mod camera;
pub mod config;
pub mod limits;
pub mod messages;
pub mod rng;
pub mod schedule;
pub mod time;
pub mod world;

pub use camera::CameraGeometry;

pub use config::{ConfigError, ConfigIssue, Validate, Validator};
pub use rng::SeededRng;
pub use schedule::EhcPhase;
pub use time::{ClockMode, ControlStep, CoreConfig, EhcCorePlugin};

/// What a plugin or user of ehc usually needs.
pub mod prelude {
    pub use crate::camera::CameraGeometry;
    pub use crate::messages::*;
    pub use crate::rng::SeededRng;
    pub use crate::schedule::EhcPhase;
    pub use crate::time::{ClockMode, ControlStep, CoreConfig, EhcCorePlugin};
    pub use crate::world::{GeoOrigin, ProtectedArea, WorldConfig};
}

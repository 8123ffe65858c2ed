//! # ehc_gps — GPS fixes from NMEA 0183, placed in the farm's local frame
//!
//! The drone and every elephant tag carry a GPS receiver. This crate turns the receivers' NMEA
//! 0183 sentences into position fixes ([`GpsFix`](ehc_core::messages::GpsFix)) in WGS84 and in
//! the local East-North-Up frame anchored at the ground base, which is the frame all of ehc's
//! autonomy works in. It holds three pieces, usable without Bevy: an NMEA parser ([`nmea`]:
//! framing, mandatory checksum, GGA and RMC with field-level errors), WGS84 geodesy
//! ([`geodesy`]: geodetic ↔ ECEF ↔ ENU, f64, exact to far below a millimetre), and the plugin.
//!
//! Fixes are published from GGA only: GGA carries the fix quality, satellite count, HDOP and
//! altitude that `GpsFix` holds; RMC has none of them. RMC sentences are still parsed, checked and
//! counted ([`GpsStats::rmc_with_fix`], [`GpsStats::no_fix`]). A sentence that says there is no
//! fix (GGA quality 0, or 6/7/8: dead reckoning, manual, simulator) produces no `GpsFix`.
//!
//! The parser is our own rather than the `nmea` crate: ehc needs only GGA and RMC, a rejection
//! that names the field and text at fault (the `nmea` crate reports nom parse errors without the
//! field), a mandatory checksum, and no extra dependency tree (`nom`, `chrono`, `heapless`) in a
//! two-core build.
//!
//! The parser is covered by property tests (GGA and RMC built from arbitrary valid field values
//! round-trip) and a seeded run of 400 000 mutated and random sentences through the invariant
//! checks of the `fuzzing` module (feature `fuzzing`); the `nmea` cargo-fuzz target in
//! `plugins/ehc_tag_radio/fuzz/` runs the same checks for as long as wanted.
//!
//! # Reads
//! - [`NmeaSentence`](ehc_core::messages::NmeaSentence) messages (from a backend, `Sense`).
//! - [`WorldConfig`](ehc_core::world::WorldConfig) resource, if present: its `base` is the ENU
//!   origin. Without it, `GpsFix::enu_m` is zero (only the WGS84 fields are meaningful).
//! - [`GpsConfig`] resource (inserted by the plugin).
//!
//! # Writes
//! - [`GpsFix`](ehc_core::messages::GpsFix) messages, one per GGA sentence with an acceptable fix,
//!   `source` and `stamp_s` copied from the sentence; `alt_m` is height above the ellipsoid
//!   (GGA altitude + geoid separation).
//! - [`GpsStats`] resource: every sentence counted by outcome; rejections by reason. Rejections are
//!   logged with the `log` crate (target `ehc_gps`, level warn).
//!
//! # Runs in
//! `FixedUpdate`, [`EhcPhase::Perceive`](ehc_core::EhcPhase::Perceive), set [`GpsSystems`].
//!
//! # Configuration
//! [`GpsConfig`], section `[gps]`:
//! - `min_satellites = 4`: fewest satellites in use for a fix to be published.
//! - `max_hdop = 10.0`: largest HDOP for a fix to be published.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_gps::{GpsPlugin, GpsStats};
//!
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), GpsPlugin::default()));
//! app.world_mut().write_message(NmeaSentence {
//!     source: GpsSource::Drone,
//!     stamp_s: 0.0,
//!     text: "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47".into(),
//! });
//! app.update();
//! app.update();
//! assert_eq!(app.world().resource::<GpsStats>().fixes_published, 1);
//! ```

#[cfg(any(test, feature = "fuzzing"))]
pub mod fuzzing;
pub mod geodesy;
pub mod nmea;
#[cfg(test)]
mod nmea_proptest;
mod plugin;

pub use geodesy::{EnuFrame, Geodetic, ecef_to_geodetic, geodetic_to_ecef};
pub use nmea::{Gga, NmeaError, NmeaMessage, Rmc, parse_sentence};
pub use plugin::{FixRejection, GpsConfig, GpsPlugin, GpsStats, GpsSystems, NmeaRejections, fix_from_gga};

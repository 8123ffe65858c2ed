//! # ehc_tag_radio — authenticated position reports from the elephants' collar tags
//!
//! Each elephant wears a GPS collar tag with an XBee radio; when it hears the ground base's beacon
//! it wakes and reports its fix. This crate is ehc's end of that link: it reassembles XBee API
//! frames from the serial byte stream ([`xbee`]), checks that each tag packet is genuine and new
//! (truncated HMAC-SHA256 per tag, [`payload`]; a sliding replay window per tag, [`replay`];
//! both together in [`auth`]), and publishes a `TagReport` with the fix placed in the farm's
//! ENU frame. [`serial`] is the hardware backend that moves the bytes between the XBee's UART and
//! the app. The codecs are plain Rust, usable without Bevy (a simulator uses
//! [`TagPayload::seal`] and [`XbeeFrame::encode`] to play the tags).
//!
//! Wire formats (byte tables in the modules):
//! * XBee API frame ([`xbee`]): `7E`, length (u16 BE), frame data, checksum
//!   `0xFF − (Σ frame data & 0xFF)`; API mode 2 escapes `7E 7D 11 13` after the delimiter as
//!   `7D, byte ^ 0x20`. Types 0x10 Transmit Request, 0x90 Receive Packet, 0x8B Transmit Status are
//!   typed, others passed through.
//! * Tag payload v1 ([`payload`]), 38 bytes: version, tag id, sequence, GPS time (Unix s), lat/lon
//!   (1e-7°), altitude (cm above the ellipsoid), HDOP (×100), satellites, fix type, battery (mV),
//!   wake state, then an 8-byte truncated HMAC-SHA256 of the first 30 bytes.
//!
//! # Reads
//! - [`RadioBytes`](ehc_core::messages::RadioBytes) messages, in any chunking (`Sense`: from
//!   [`SerialXbeePlugin`] on hardware, or the simulator).
//! - [`WorldConfig`](ehc_core::world::WorldConfig) resource, if present: its `base` is the ENU
//!   origin. Without it (and for packets whose fix type is "no fix") `fix.enu_m` is zero.
//! - [`XbeeTransmit`] messages (by [`SerialXbeePlugin`], in `Act`).
//!
//! # Writes
//! - [`TagReport`](ehc_core::messages::TagReport) messages, one per accepted Receive Packet;
//!   `stamp_s` is that of the `RadioBytes` that completed the frame; `fix.source` is
//!   `GpsSource::Tag(id)`; `hears_beacon` is the wake state.
//! - [`RadioLinkStats`] resource: bytes, framing errors, packets, reports, rejections by reason
//!   (`wrong_length`, `unknown_version`, `unknown_tag`, `bad_mac`, `duplicate`, `too_old`,
//!   `bad_field`). Each rejection is logged (`log` crate, target `ehc_tag_radio`, warn) with its
//!   reason and the sender's XBee address.
//! - With [`SerialXbeePlugin`]: `RadioBytes` from the device, bytes to the device, and
//!   [`SerialLinkStats`]. A device lost mid-run (unplugged: reads and writes fail) is logged
//!   and reopened every [`serial::RECONNECT_INTERVAL`] (1 s) without blocking the step; a device
//!   missing or refused at start is an error naming the path.
//!
//! # Runs in
//! `FixedUpdate`: decoding in [`EhcPhase::Perceive`](ehc_core::EhcPhase::Perceive) (set
//! [`TagRadioSystems`]); the serial backend reads in `Sense` and writes in `Act`.
//!
//! # Configuration
//! [`TagRadioConfig`], section `[tag_radio]`:
//! - `api_mode = 2`: the XBee's `AP` setting (1 unescaped, 2 escaped).
//! - `max_frame_data_bytes = 300`: largest frame accepted (XBee 3's 255-byte RF payload + header).
//! - `keys = []`: `{ tag_id, key_hex }` per tag, 16–64-byte keys in hex.
//! - `[tag_radio.serial]`: `path = "/dev/ttyUSB0"`, `baud = 9600`, `write_timeout_ms = 50`,
//!   `max_read_bytes_per_step = 4096`.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_tag_radio::{RadioLinkStats, TagKeyConfig, TagRadioConfig, TagRadioPlugin};
//!
//! let config = TagRadioConfig {
//!     keys: vec![TagKeyConfig { tag_id: 1, key_hex: "00".repeat(32) }],
//!     ..TagRadioConfig::default()
//! };
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), TagRadioPlugin::new(config)));
//! // On hardware, also: app.add_plugins(SerialXbeePlugin::open(&config.serial, config.api_mode)?);
//! app.world_mut().write_message(RadioBytes { stamp_s: 0.0, bytes: vec![0x7E, 0x00] });
//! app.update();
//! app.update();
//! assert_eq!(app.world().resource::<RadioLinkStats>().bytes_received, 2);
//! ```

//!
//! # Testing and fuzzing
//! Besides unit tests, the codecs have property tests (`proptest`: every frame type round-trips
//! through the streaming decoder in both API modes and any chunking; seal → open round-trips
//! and no change to a sealed payload is accepted) and a seeded mutation run of 600 000 byte
//! streams and payloads through the invariant checks of the `fuzzing` module (feature `fuzzing`),
//! which prints its seed and the failing case; `EHC_FUZZ_SEED` and `EHC_FUZZ_CASES` change
//! the seed and the number of cases. For longer runs, `fuzz/` holds cargo-fuzz targets
//! (`xbee_decoder`, `tag_payload`, and `nmea` for [`ehc_gps`]), outside the workspace:
//! ```text
//! cargo install cargo-fuzz
//! cd plugins/ehc_tag_radio/fuzz
//! cargo +nightly fuzz run xbee_decoder -- -max_total_time=600
//! cargo +nightly fuzz run tag_payload
//! cargo +nightly fuzz run nmea
//! ```
//! A crash is saved under `fuzz/artifacts/<target>/`; `cargo +nightly fuzz run <target> <file>`
//! replays it.

pub mod auth;
#[cfg(any(test, feature = "fuzzing"))]
pub mod fuzzing;
pub mod payload;
mod plugin;
#[cfg(test)]
mod proptests;
pub mod replay;
pub mod serial;
pub mod xbee;

pub use auth::{RejectionCounts, TagAuthenticator, TagRejection};
pub use payload::{PayloadError, TagKey, TagPayload, WakeState};
pub use plugin::{
    RadioLinkStats, TagKeyConfig, TagRadioConfig, TagRadioPlugin, TagRadioReceiver, TagRadioSystems, report,
};
pub use replay::{ReplayError, ReplayWindow};
pub use serial::{
    SerialError, SerialLinkStats, SerialXbeeBackend, SerialXbeeConfig, SerialXbeePlugin, XbeeTransmit,
};
pub use xbee::{ApiMode, DecoderStats, XbeeDecoder, XbeeError, XbeeFrame};

/// A logger that keeps every record, so tests can check what was logged.
#[cfg(test)]
pub(crate) mod test_log {
    use std::sync::{Mutex, Once};

    static LINES: Mutex<Vec<String>> = Mutex::new(Vec::new());
    static INSTALL: Once = Once::new();

    struct Capture;

    impl log::Log for Capture {
        fn enabled(&self, _: &log::Metadata) -> bool {
            true
        }
        fn log(&self, record: &log::Record) {
            let line = format!("{} {}: {}", record.level(), record.target(), record.args());
            LINES.lock().unwrap_or_else(|p| p.into_inner()).push(line);
        }
        fn flush(&self) {}
    }

    /// Install the capture logger (once per test binary).
    pub fn install() {
        INSTALL.call_once(|| {
            let _ = log::set_logger(&Capture);
            log::set_max_level(log::LevelFilter::Trace);
        });
    }

    /// Everything logged so far.
    pub fn lines() -> Vec<String> {
        LINES.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

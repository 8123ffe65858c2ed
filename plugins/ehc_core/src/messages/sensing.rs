//! Written in `Sense` (raw) and `Perceive` (decoded).
use std::sync::Arc;

use bevy::prelude::*;

/// Seconds since the run began (simulated or wall clock), the stamp of every observation.
pub type StampS = f64;

/// Raw bytes read from a radio link (an XBee in API mode), in arrival order. `Sense`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct RadioBytes {
    /// When the bytes arrived.
    pub stamp_s: StampS,
    /// The bytes, in any chunking; the decoder reassembles frames.
    pub bytes: Vec<u8>,
}

/// One NMEA 0183 sentence as received from a GPS receiver, without line ending. `Sense`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct NmeaSentence {
    /// Who produced it.
    pub source: GpsSource,
    /// When it arrived.
    pub stamp_s: StampS,
    /// e.g. `$GPGGA,...*47`.
    pub text: String,
}

/// Which receiver a fix comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GpsSource {
    /// The drone's own GPS.
    Drone,
    /// An elephant's tag, by tag id.
    Tag(u16),
}

/// Quality of a GPS fix (NMEA GGA field 6, reduced to what ehc acts on).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FixQuality {
    /// No position: never act on it.
    NoFix,
    /// Autonomous 2-D/3-D fix.
    Gps,
    /// Differential / SBAS.
    Differential,
    /// RTK fixed or float.
    Rtk,
}

/// A decoded position fix. `Perceive`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct GpsFix {
    /// Which receiver.
    pub source: GpsSource,
    /// When it was received.
    pub stamp_s: StampS,
    /// WGS84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above the ellipsoid, metres.
    pub alt_m: f64,
    /// The same position in the local ENU frame, metres.
    pub enu_m: Vec3,
    /// Horizontal dilution of precision.
    pub hdop: f32,
    /// Satellites used.
    pub satellites: u8,
    /// Fix quality.
    pub quality: FixQuality,
}

/// An authenticated report from an elephant's tag. `Perceive`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct TagReport {
    /// Tag (elephant) id.
    pub tag_id: u16,
    /// Packet sequence number.
    pub sequence: u32,
    /// When the report was received.
    pub stamp_s: StampS,
    /// UTC time of the tag's fix, Unix seconds (0 if the receiver had no time).
    pub fix_time_unix_s: u32,
    /// The tag's fix.
    pub fix: GpsFix,
    /// Tag battery, millivolts.
    pub battery_mv: u16,
    /// Whether the tag currently hears the ground base's beacon.
    pub hears_beacon: bool,
}

/// A camera image, RGB8, row-major, tightly packed. `Sense`.
#[derive(Message, Debug, Clone)]
pub struct CameraFrame {
    /// Frame counter of the camera (monotonic).
    pub frame_id: u64,
    /// When the frame was exposed.
    pub stamp_s: StampS,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes; shared, never copied between plugins.
    pub rgb: Arc<[u8]>,
}

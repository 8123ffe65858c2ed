//! NMEA 0183 sentences: framing, checksum, and the GGA and RMC sentences.
//!
//! A sentence is `$` + address (2-letter talker + 3-letter type) + `,`-separated fields + `*` +
//! two hex digits, the XOR of every byte between `$` and `*`. A trailing CR/LF is allowed. The
//! checksum is optional in the standard but required here: a sentence without it is rejected
//! ([`NmeaError::MissingChecksum`]), since a serial line drops and flips bits.
//!
//! Every field error names the sentence, the field and the offending text.
use std::fmt;

use ehc_core::messages::FixQuality;

/// NMEA 0183 caps a sentence at 82 characters; receivers in high-precision modes go beyond it
/// (u-blox with 7 decimal minutes), so up to this many are accepted and longer input is rejected.
pub const MAX_SENTENCE_LEN: usize = 160;

/// Why a sentence was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NmeaError {
    /// Nothing but whitespace.
    #[error("empty NMEA sentence")]
    Empty,
    /// A byte outside printable ASCII.
    #[error("NMEA sentence contains a non-printable or non-ASCII character at byte {at}")]
    NotAscii {
        /// Byte offset.
        at: usize,
    },
    /// Longer than [`MAX_SENTENCE_LEN`].
    #[error("NMEA sentence is {len} characters long, more than the {MAX_SENTENCE_LEN} accepted")]
    TooLong {
        /// Its length.
        len: usize,
    },
    /// Does not start with `$`.
    #[error("NMEA sentence does not start with '$': {start:?}")]
    MissingStart {
        /// The first characters.
        start: String,
    },
    /// No `*hh` at the end.
    #[error("NMEA sentence has no '*hh' checksum")]
    MissingChecksum,
    /// `*` not followed by exactly two hex digits.
    #[error("NMEA checksum {text:?} is not two hex digits")]
    BadChecksumDigits {
        /// What follows the `*`.
        text: String,
    },
    /// The checksum does not match the contents.
    #[error("NMEA checksum mismatch: sentence says {stated:02X}, contents give {computed:02X}")]
    ChecksumMismatch {
        /// The `*hh` value.
        stated: u8,
        /// XOR of the contents.
        computed: u8,
    },
    /// The address is not two talker letters + three type letters.
    #[error("NMEA address {address:?} is not a talker id and a sentence type (e.g. GPGGA)")]
    BadAddress {
        /// The address field.
        address: String,
    },
    /// A well-formed sentence of a type this parser does not decode (GSV, VTG, proprietary...).
    #[error("NMEA sentence type {address} is not decoded (only GGA and RMC are)")]
    Unsupported {
        /// The address field, e.g. `GPGSV` or `PUBX`.
        address: String,
    },
    /// Fewer fields than the sentence type requires.
    #[error("{sentence} has {found} fields, at least {needed} required")]
    TooFewFields {
        /// `GGA` or `RMC`.
        sentence: &'static str,
        /// Fields present (after the address).
        found: usize,
        /// Fields required.
        needed: usize,
    },
    /// A field that does not parse or is out of range.
    #[error("{sentence} field {index} ({field}) = {value:?}: {reason}")]
    Field {
        /// `GGA` or `RMC`.
        sentence: &'static str,
        /// Field name, e.g. `latitude`.
        field: &'static str,
        /// 1-based field number after the address.
        index: usize,
        /// The text of the field.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Who produced a sentence: the constellation (or combination) its talker id names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Talker {
    /// `GP`: GPS.
    Gps,
    /// `GL`: GLONASS.
    Glonass,
    /// `GA`: Galileo.
    Galileo,
    /// `GB` or `BD`: BeiDou.
    BeiDou,
    /// `GQ`: QZSS.
    Qzss,
    /// `GI`: NavIC (IRNSS).
    Navic,
    /// `GN`: a combined multi-constellation solution.
    Combined,
    /// Any other two-letter talker id.
    Other([u8; 2]),
}

impl Talker {
    fn from_id(id: [u8; 2]) -> Self {
        match &id {
            b"GP" => Talker::Gps,
            b"GL" => Talker::Glonass,
            b"GA" => Talker::Galileo,
            b"GB" | b"BD" => Talker::BeiDou,
            b"GQ" => Talker::Qzss,
            b"GI" => Talker::Navic,
            b"GN" => Talker::Combined,
            _ => Talker::Other(id),
        }
    }
}

/// UTC time of day.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcTime {
    /// 0–23.
    pub hour: u8,
    /// 0–59.
    pub minute: u8,
    /// 0 to < 61 (leap second), with fraction.
    pub second: f64,
}

/// UTC calendar date (RMC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtcDate {
    /// Full year; NMEA's two digits are read as 1980–2079 (GPS epoch onwards).
    pub year: u16,
    /// 1–12.
    pub month: u8,
    /// 1–31.
    pub day: u8,
}

/// A horizontal position, WGS84 degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    /// Latitude, degrees, positive north.
    pub lat_deg: f64,
    /// Longitude, degrees, positive east.
    pub lon_deg: f64,
}

/// GGA field 6, the receiver's fix quality indicator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GgaQuality {
    /// 0: fix not available or invalid.
    Invalid,
    /// 1: autonomous GPS fix.
    Gps,
    /// 2: differential (DGPS, SBAS).
    Differential,
    /// 3: PPS fix.
    Pps,
    /// 4: RTK with fixed integers.
    RtkFixed,
    /// 5: RTK float.
    RtkFloat,
    /// 6: estimated (dead reckoning).
    Estimated,
    /// 7: manual input.
    Manual,
    /// 8: simulator.
    Simulation,
}

impl GgaQuality {
    fn from_digit(d: u8) -> Option<Self> {
        Some(match d {
            0 => Self::Invalid,
            1 => Self::Gps,
            2 => Self::Differential,
            3 => Self::Pps,
            4 => Self::RtkFixed,
            5 => Self::RtkFloat,
            6 => Self::Estimated,
            7 => Self::Manual,
            8 => Self::Simulation,
            _ => return None,
        })
    }

    /// What ehc acts on. Dead reckoning, manual and simulator "fixes" are not satellite
    /// measurements, so they count as no fix.
    pub fn fix_quality(self) -> FixQuality {
        match self {
            Self::Gps | Self::Pps => FixQuality::Gps,
            Self::Differential => FixQuality::Differential,
            Self::RtkFixed | Self::RtkFloat => FixQuality::Rtk,
            Self::Invalid | Self::Estimated | Self::Manual | Self::Simulation => FixQuality::NoFix,
        }
    }
}

/// GGA: time, position, fix quality, satellites, HDOP, altitude.
#[derive(Debug, Clone, PartialEq)]
pub struct Gga {
    /// Talker.
    pub talker: Talker,
    /// UTC time of the fix.
    pub time: Option<UtcTime>,
    /// Position; present whenever quality is not [`GgaQuality::Invalid`].
    pub position: Option<LatLon>,
    /// Fix quality indicator.
    pub quality: GgaQuality,
    /// Satellites in use.
    pub satellites: Option<u8>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f32>,
    /// Antenna altitude above mean sea level (the geoid), metres.
    pub altitude_msl_m: Option<f64>,
    /// Geoid height above the WGS84 ellipsoid, metres.
    pub geoid_separation_m: Option<f64>,
}

impl Gga {
    /// Height above the WGS84 ellipsoid, metres: MSL altitude + geoid separation. A receiver that
    /// leaves the separation empty is taken to report ellipsoidal height directly.
    pub fn ellipsoid_height_m(&self) -> Option<f64> {
        self.altitude_msl_m.map(|msl| msl + self.geoid_separation_m.unwrap_or(0.0))
    }

    /// Whether ehc may act on the position: a satellite fix and a position present.
    pub fn has_fix(&self) -> bool {
        self.quality.fix_quality() != FixQuality::NoFix && self.position.is_some()
    }
}

/// RMC field 12 (NMEA 2.3+), the positioning mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RmcMode {
    /// `A`: autonomous.
    Autonomous,
    /// `D`: differential.
    Differential,
    /// `E`: estimated (dead reckoning).
    Estimated,
    /// `F`: RTK float.
    RtkFloat,
    /// `R`: RTK fixed.
    RtkFixed,
    /// `M`: manual input.
    Manual,
    /// `S`: simulator.
    Simulator,
    /// `N`: data not valid.
    NotValid,
}

/// RMC: recommended minimum data (time, validity, position, speed, course, date).
#[derive(Debug, Clone, PartialEq)]
pub struct Rmc {
    /// Talker.
    pub talker: Talker,
    /// UTC time.
    pub time: Option<UtcTime>,
    /// Status `A` (true) or `V`, void (false).
    pub status_valid: bool,
    /// Position.
    pub position: Option<LatLon>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    /// UTC date.
    pub date: Option<UtcDate>,
    /// Magnetic variation, degrees, positive east.
    pub magnetic_variation_deg: Option<f64>,
    /// Mode indicator, when the receiver sends one (NMEA 2.3+).
    pub mode: Option<RmcMode>,
}

impl Rmc {
    /// Whether the position may be used: status `A`, a mode (if sent) other than not-valid,
    /// estimated, manual or simulator, and a position present.
    pub fn has_fix(&self) -> bool {
        let mode_ok = !matches!(
            self.mode,
            Some(RmcMode::NotValid | RmcMode::Estimated | RmcMode::Manual | RmcMode::Simulator)
        );
        self.status_valid && mode_ok && self.position.is_some()
    }
}

/// A decoded sentence.
#[derive(Debug, Clone, PartialEq)]
pub enum NmeaMessage {
    /// Global positioning system fix data.
    Gga(Gga),
    /// Recommended minimum specific GNSS data.
    Rmc(Rmc),
}

/// Parse one sentence (a trailing CR/LF is allowed).
pub fn parse_sentence(text: &str) -> Result<NmeaMessage, NmeaError> {
    let body = checked_body(text)?;
    let mut parts = body.split(',');
    let address = parts.next().unwrap_or_default();
    let fields: Vec<&str> = parts.collect();
    let bytes = address.as_bytes();
    if bytes.first() == Some(&b'P') {
        // Proprietary sentence ($PUBX, $PGRME, ...).
        return Err(NmeaError::Unsupported { address: address.to_string() });
    }
    if bytes.len() != 5 || !bytes.iter().all(u8::is_ascii_uppercase) {
        return Err(NmeaError::BadAddress { address: address.to_string() });
    }
    let talker = Talker::from_id([bytes[0], bytes[1]]);
    match &bytes[2..] {
        b"GGA" => parse_gga(talker, &fields).map(NmeaMessage::Gga),
        b"RMC" => parse_rmc(talker, &fields).map(NmeaMessage::Rmc),
        _ => Err(NmeaError::Unsupported { address: address.to_string() }),
    }
}

/// Check framing and checksum; return the text between `$` and `*`.
fn checked_body(text: &str) -> Result<&str, NmeaError> {
    let text = text.trim_end_matches(['\r', '\n']);
    if text.trim().is_empty() {
        return Err(NmeaError::Empty);
    }
    if text.len() > MAX_SENTENCE_LEN {
        return Err(NmeaError::TooLong { len: text.len() });
    }
    if let Some(at) = text.bytes().position(|b| !(0x20..=0x7E).contains(&b)) {
        return Err(NmeaError::NotAscii { at });
    }
    let Some(rest) = text.strip_prefix('$') else {
        return Err(NmeaError::MissingStart { start: text.chars().take(12).collect() });
    };
    let Some((body, sum)) = rest.rsplit_once('*') else {
        return Err(NmeaError::MissingChecksum);
    };
    if body.contains(['$', '*']) {
        // Two sentences run together (a lost line ending): the start of the second is garbage.
        return Err(NmeaError::MissingStart { start: body.chars().take(12).collect() });
    }
    let stated = match sum.as_bytes() {
        [h, l] => match (hex_digit(*h), hex_digit(*l)) {
            (Some(h), Some(l)) => (h << 4) | l,
            _ => return Err(NmeaError::BadChecksumDigits { text: sum.to_string() }),
        },
        _ => return Err(NmeaError::BadChecksumDigits { text: sum.to_string() }),
    };
    let computed = body.bytes().fold(0u8, |acc, b| acc ^ b);
    if stated != computed {
        return Err(NmeaError::ChecksumMismatch { stated, computed });
    }
    Ok(body)
}

fn hex_digit(b: u8) -> Option<u8> {
    (b as char).to_digit(16).map(|d| d as u8)
}

/// Field access for one sentence, producing [`NmeaError::Field`]s that name the field.
struct Fields<'a> {
    sentence: &'static str,
    fields: &'a [&'a str],
}

impl<'a> Fields<'a> {
    fn new(sentence: &'static str, fields: &'a [&'a str], needed: usize) -> Result<Self, NmeaError> {
        if fields.len() < needed {
            return Err(NmeaError::TooFewFields { sentence, found: fields.len(), needed });
        }
        Ok(Self { sentence, fields })
    }

    /// Field `index` (1-based), empty if absent.
    fn get(&self, index: usize) -> &'a str {
        self.fields.get(index - 1).copied().unwrap_or("")
    }

    fn err(&self, index: usize, field: &'static str, reason: &'static str) -> NmeaError {
        NmeaError::Field { sentence: self.sentence, field, index, value: self.get(index).to_string(), reason }
    }

    fn number(&self, index: usize, field: &'static str) -> Result<Option<f64>, NmeaError> {
        let s = self.get(index);
        if s.is_empty() {
            return Ok(None);
        }
        if !s.bytes().all(|b| b.is_ascii_digit() || b == b'.' || b == b'-') {
            return Err(self.err(index, field, "not a decimal number"));
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(self.err(index, field, "not a decimal number")),
        }
    }

    fn non_negative(&self, index: usize, field: &'static str) -> Result<Option<f64>, NmeaError> {
        match self.number(index, field)? {
            Some(v) if v < 0.0 => Err(self.err(index, field, "must not be negative")),
            v => Ok(v),
        }
    }

    fn time(&self, index: usize) -> Result<Option<UtcTime>, NmeaError> {
        const BAD: &str = "not a UTC time hhmmss[.ss]";
        let s = self.get(index);
        if s.is_empty() {
            return Ok(None);
        }
        let b = s.as_bytes();
        if b.len() < 6 || !b[..6].iter().all(u8::is_ascii_digit) {
            return Err(self.err(index, "time", BAD));
        }
        let two = |i: usize| (b[i] - b'0') * 10 + (b[i + 1] - b'0');
        let (hour, minute) = (two(0), two(2));
        let second: f64 = s[4..].parse().map_err(|_| self.err(index, "time", BAD))?;
        if hour > 23 || minute > 59 || !(0.0..61.0).contains(&second) {
            return Err(self.err(index, "time", "hour, minute or second out of range"));
        }
        Ok(Some(UtcTime { hour, minute, second }))
    }

    fn date(&self, index: usize) -> Result<Option<UtcDate>, NmeaError> {
        let s = self.get(index);
        if s.is_empty() {
            return Ok(None);
        }
        let b = s.as_bytes();
        if b.len() != 6 || !b.iter().all(u8::is_ascii_digit) {
            return Err(self.err(index, "date", "not a date ddmmyy"));
        }
        let two = |i: usize| (b[i] - b'0') * 10 + (b[i + 1] - b'0');
        let (day, month, yy) = (two(0), two(2), u16::from(two(4)));
        if !(1..=31).contains(&day) || !(1..=12).contains(&month) {
            return Err(self.err(index, "date", "day or month out of range"));
        }
        let year = if yy >= 80 { 1900 + yy } else { 2000 + yy };
        Ok(Some(UtcDate { year, month, day }))
    }

    /// `(d)ddmm.mmmm` at `index` with hemisphere letter at `index + 1`.
    fn angle(
        &self,
        index: usize,
        field: &'static str,
        positive: char,
        negative: char,
        max_deg: f64,
    ) -> Result<Option<f64>, NmeaError> {
        let (value, hemi) = (self.get(index), self.get(index + 1));
        if value.is_empty() && hemi.is_empty() {
            return Ok(None);
        }
        if value.is_empty() {
            return Err(self.err(index, field, "empty but its hemisphere is given"));
        }
        let deg_digits = if max_deg > 90.0 { 3 } else { 2 };
        let int_len = value.find('.').unwrap_or(value.len());
        if int_len != deg_digits + 2
            || !value.bytes().enumerate().all(|(i, b)| b.is_ascii_digit() || (i == int_len && b == b'.'))
        {
            return Err(self.err(
                index,
                field,
                if deg_digits == 2 { "not ddmm.mmmm" } else { "not dddmm.mmmm" },
            ));
        }
        let degrees: f64 = value[..deg_digits].parse().map_err(|_| self.err(index, field, "bad degrees"))?;
        let minutes: f64 = value[deg_digits..].parse().map_err(|_| self.err(index, field, "bad minutes"))?;
        if minutes >= 60.0 {
            return Err(self.err(index, field, "minutes must be below 60"));
        }
        let deg = degrees + minutes / 60.0;
        if deg > max_deg {
            return Err(self.err(index, field, "out of range"));
        }
        let sign = match hemi {
            h if h.len() == 1 && h.starts_with(positive) => 1.0,
            h if h.len() == 1 && h.starts_with(negative) => -1.0,
            _ => {
                let name = if deg_digits == 2 { "latitude hemisphere" } else { "longitude hemisphere" };
                return Err(self.err(index + 1, name, "must be the hemisphere letter"));
            }
        };
        Ok(Some(sign * deg))
    }

    /// Latitude at `index`..`index+1`, longitude at `index+2`..`index+3`.
    fn position(&self, index: usize) -> Result<Option<LatLon>, NmeaError> {
        let lat = self.angle(index, "latitude", 'N', 'S', 90.0)?;
        let lon = self.angle(index + 2, "longitude", 'E', 'W', 180.0)?;
        match (lat, lon) {
            (Some(lat_deg), Some(lon_deg)) => Ok(Some(LatLon { lat_deg, lon_deg })),
            (None, None) => Ok(None),
            (None, Some(_)) => Err(self.err(index, "latitude", "missing while longitude is given")),
            (Some(_), None) => Err(self.err(index + 2, "longitude", "missing while latitude is given")),
        }
    }

    /// A unit field that must be `M` (metres) when its value is present.
    fn metres_unit(&self, value_index: usize, field: &'static str) -> Result<(), NmeaError> {
        let unit = self.get(value_index + 1);
        if !self.get(value_index).is_empty() && unit != "M" {
            return Err(self.err(value_index + 1, field, "unit must be M (metres)"));
        }
        Ok(())
    }
}

/// `GGA,time,lat,N,lon,E,quality,sats,hdop,alt,M,sep,M,age,station`: 14 fields.
fn parse_gga(talker: Talker, fields: &[&str]) -> Result<Gga, NmeaError> {
    let f = Fields::new("GGA", fields, 14)?;
    let time = f.time(1)?;
    let position = f.position(2)?;
    let quality = match f.get(6).as_bytes() {
        [d] if d.is_ascii_digit() => GgaQuality::from_digit(d - b'0'),
        _ => None,
    }
    .ok_or_else(|| f.err(6, "fix quality", "must be one digit 0-8"))?;
    let satellites = match f.non_negative(7, "satellites")? {
        Some(n) if n.fract() != 0.0 || n > 99.0 => {
            return Err(f.err(7, "satellites", "must be a whole number 0-99"));
        }
        n => n.map(|n| n as u8),
    };
    let hdop = f.non_negative(8, "hdop")?.map(|h| h as f32);
    let altitude_msl_m = f.number(9, "altitude")?;
    f.metres_unit(9, "altitude unit")?;
    let geoid_separation_m = f.number(11, "geoid separation")?;
    f.metres_unit(11, "geoid separation unit")?;
    if quality != GgaQuality::Invalid && position.is_none() {
        return Err(f.err(2, "latitude", "empty although the fix quality says there is a fix"));
    }
    Ok(Gga { talker, time, position, quality, satellites, hdop, altitude_msl_m, geoid_separation_m })
}

/// `RMC,time,status,lat,N,lon,E,speed,course,date,magvar,E[,mode[,navstatus]]`: 11 fields at least.
fn parse_rmc(talker: Talker, fields: &[&str]) -> Result<Rmc, NmeaError> {
    let f = Fields::new("RMC", fields, 11)?;
    let time = f.time(1)?;
    let status_valid = match f.get(2) {
        "A" => true,
        "V" => false,
        _ => return Err(f.err(2, "status", "must be A (valid) or V (void)")),
    };
    let position = f.position(3)?;
    let speed_knots = f.non_negative(7, "speed")?;
    let course_deg = f.non_negative(8, "course")?;
    if course_deg.is_some_and(|c| c > 360.0) {
        return Err(f.err(8, "course", "must be within 0-360 degrees"));
    }
    let date = f.date(9)?;
    let magnetic_variation_deg = match (f.non_negative(10, "magnetic variation")?, f.get(11)) {
        (None, _) => None,
        (Some(v), "E") => Some(v),
        (Some(v), "W") => Some(-v),
        (Some(_), _) => return Err(f.err(11, "magnetic variation direction", "must be E or W")),
    };
    let mode = match f.get(12) {
        "" => None,
        "A" => Some(RmcMode::Autonomous),
        "D" => Some(RmcMode::Differential),
        "E" => Some(RmcMode::Estimated),
        "F" => Some(RmcMode::RtkFloat),
        "R" => Some(RmcMode::RtkFixed),
        "M" => Some(RmcMode::Manual),
        "S" => Some(RmcMode::Simulator),
        "N" => Some(RmcMode::NotValid),
        _ => return Err(f.err(12, "mode", "must be one of A D E F R M S N")),
    };
    if status_valid && position.is_none() {
        return Err(f.err(3, "latitude", "empty although the status is A (valid)"));
    }
    Ok(Rmc {
        talker,
        time,
        status_valid,
        position,
        speed_knots,
        course_deg,
        date,
        magnetic_variation_deg,
        mode,
    })
}

/// Append the `*hh` checksum to a sentence body (without `$`), producing `$body*hh`. Used by
/// simulators and tests to produce valid sentences.
pub fn with_checksum(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |acc, b| acc ^ b);
    format!("${body}*{sum:02X}")
}

impl fmt::Display for Talker {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let id: [u8; 2] = match self {
            Talker::Gps => *b"GP",
            Talker::Glonass => *b"GL",
            Talker::Galileo => *b"GA",
            Talker::BeiDou => *b"GB",
            Talker::Qzss => *b"GQ",
            Talker::Navic => *b"GI",
            Talker::Combined => *b"GN",
            Talker::Other(id) => *id,
        };
        write!(f, "{}{}", id[0] as char, id[1] as char)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The classic examples from the NMEA FAQ / gpsd's "NMEA 0183 revealed" page.
    const GGA: &str = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";
    const RMC: &str = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A";

    fn gga(text: &str) -> Gga {
        match parse_sentence(text) {
            Ok(NmeaMessage::Gga(g)) => g,
            other => panic!("{text}: {other:?}"),
        }
    }

    fn rmc(text: &str) -> Rmc {
        match parse_sentence(text) {
            Ok(NmeaMessage::Rmc(r)) => r,
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn parses_the_classic_gga() {
        let g = gga(GGA);
        assert_eq!(g.talker, Talker::Gps);
        assert_eq!(g.time, Some(UtcTime { hour: 12, minute: 35, second: 19.0 }));
        let p = g.position.unwrap();
        assert!((p.lat_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
        assert!((p.lon_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-12);
        assert_eq!(g.quality, GgaQuality::Gps);
        assert_eq!(g.satellites, Some(8));
        assert_eq!(g.hdop, Some(0.9));
        assert_eq!(g.altitude_msl_m, Some(545.4));
        assert_eq!(g.geoid_separation_m, Some(46.9));
        assert!((g.ellipsoid_height_m().unwrap() - 592.3).abs() < 1e-9);
        assert!(g.has_fix());
        // With a line ending, as read from a serial port.
        assert_eq!(gga(&format!("{GGA}\r\n")), g);
    }

    #[test]
    fn parses_the_classic_rmc() {
        let r = rmc(RMC);
        assert!(r.status_valid && r.has_fix());
        let p = r.position.unwrap();
        assert!((p.lat_deg - 48.1173).abs() < 1e-12);
        assert!((p.lon_deg - 11.516_666_666_666_667).abs() < 1e-12);
        assert_eq!(r.speed_knots, Some(22.4));
        assert_eq!(r.course_deg, Some(84.4));
        assert_eq!(r.date, Some(UtcDate { year: 1994, month: 3, day: 23 }));
        assert_eq!(r.magnetic_variation_deg, Some(-3.1));
        assert_eq!(r.mode, None);
    }

    #[test]
    fn talkers_and_hemispheres() {
        let s = with_checksum("GNGGA,001043.00,0130.5000,S,03649.2000,E,2,12,0.8,1650.0,M,-13.2,M,,");
        let g = gga(&s);
        assert_eq!(g.talker, Talker::Combined);
        assert_eq!(g.quality.fix_quality(), FixQuality::Differential);
        let p = g.position.unwrap();
        assert!((p.lat_deg + 1.508_333_333_333_333).abs() < 1e-12, "{p:?}");
        assert!((p.lon_deg - 36.82).abs() < 1e-12, "{p:?}");
        assert!((g.ellipsoid_height_m().unwrap() - 1636.8).abs() < 1e-9);
        for (id, talker) in [("GL", Talker::Glonass), ("GA", Talker::Galileo), ("BD", Talker::BeiDou)] {
            let s =
                with_checksum(&format!("{id}GGA,123519,4807.038,N,01131.000,W,1,08,0.9,545.4,M,46.9,M,,"));
            let g = gga(&s);
            assert_eq!(g.talker, talker);
            assert!(g.position.unwrap().lon_deg < 0.0);
        }
        // A modern RMC with a mode indicator and nav status (NMEA 4.1).
        let r = rmc(&with_checksum("GNRMC,083559.00,A,4717.11437,N,00833.91522,E,0.004,77.52,091202,,,R,V"));
        assert_eq!(r.mode, Some(RmcMode::RtkFixed));
        assert!(r.has_fix());
    }

    #[test]
    fn no_fix_sentences_have_no_usable_position() {
        // A receiver without a fix: every position field empty.
        let g = gga(&with_checksum("GPGGA,123519,,,,,0,00,99.99,,,,,,"));
        assert_eq!(g.quality, GgaQuality::Invalid);
        assert!(g.position.is_none() && !g.has_fix());
        // Some receivers repeat the last position with quality 0: still not a fix.
        let g = gga(&with_checksum("GPGGA,123519,4807.038,N,01131.000,E,0,00,,545.4,M,46.9,M,,"));
        assert!(g.position.is_some() && !g.has_fix());
        // Dead reckoning is not acted on.
        let g = gga(&with_checksum("GPGGA,123519,4807.038,N,01131.000,E,6,00,,545.4,M,46.9,M,,"));
        assert!(!g.has_fix());
        let r = rmc(&with_checksum("GPRMC,123519,V,,,,,,,230394,,,N"));
        assert!(!r.status_valid && !r.has_fix());
        let r = rmc(&with_checksum("GPRMC,123519,A,4807.038,N,01131.000,E,0.0,0.0,230394,,,N"));
        assert!(!r.has_fix(), "mode N overrides status A");
    }

    #[test]
    fn checksum_is_required_and_verified() {
        let bad = GGA.replace("*47", "*48");
        assert_eq!(parse_sentence(&bad), Err(NmeaError::ChecksumMismatch { stated: 0x48, computed: 0x47 }));
        // One flipped digit in the body.
        let flipped = GGA.replace("545.4", "545.5");
        assert!(matches!(parse_sentence(&flipped), Err(NmeaError::ChecksumMismatch { .. })));
        let missing = GGA.trim_end_matches("*47");
        assert_eq!(parse_sentence(missing), Err(NmeaError::MissingChecksum));
        assert!(matches!(
            parse_sentence(&GGA.replace("*47", "*4")),
            Err(NmeaError::BadChecksumDigits { .. })
        ));
        assert!(matches!(
            parse_sentence(&GGA.replace("*47", "*4G")),
            Err(NmeaError::BadChecksumDigits { .. })
        ));
        // Lower-case hex is accepted.
        assert!(parse_sentence(&RMC.replace("*6A", "*6a")).is_ok());
        let msg = parse_sentence(&bad).unwrap_err().to_string();
        assert!(msg.contains("checksum mismatch") && msg.contains("48") && msg.contains("47"), "{msg}");
    }

    #[test]
    fn truncated_and_garbage_input_is_rejected_with_the_reason() {
        // Cut mid-sentence (the checksum went with it).
        assert_eq!(parse_sentence(&GGA[..30]), Err(NmeaError::MissingChecksum));
        // Fields missing but checksum recomputed: too few fields.
        let short = with_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,08");
        assert_eq!(
            parse_sentence(&short),
            Err(NmeaError::TooFewFields { sentence: "GGA", found: 7, needed: 14 })
        );
        assert_eq!(parse_sentence(""), Err(NmeaError::Empty));
        assert!(matches!(parse_sentence("hello world"), Err(NmeaError::MissingStart { .. })));
        assert!(matches!(parse_sentence("$GPGGA,\u{e9}*00"), Err(NmeaError::NotAscii { .. })));
        assert!(matches!(parse_sentence(&"$".repeat(300)), Err(NmeaError::TooLong { len: 300 })));
        // Two sentences glued together by a lost line ending.
        assert!(matches!(
            parse_sentence(&format!("{}{}", &GGA[..20], RMC)),
            Err(NmeaError::MissingStart { .. })
        ));
        assert!(matches!(parse_sentence(&with_checksum("GP1GA,1")), Err(NmeaError::BadAddress { .. })));
        assert!(matches!(
            parse_sentence(&with_checksum("GPGSV,3,1,11,03,03,111,00")),
            Err(NmeaError::Unsupported { .. })
        ));
        assert!(matches!(
            parse_sentence(&with_checksum("PUBX,00,081350.00")),
            Err(NmeaError::Unsupported { .. })
        ));
    }

    #[test]
    fn field_errors_name_the_field() {
        let cases = [
            ("GPGGA,123519,48x7.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,", "latitude"),
            ("GPGGA,123519,4867.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,", "latitude"),
            ("GPGGA,123519,9107.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,", "latitude"),
            ("GPGGA,123519,4807.038,X,01131.000,E,1,08,0.9,545.4,M,46.9,M,,", "latitude hemisphere"),
            ("GPGGA,123519,4807.038,N,1131.000,E,1,08,0.9,545.4,M,46.9,M,,", "longitude"),
            ("GPGGA,123519,4807.038,N,,,1,08,0.9,545.4,M,46.9,M,,", "longitude"),
            ("GPGGA,123519,4807.038,N,01131.000,E,9,08,0.9,545.4,M,46.9,M,,", "fix quality"),
            ("GPGGA,123519,4807.038,N,01131.000,E,1,8.5,0.9,545.4,M,46.9,M,,", "satellites"),
            ("GPGGA,123519,4807.038,N,01131.000,E,1,08,-1,545.4,M,46.9,M,,", "hdop"),
            ("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,F,46.9,M,,", "altitude unit"),
            ("GPGGA,253519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,", "time"),
            ("GPGGA,123519,,,,,1,08,0.9,545.4,M,46.9,M,,", "latitude"),
            ("GPRMC,123519,X,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W", "status"),
            ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,320394,003.1,W", "date"),
            ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,400.0,230394,003.1,W", "course"),
            (
                "GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,Q",
                "magnetic variation direction",
            ),
            ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W,Z", "mode"),
        ];
        for (body, field) in cases {
            match parse_sentence(&with_checksum(body)) {
                Err(NmeaError::Field { field: f, .. }) => assert_eq!(f, field, "{body}"),
                other => panic!("{body}: expected a {field} field error, got {other:?}"),
            }
        }
        let msg = parse_sentence(&with_checksum(cases[0].0)).unwrap_err().to_string();
        assert!(msg.contains("GGA") && msg.contains("latitude") && msg.contains("48x7.038"), "{msg}");
    }
}

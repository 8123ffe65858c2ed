//! ehc's tag payload, version 1: what an elephant's collar tag sends in the RF data of an XBee
//! packet, authenticated with a truncated HMAC-SHA256.
//!
//! All multi-byte fields big-endian. 38 bytes, well inside the XBee's smallest maximum RF payload
//! (84 bytes for Zigbee with APS encryption off).
//!
//! | offset | size | field | encoding |
//! |---|---|---|---|
//! | 0 | 1 | version | `1` |
//! | 1 | 2 | tag id | u16 |
//! | 3 | 4 | sequence number | u32, +1 per packet, never reused (see [`crate::replay`]) |
//! | 7 | 4 | GPS time of the fix | u32 Unix seconds, UTC (valid to 2106); 0 = no time yet |
//! | 11 | 4 | latitude | i32, 1e-7 degree (1.1 cm), ±900 000 000 |
//! | 15 | 4 | longitude | i32, 1e-7 degree, ±1 800 000 000 |
//! | 19 | 4 | altitude | i32, centimetres above the WGS84 ellipsoid |
//! | 23 | 2 | HDOP | u16, hundredths (0.01–655.35) |
//! | 25 | 1 | satellites | u8, in use |
//! | 26 | 1 | fix type | u8: 0 no fix, 1 GPS, 2 differential/SBAS, 3 RTK |
//! | 27 | 2 | battery | u16, millivolts |
//! | 29 | 1 | wake state | u8: 0 asleep (periodic heartbeat, beacon not heard), 1 awake (hears the ground base's beacon) |
//! | 30 | 8 | MAC | first 8 bytes of HMAC-SHA256(tag key, bytes 0..30) |
//!
//! MAC length: 64 bits bounds a forger's chance per packet at 2⁻⁶⁴ (NIST SP 800-107r1 §5.3.3:
//! a λ-bit truncated HMAC tag gives λ bits against forgery); even at a 250 kbit/s radio's ~700
//! packets per second, one success is expected only after ~8·10⁸ years. That is twice the 32-bit
//! MIC Zigbee's own security uses, at 8 of the 38 bytes. Replays of genuine packets are stopped by
//! the sequence window, not the MAC.
use ehc_core::messages::FixQuality;
use hmac::{Hmac, Mac};
use sha2::Sha256;

type HmacSha256 = Hmac<Sha256>;

/// The payload version this crate writes and reads.
pub const VERSION: u8 = 1;
/// Bytes covered by the MAC.
pub const BODY_LEN: usize = 30;
/// Truncated HMAC length, bytes.
pub const MAC_LEN: usize = 8;
/// Total payload length, bytes.
pub const PAYLOAD_LEN: usize = BODY_LEN + MAC_LEN;
/// Shortest per-tag key accepted, bytes (128 bits).
pub const MIN_KEY_LEN: usize = 16;
/// Longest per-tag key accepted, bytes (SHA-256's block; longer keys are hashed by HMAC anyway).
pub const MAX_KEY_LEN: usize = 64;

/// A tag's state as it sent the packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WakeState {
    /// Low-power: periodic heartbeat, the ground base's beacon not heard.
    Asleep,
    /// Woken by (and hearing) the ground base's beacon: the elephant is near the farm.
    Awake,
}

/// A decoded payload (everything but the MAC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TagPayload {
    /// Tag (elephant) id.
    pub tag_id: u16,
    /// Packet sequence number.
    pub sequence: u32,
    /// Time of the fix, Unix seconds UTC; 0 if the receiver had no time.
    pub gps_time_unix_s: u32,
    /// Latitude, 1e-7 degree.
    pub lat_e7: i32,
    /// Longitude, 1e-7 degree.
    pub lon_e7: i32,
    /// Height above the WGS84 ellipsoid, centimetres.
    pub alt_cm: i32,
    /// HDOP × 100.
    pub hdop_centi: u16,
    /// Satellites in use.
    pub satellites: u8,
    /// Fix type.
    pub fix: FixQuality,
    /// Battery, millivolts.
    pub battery_mv: u16,
    /// Wake state.
    pub wake: WakeState,
}

/// Why bytes are not a valid payload.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// Empty RF data.
    #[error("tag payload is empty")]
    Empty,
    /// A version this decoder does not know.
    #[error("tag payload version {0} is not supported (only {VERSION})")]
    UnknownVersion(u8),
    /// Wrong length for the version.
    #[error("tag payload is {found} bytes, version {VERSION} is {PAYLOAD_LEN}")]
    WrongLength {
        /// Actual length.
        found: usize,
    },
    /// The MAC does not verify with the tag's key.
    #[error("tag {tag_id}: MAC does not verify (forged or corrupted)")]
    BadMac {
        /// Claimed tag id.
        tag_id: u16,
    },
    /// A field value the format does not define.
    #[error("tag {tag_id}: field {field} has undefined value {value}")]
    BadField {
        /// Tag id.
        tag_id: u16,
        /// Field name.
        field: &'static str,
        /// The value.
        value: i64,
    },
}

/// Why a key is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// Not an even number of hex digits.
    #[error("key is not hex: {0}")]
    NotHex(&'static str),
    /// Too short or long.
    #[error("key is {0} bytes; it must be {MIN_KEY_LEN} to {MAX_KEY_LEN} bytes (twice as many hex digits)")]
    Length(usize),
}

/// A tag's secret HMAC key.
#[derive(Clone, PartialEq, Eq)]
pub struct TagKey(Vec<u8>);

impl std::fmt::Debug for TagKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "TagKey(<{} bytes>)", self.0.len())
    }
}

impl TagKey {
    /// A key from raw bytes.
    pub fn new(bytes: &[u8]) -> Result<Self, KeyError> {
        if !(MIN_KEY_LEN..=MAX_KEY_LEN).contains(&bytes.len()) {
            return Err(KeyError::Length(bytes.len()));
        }
        Ok(Self(bytes.to_vec()))
    }

    /// A key from hex digits (either case).
    pub fn from_hex(hex: &str) -> Result<Self, KeyError> {
        let digits = hex.as_bytes();
        if !digits.len().is_multiple_of(2) {
            return Err(KeyError::NotHex("odd number of digits"));
        }
        let nibble = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
        let bytes = digits
            .chunks(2)
            .map(|p| Some((nibble(p[0])? << 4) | nibble(p[1])?))
            .collect::<Option<Vec<u8>>>()
            .ok_or(KeyError::NotHex("a character is not 0-9, a-f or A-F"))?;
        Self::new(&bytes)
    }

    fn mac(&self, body: &[u8]) -> HmacSha256 {
        // HMAC takes keys of any length; the error case cannot happen.
        let mut mac = HmacSha256::new_from_slice(&self.0)
            .unwrap_or_else(|_| unreachable!("HMAC accepts any key length"));
        mac.update(body);
        mac
    }
}

fn fix_code(fix: FixQuality) -> u8 {
    match fix {
        FixQuality::NoFix => 0,
        FixQuality::Gps => 1,
        FixQuality::Differential => 2,
        FixQuality::Rtk => 3,
    }
}

impl TagPayload {
    /// Latitude, degrees.
    pub fn lat_deg(&self) -> f64 {
        f64::from(self.lat_e7) * 1e-7
    }

    /// Longitude, degrees.
    pub fn lon_deg(&self) -> f64 {
        f64::from(self.lon_e7) * 1e-7
    }

    /// Height above the ellipsoid, metres.
    pub fn alt_m(&self) -> f64 {
        f64::from(self.alt_cm) * 0.01
    }

    /// HDOP.
    pub fn hdop(&self) -> f32 {
        f32::from(self.hdop_centi) * 0.01
    }

    /// The 30 MAC-covered bytes.
    fn body(&self) -> [u8; BODY_LEN] {
        let mut b = [0u8; BODY_LEN];
        b[0] = VERSION;
        b[1..3].copy_from_slice(&self.tag_id.to_be_bytes());
        b[3..7].copy_from_slice(&self.sequence.to_be_bytes());
        b[7..11].copy_from_slice(&self.gps_time_unix_s.to_be_bytes());
        b[11..15].copy_from_slice(&self.lat_e7.to_be_bytes());
        b[15..19].copy_from_slice(&self.lon_e7.to_be_bytes());
        b[19..23].copy_from_slice(&self.alt_cm.to_be_bytes());
        b[23..25].copy_from_slice(&self.hdop_centi.to_be_bytes());
        b[25] = self.satellites;
        b[26] = fix_code(self.fix);
        b[27..29].copy_from_slice(&self.battery_mv.to_be_bytes());
        b[29] = match self.wake {
            WakeState::Asleep => 0,
            WakeState::Awake => 1,
        };
        b
    }

    /// The signed wire bytes, as a tag sends them (used by the simulator and tests).
    pub fn seal(&self, key: &TagKey) -> [u8; PAYLOAD_LEN] {
        let body = self.body();
        let tag = key.mac(&body).finalize().into_bytes();
        let mut out = [0u8; PAYLOAD_LEN];
        out[..BODY_LEN].copy_from_slice(&body);
        out[BODY_LEN..].copy_from_slice(&tag[..MAC_LEN]);
        out
    }
}

/// `body` followed by its MAC, whatever the body holds: lets the fuzzers reach the field checks
/// behind the MAC.
#[cfg(any(test, feature = "fuzzing"))]
pub(crate) fn sign_body(body: &[u8], key: &TagKey) -> Vec<u8> {
    let tag = key.mac(body).finalize().into_bytes();
    let mut out = body.to_vec();
    out.extend_from_slice(&tag[..MAC_LEN]);
    out
}

/// The tag id a payload claims, after checking version and length; use it to look up the key,
/// then [`open`].
pub fn claimed_tag_id(bytes: &[u8]) -> Result<u16, PayloadError> {
    let Some(&version) = bytes.first() else { return Err(PayloadError::Empty) };
    if version != VERSION {
        return Err(PayloadError::UnknownVersion(version));
    }
    if bytes.len() != PAYLOAD_LEN {
        return Err(PayloadError::WrongLength { found: bytes.len() });
    }
    Ok(u16::from_be_bytes([bytes[1], bytes[2]]))
}

/// Verify the MAC of `bytes` with `key` (constant time) and decode the fields.
pub fn open(bytes: &[u8], key: &TagKey) -> Result<TagPayload, PayloadError> {
    let tag_id = claimed_tag_id(bytes)?;
    let (body, tag) = bytes.split_at(BODY_LEN);
    key.mac(body).verify_truncated_left(tag).map_err(|_| PayloadError::BadMac { tag_id })?;
    let be_u32 = |i: usize| u32::from_be_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
    let be_i32 = |i: usize| i32::from_be_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
    let be_u16 = |i: usize| u16::from_be_bytes([body[i], body[i + 1]]);
    let bad = |field, value: i64| PayloadError::BadField { tag_id, field, value };
    let lat_e7 = be_i32(11);
    if lat_e7.unsigned_abs() > 900_000_000 {
        return Err(bad("latitude", i64::from(lat_e7)));
    }
    let lon_e7 = be_i32(15);
    if lon_e7.unsigned_abs() > 1_800_000_000 {
        return Err(bad("longitude", i64::from(lon_e7)));
    }
    let fix = match body[26] {
        0 => FixQuality::NoFix,
        1 => FixQuality::Gps,
        2 => FixQuality::Differential,
        3 => FixQuality::Rtk,
        v => return Err(bad("fix type", i64::from(v))),
    };
    let wake = match body[29] {
        0 => WakeState::Asleep,
        1 => WakeState::Awake,
        v => return Err(bad("wake state", i64::from(v))),
    };
    Ok(TagPayload {
        tag_id,
        sequence: be_u32(3),
        gps_time_unix_s: be_u32(7),
        lat_e7,
        lon_e7,
        alt_cm: be_i32(19),
        hdop_centi: be_u16(23),
        satellites: body[25],
        fix,
        battery_mv: be_u16(27),
        wake,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn key(n: u8) -> TagKey {
        TagKey::new(&[n; 32]).unwrap()
    }

    pub(crate) fn sample(tag_id: u16, sequence: u32) -> TagPayload {
        TagPayload {
            tag_id,
            sequence,
            gps_time_unix_s: 1_767_225_600, // 2026-01-01T00:00:00Z
            lat_e7: 79_500_000,
            lon_e7: 807_500_000,
            alt_cm: 18_012,
            hdop_centi: 95,
            satellites: 9,
            fix: FixQuality::Gps,
            battery_mv: 3712,
            wake: WakeState::Awake,
        }
    }

    #[test]
    fn byte_layout_matches_the_table() {
        let p = TagPayload {
            tag_id: 0x0102,
            sequence: 0x0304_0506,
            gps_time_unix_s: 0x0708_090A,
            lat_e7: -1, // 0xFFFFFFFF
            lon_e7: 0x0B0C_0D0E,
            alt_cm: -2, // 0xFFFFFFFE
            hdop_centi: 0x0F10,
            satellites: 0x11,
            fix: FixQuality::Rtk,
            battery_mv: 0x1213,
            wake: WakeState::Awake,
        };
        let wire = p.seal(&key(7));
        #[rustfmt::skip]
        let want_body = [
            0x01, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0A,
            0xFF, 0xFF, 0xFF, 0xFF, 0x0B, 0x0C, 0x0D, 0x0E, 0xFF, 0xFF, 0xFF, 0xFE,
            0x0F, 0x10, 0x11, 0x03, 0x12, 0x13, 0x01,
        ];
        assert_eq!(wire[..BODY_LEN], want_body);
        // The MAC is the first 8 bytes of HMAC-SHA256 over the body (checked against the
        // RFC 4231 test case 2 below for the primitive itself).
        let full = key(7).mac(&want_body).finalize().into_bytes();
        assert_eq!(wire[BODY_LEN..], full[..MAC_LEN]);
        assert_eq!(open(&wire, &key(7)), Ok(p));
    }

    #[test]
    fn hmac_primitive_matches_rfc_4231() {
        // RFC 4231 test case 2: key "Jefe", data "what do ya want for nothing?".
        let mut mac = HmacSha256::new_from_slice(b"Jefe").unwrap();
        mac.update(b"what do ya want for nothing?");
        let out = mac.finalize().into_bytes();
        assert_eq!(out[..8], [0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60, 0x75, 0x4e]);
    }

    #[test]
    fn round_trip_and_scaling() {
        let p = sample(12, 99);
        let got = open(&p.seal(&key(1)), &key(1)).unwrap();
        assert_eq!(got, p);
        assert!((got.lat_deg() - 7.95).abs() < 1e-12);
        assert!((got.lon_deg() - 80.75).abs() < 1e-12);
        assert!((got.alt_m() - 180.12).abs() < 1e-9);
        assert!((got.hdop() - 0.95).abs() < 1e-6);
    }

    #[test]
    fn forged_corrupted_or_wrong_key_is_rejected() {
        let wire = sample(5, 1).seal(&key(1));
        assert_eq!(open(&wire, &key(2)), Err(PayloadError::BadMac { tag_id: 5 }));
        for i in 0..PAYLOAD_LEN {
            for bit in 0..8 {
                let mut w = wire;
                w[i] ^= 1 << bit;
                let r = open(&w, &key(1));
                assert!(r.is_err(), "flip of byte {i} bit {bit} accepted");
            }
        }
    }

    #[test]
    fn structural_errors() {
        let wire = sample(5, 1).seal(&key(1));
        assert_eq!(claimed_tag_id(&[]), Err(PayloadError::Empty));
        let mut v2 = wire;
        v2[0] = 2;
        assert_eq!(claimed_tag_id(&v2), Err(PayloadError::UnknownVersion(2)));
        assert_eq!(claimed_tag_id(&wire[..37]), Err(PayloadError::WrongLength { found: 37 }));
        let mut long = wire.to_vec();
        long.push(0);
        assert_eq!(open(&long, &key(1)), Err(PayloadError::WrongLength { found: 39 }));
        // Undefined values, correctly signed (a tag firmware bug, not a forgery).
        let mut p = sample(5, 1);
        p.lat_e7 = 900_000_001;
        assert!(matches!(
            open(&p.seal(&key(1)), &key(1)),
            Err(PayloadError::BadField { field: "latitude", .. })
        ));
        let mut body = sample(5, 1).body();
        body[26] = 9;
        let tag = key(1).mac(&body).finalize().into_bytes();
        let mut w = body.to_vec();
        w.extend_from_slice(&tag[..MAC_LEN]);
        assert_eq!(open(&w, &key(1)), Err(PayloadError::BadField { tag_id: 5, field: "fix type", value: 9 }));
    }

    #[test]
    fn keys_from_hex() {
        let k = TagKey::from_hex("000102030405060708090a0b0c0d0e0F").unwrap();
        assert_eq!(k.0, (0u8..16).collect::<Vec<_>>());
        assert_eq!(TagKey::from_hex("abc"), Err(KeyError::NotHex("odd number of digits")));
        assert!(matches!(TagKey::from_hex(&"zz".repeat(16)), Err(KeyError::NotHex(_))));
        assert_eq!(TagKey::from_hex("00ff"), Err(KeyError::Length(2)));
        assert_eq!(TagKey::from_hex(&"ab".repeat(65)), Err(KeyError::Length(65)));
        assert!(TagKey::from_hex(&"éé".repeat(8)).is_err());
        assert_eq!(format!("{k:?}"), "TagKey(<16 bytes>)", "Debug must not print the key");
    }
}

//! The Bevy side: `NmeaSentence` in, `GpsFix` out, counters in [`GpsStats`].
use bevy::prelude::*;
use ehc_core::messages::{FixQuality, GpsFix, GpsSource, NmeaSentence, StampS};
use ehc_core::world::{GeoOrigin, WorldConfig};
use ehc_core::{EhcPhase, Validate, Validator};
use serde::Deserialize;

use crate::geodesy::{EnuFrame, Geodetic};
use crate::nmea::{Gga, NmeaError, NmeaMessage, parse_sentence};

/// `[gps]`: which fixes are good enough to publish.
#[derive(Resource, Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// Fewest satellites in use for a fix to be published; a 3-D fix needs 4.
    pub min_satellites: u8,
    /// Largest horizontal dilution of precision for a fix to be published. 10 is the top of the
    /// usual "moderate" DOP rating (1 ideal, 1–2 excellent, 2–5 good, 5–10 moderate, > 20 poor).
    pub max_hdop: f32,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self { min_satellites: 4, max_hdop: 10.0 }
    }
}

impl Validate for GpsConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("min_satellites", f64::from(self.min_satellites), 0.0, 64.0);
        v.above("max_hdop", f64::from(self.max_hdop), 0.0);
    }
}

/// Sentences rejected before decoding, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct NmeaRejections {
    /// Empty, non-ASCII, over-long, no `$`, or a malformed address: not a sentence at all.
    pub framing: u64,
    /// No `*hh` checksum.
    pub missing_checksum: u64,
    /// Checksum digits malformed or not matching the contents.
    pub bad_checksum: u64,
    /// A GGA/RMC with too few fields or a field that does not parse.
    pub bad_field: u64,
}

impl NmeaRejections {
    /// Count `err` (unsupported sentence types are not rejections: see [`GpsStats::unsupported`]).
    fn record(&mut self, err: &NmeaError) {
        match err {
            NmeaError::Empty
            | NmeaError::NotAscii { .. }
            | NmeaError::TooLong { .. }
            | NmeaError::MissingStart { .. }
            | NmeaError::BadAddress { .. } => self.framing += 1,
            NmeaError::MissingChecksum => self.missing_checksum += 1,
            NmeaError::BadChecksumDigits { .. } | NmeaError::ChecksumMismatch { .. } => {
                self.bad_checksum += 1
            }
            NmeaError::TooFewFields { .. } | NmeaError::Field { .. } => self.bad_field += 1,
            NmeaError::Unsupported { .. } => {}
        }
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.framing + self.missing_checksum + self.bad_checksum + self.bad_field
    }
}

/// What the GPS decoder did with every sentence since the app started.
#[derive(Resource, Debug, Default, Clone, PartialEq, Eq)]
pub struct GpsStats {
    /// Sentences read.
    pub sentences: u64,
    /// `GpsFix` messages written.
    pub fixes_published: u64,
    /// Valid GGA/RMC sentences saying there is no fix (quality 0/6/7/8, status V, mode N).
    pub no_fix: u64,
    /// Valid RMC sentences with a fix; counted, not published (see the crate docs).
    pub rmc_with_fix: u64,
    /// Well-formed sentences of types not decoded (GSV, VTG, proprietary...).
    pub unsupported: u64,
    /// Malformed sentences, by reason.
    pub rejected: NmeaRejections,
    /// GGA fixes dropped for too few satellites (or none reported).
    pub below_min_satellites: u64,
    /// GGA fixes dropped for HDOP above the limit (or none reported).
    pub above_max_hdop: u64,
    /// GGA fixes dropped for lacking an altitude (2-D fixes).
    pub missing_altitude: u64,
}

/// Why a decoded GGA produced no [`GpsFix`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FixRejection {
    /// The receiver has no satellite fix.
    #[error("no fix")]
    NoFix,
    /// Fewer satellites than `gps.min_satellites`.
    #[error("{found} satellites, fewer than the {min} required")]
    TooFewSatellites {
        /// Satellites reported (0 if the field was empty).
        found: u8,
        /// The limit.
        min: u8,
    },
    /// HDOP above `gps.max_hdop` or not reported.
    #[error("HDOP {found:?} is above the {max} allowed or missing")]
    HdopTooHigh {
        /// HDOP reported.
        found: Option<f32>,
        /// The limit.
        max: f32,
    },
    /// No altitude field.
    #[error("no altitude (2-D fix)")]
    NoAltitude,
}

/// The fix a GGA describes, if it passes `config`'s limits. `enu` anchors `enu_m`; without it
/// `enu_m` is zero.
pub fn fix_from_gga(
    gga: &Gga,
    config: &GpsConfig,
    enu: Option<&EnuFrame>,
    source: GpsSource,
    stamp_s: StampS,
) -> Result<GpsFix, FixRejection> {
    let quality = gga.quality.fix_quality();
    let (Some(position), false) = (gga.position, quality == FixQuality::NoFix) else {
        return Err(FixRejection::NoFix);
    };
    let satellites = gga.satellites.unwrap_or(0);
    if satellites < config.min_satellites {
        return Err(FixRejection::TooFewSatellites { found: satellites, min: config.min_satellites });
    }
    let hdop = match gga.hdop {
        Some(h) if h <= config.max_hdop => h,
        found => return Err(FixRejection::HdopTooHigh { found, max: config.max_hdop }),
    };
    let alt_m = gga.ellipsoid_height_m().ok_or(FixRejection::NoAltitude)?;
    let geodetic = Geodetic::new(position.lat_deg, position.lon_deg, alt_m);
    let enu_m = enu.map_or(Vec3::ZERO, |frame| {
        let e = frame.geodetic_to_enu(geodetic);
        Vec3::new(e.x as f32, e.y as f32, e.z as f32)
    });
    Ok(GpsFix {
        source,
        stamp_s,
        lat_deg: position.lat_deg,
        lon_deg: position.lon_deg,
        alt_m,
        enu_m,
        hdop,
        satellites,
        quality,
    })
}

/// The system set of the GPS decoder (in [`EhcPhase::Perceive`]); order against it with
/// `.after(GpsSystems)`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GpsSystems;

/// Decodes `NmeaSentence` into `GpsFix`. See the crate docs.
#[derive(Debug, Clone, Default)]
pub struct GpsPlugin {
    /// Fix acceptance limits.
    pub config: GpsConfig,
}

impl GpsPlugin {
    /// The plugin with `config`.
    pub fn new(config: GpsConfig) -> Self {
        Self { config }
    }
}

impl Plugin for GpsPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<NmeaSentence>()
            .add_message::<GpsFix>()
            .insert_resource(self.config.clone())
            .init_resource::<GpsStats>()
            .add_systems(FixedUpdate, decode_nmea.in_set(EhcPhase::Perceive).in_set(GpsSystems));
    }
}

fn decode_nmea(
    mut sentences: MessageReader<NmeaSentence>,
    mut fixes: MessageWriter<GpsFix>,
    mut stats: ResMut<GpsStats>,
    config: Res<GpsConfig>,
    world: Option<Res<WorldConfig>>,
    mut frame: Local<Option<(GeoOrigin, EnuFrame)>>,
) {
    let enu = world.map(|w| *EnuFrame::cached(&mut frame, &w.base));
    for sentence in sentences.read() {
        stats.sentences += 1;
        match parse_sentence(&sentence.text) {
            Err(err @ NmeaError::Unsupported { .. }) => {
                stats.unsupported += 1;
                log::trace!(target: "ehc_gps", "ignored from {:?}: {err}", sentence.source);
            }
            Err(err) => {
                stats.rejected.record(&err);
                log::warn!(target: "ehc_gps", "rejected NMEA sentence from {:?}: {err}", sentence.source);
            }
            Ok(NmeaMessage::Rmc(rmc)) => {
                if rmc.has_fix() {
                    stats.rmc_with_fix += 1;
                } else {
                    stats.no_fix += 1;
                }
            }
            Ok(NmeaMessage::Gga(gga)) => {
                match fix_from_gga(&gga, &config, enu.as_ref(), sentence.source, sentence.stamp_s) {
                    Ok(fix) => {
                        stats.fixes_published += 1;
                        fixes.write(fix);
                    }
                    Err(reason) => {
                        match reason {
                            FixRejection::NoFix => stats.no_fix += 1,
                            FixRejection::TooFewSatellites { .. } => stats.below_min_satellites += 1,
                            FixRejection::HdopTooHigh { .. } => stats.above_max_hdop += 1,
                            FixRejection::NoAltitude => stats.missing_altitude += 1,
                        }
                        log::debug!(target: "ehc_gps", "GGA from {:?} not published: {reason}", sentence.source);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::with_checksum;
    use ehc_core::EhcCorePlugin;
    use ehc_core::world::{GeoOrigin, ProtectedArea};

    const GGA: &str = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";
    const RMC: &str = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A";

    #[derive(Resource, Default)]
    struct Collected(Vec<GpsFix>);

    fn collect(mut fixes: MessageReader<GpsFix>, mut out: ResMut<Collected>) {
        out.0.extend(fixes.read().cloned());
    }

    fn app(world: Option<WorldConfig>) -> App {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), GpsPlugin::default()));
        app.init_resource::<Collected>();
        app.add_systems(FixedUpdate, collect.in_set(EhcPhase::Decide));
        if let Some(w) = world {
            app.insert_resource(w);
        }
        app
    }

    fn send(app: &mut App, text: &str) {
        app.world_mut().write_message(NmeaSentence {
            source: GpsSource::Drone,
            stamp_s: 1.5,
            text: text.to_string(),
        });
    }

    #[test]
    fn app_publishes_fixes_and_counts_rejections() {
        // The origin 0.01 degrees of latitude south of the fix: it must come out ~1.1 km north.
        let base = GeoOrigin { lat_deg: 48.1173 - 0.01, lon_deg: 11.0 + 31.0 / 60.0, alt_m: 592.3 };
        let mut app = app(Some(WorldConfig {
            base,
            home_m: [0.0, 0.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
        }));
        send(&mut app, GGA);
        send(&mut app, RMC);
        send(&mut app, &GGA.replace("*47", "*00")); // bad checksum
        send(&mut app, GGA.trim_end_matches("*47")); // no checksum
        send(&mut app, &with_checksum("GPGGA,123520,,,,,0,00,,,,,,,")); // no fix
        send(&mut app, &with_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,03,0.9,545.4,M,46.9,M,,"));
        send(&mut app, &with_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,08,25.0,545.4,M,46.9,M,,"));
        send(&mut app, &with_checksum("GPGSV,3,1,11,03,03,111,00"));
        send(&mut app, "garbage");
        for _ in 0..3 {
            app.update();
        }
        let fixes = &app.world().resource::<Collected>().0;
        assert_eq!(fixes.len(), 1, "{fixes:?}");
        let fix = &fixes[0];
        assert_eq!(fix.source, GpsSource::Drone);
        assert_eq!(fix.stamp_s, 1.5);
        assert_eq!(fix.quality, FixQuality::Gps);
        assert_eq!(fix.satellites, 8);
        assert!((fix.alt_m - 592.3).abs() < 1e-9);
        // 0.01 degree of latitude at 48 N is 1112.3 m (meridian arc).
        assert!(fix.enu_m.x.abs() < 0.01 && (fix.enu_m.y - 1112.3).abs() < 1.0, "{:?}", fix.enu_m);
        assert!(fix.enu_m.z.abs() < 0.2, "{:?}", fix.enu_m);
        let stats = app.world().resource::<GpsStats>();
        assert_eq!(
            *stats,
            GpsStats {
                sentences: 9,
                fixes_published: 1,
                no_fix: 1,
                rmc_with_fix: 1,
                unsupported: 1,
                rejected: NmeaRejections { framing: 1, missing_checksum: 1, bad_checksum: 1, bad_field: 0 },
                below_min_satellites: 1,
                above_max_hdop: 1,
                missing_altitude: 0,
            }
        );
    }

    #[test]
    fn without_world_config_enu_is_zero() {
        let mut app = app(None);
        send(&mut app, GGA);
        for _ in 0..3 {
            app.update();
        }
        let fixes = &app.world().resource::<Collected>().0;
        assert_eq!(fixes.len(), 1);
        assert_eq!(fixes[0].enu_m, Vec3::ZERO);
        assert!((fixes[0].lat_deg - 48.1173).abs() < 1e-12);
    }

    #[test]
    fn fix_filters() {
        let cfg = GpsConfig::default();
        let gga = |body: &str| match parse_sentence(&with_checksum(body)) {
            Ok(NmeaMessage::Gga(g)) => g,
            other => panic!("{other:?}"),
        };
        let f = |g: &Gga| fix_from_gga(g, &cfg, None, GpsSource::Tag(3), 0.0);
        let ok = gga("GNGGA,123519,4807.038,N,01131.000,E,4,12,0.6,545.4,M,46.9,M,1.0,0001");
        assert_eq!(f(&ok).map(|x| (x.quality, x.source)), Ok((FixQuality::Rtk, GpsSource::Tag(3))));
        let no_sats = gga("GPGGA,123519,4807.038,N,01131.000,E,1,,0.9,545.4,M,46.9,M,,");
        assert_eq!(f(&no_sats), Err(FixRejection::TooFewSatellites { found: 0, min: 4 }));
        let no_hdop = gga("GPGGA,123519,4807.038,N,01131.000,E,1,08,,545.4,M,46.9,M,,");
        assert!(matches!(f(&no_hdop), Err(FixRejection::HdopTooHigh { found: None, .. })));
        let no_alt = gga("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,,,46.9,M,,");
        assert_eq!(f(&no_alt), Err(FixRejection::NoAltitude));
        let sim = gga("GPGGA,123519,4807.038,N,01131.000,E,8,08,0.9,545.4,M,46.9,M,,");
        assert_eq!(f(&sim), Err(FixRejection::NoFix));
    }

    #[test]
    fn config_parses_strictly_and_validates() {
        let cfg: GpsConfig = toml::from_str("min_satellites = 5\nmax_hdop = 4.0\n").unwrap();
        assert_eq!(cfg, GpsConfig { min_satellites: 5, max_hdop: 4.0 });
        assert!(toml::from_str::<GpsConfig>("min_satellites = 5\nmax_hdop = 4.0\nmax_hdp = 1.0\n").is_err());
        let mut v = Validator::new();
        v.section("gps", &GpsConfig { min_satellites: 4, max_hdop: 0.0 });
        let issues = v.into_issues();
        assert_eq!(issues.len(), 1);
        assert_eq!(issues[0].key, "gps.max_hdop");
        let mut v = Validator::new();
        GpsConfig::default().validate(&mut v);
        assert!(v.into_issues().is_empty());
    }
}

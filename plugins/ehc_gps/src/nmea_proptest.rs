//! Property tests: GGA and RMC sentences built from arbitrary valid field values parse back to
//! those values. The strategies also seed the mutation run in [`crate::fuzzing`]'s tests.
use proptest::option::of as opt;
use proptest::prelude::*;

use crate::nmea::{
    GgaQuality, LatLon, NmeaMessage, RmcMode, UtcDate, UtcTime, parse_sentence, with_checksum,
};

/// `hhmmss[.cc]`.
#[derive(Debug, Clone)]
pub(crate) struct TimeField {
    hour: u8,
    minute: u8,
    second: u8,
    centis: Option<u8>,
}

impl TimeField {
    fn text(&self) -> String {
        let frac = self.centis.map_or(String::new(), |c| format!(".{c:02}"));
        format!("{:02}{:02}{:02}{frac}", self.hour, self.minute, self.second)
    }

    fn check(&self, got: Option<UtcTime>) {
        let got = got.expect("time present");
        assert_eq!((got.hour, got.minute), (self.hour, self.minute));
        let want = f64::from(self.second) + f64::from(self.centis.unwrap_or(0)) * 0.01;
        assert!((got.second - want).abs() < 1e-9, "{got:?} vs {self:?}");
    }
}

/// One coordinate: whole degrees, minutes in 1e-5, hemisphere.
#[derive(Debug, Clone)]
pub(crate) struct Angle {
    degrees: u8,
    minutes_e5: u32,
    positive: bool,
}

impl Angle {
    fn text(&self, deg_digits: usize, pos: char, neg: char) -> String {
        let (whole, frac) = (self.minutes_e5 / 100_000, self.minutes_e5 % 100_000);
        let hemi = if self.positive { pos } else { neg };
        format!("{:0w$}{whole:02}.{frac:05},{hemi}", self.degrees, w = deg_digits)
    }

    fn degrees(&self) -> f64 {
        let d = f64::from(self.degrees) + f64::from(self.minutes_e5) * 1e-5 / 60.0;
        if self.positive { d } else { -d }
    }
}

fn angle(max_deg: u8) -> impl Strategy<Value = Angle> {
    (0..=max_deg, 0..6_000_000u32, any::<bool>()).prop_map(move |(degrees, minutes_e5, positive)| Angle {
        degrees,
        // The maximum itself only with zero minutes.
        minutes_e5: if degrees == max_deg { 0 } else { minutes_e5 },
        positive,
    })
}

#[derive(Debug, Clone)]
pub(crate) struct Position {
    lat: Angle,
    lon: Angle,
}

impl Position {
    fn text(&self) -> String {
        format!("{},{}", self.lat.text(2, 'N', 'S'), self.lon.text(3, 'E', 'W'))
    }

    fn check(&self, got: Option<LatLon>) {
        let got = got.expect("position present");
        assert!((got.lat_deg - self.lat.degrees()).abs() < 1e-9, "{got:?} vs {self:?}");
        assert!((got.lon_deg - self.lon.degrees()).abs() < 1e-9, "{got:?} vs {self:?}");
    }
}

fn position() -> impl Strategy<Value = Position> {
    (angle(90), angle(180)).prop_map(|(lat, lon)| Position { lat, lon })
}

fn time() -> impl Strategy<Value = TimeField> {
    // Second 60 is a leap second.
    (0..24u8, 0..60u8, 0..=60u8, opt(0..100u8)).prop_map(|(hour, minute, second, centis)| TimeField {
        hour,
        minute,
        second,
        centis,
    })
}

fn talker() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec!["GP", "GL", "GA", "GB", "BD", "GQ", "GI", "GN"]).prop_map(str::to_string),
        "[A-OQ-Z][A-Z]",
    ]
}

/// The `Display` of the talker the parser should decode `id` to.
fn talker_display(id: &str) -> &str {
    if id == "BD" { "GB" } else { id }
}

/// `d.d` metres from decimetres, signed.
fn decimetres(v: i32) -> String {
    let sign = if v < 0 { "-" } else { "" };
    format!("{sign}{}.{}", v.unsigned_abs() / 10, v.unsigned_abs() % 10)
}

/// The fields of a valid GGA sentence.
#[derive(Debug, Clone)]
pub(crate) struct GgaFields {
    talker: String,
    time: Option<TimeField>,
    position: Option<Position>,
    quality: u8,
    satellites: Option<u8>,
    hdop_centi: Option<u16>,
    altitude_dm: Option<i32>,
    separation_dm: Option<i32>,
    age_and_station: (String, String),
    line_ending: bool,
}

impl GgaFields {
    /// The complete sentence, checksum included.
    pub(crate) fn sentence(&self) -> String {
        let opt = |o: Option<String>| o.unwrap_or_default();
        let position = self.position.as_ref().map_or(",,,".into(), Position::text);
        let unit = |v: Option<i32>| v.map_or(",".into(), |v| format!("{},M", decimetres(v)));
        let body = format!(
            "{}GGA,{},{position},{},{},{},{},{},{},{}",
            self.talker,
            opt(self.time.as_ref().map(TimeField::text)),
            self.quality,
            opt(self.satellites.map(|n| format!("{n:02}"))),
            opt(self.hdop_centi.map(|h| format!("{}.{:02}", h / 100, h % 100))),
            unit(self.altitude_dm),
            unit(self.separation_dm),
            self.age_and_station.0,
            self.age_and_station.1,
        );
        let mut s = with_checksum(&body);
        if self.line_ending {
            s.push_str("\r\n");
        }
        s
    }

    fn check(&self, text: &str) {
        let g = match parse_sentence(text) {
            Ok(NmeaMessage::Gga(g)) => g,
            other => panic!("{text:?}: {other:?}"),
        };
        assert_eq!(g.talker.to_string(), talker_display(&self.talker));
        match &self.time {
            Some(t) => t.check(g.time),
            None => assert_eq!(g.time, None),
        }
        match &self.position {
            Some(p) => p.check(g.position),
            None => assert_eq!(g.position, None),
        }
        let quality = [
            GgaQuality::Invalid,
            GgaQuality::Gps,
            GgaQuality::Differential,
            GgaQuality::Pps,
            GgaQuality::RtkFixed,
            GgaQuality::RtkFloat,
            GgaQuality::Estimated,
            GgaQuality::Manual,
            GgaQuality::Simulation,
        ][usize::from(self.quality)];
        assert_eq!(g.quality, quality);
        assert_eq!(g.has_fix(), matches!(self.quality, 1..=5));
        assert_eq!(g.satellites, self.satellites);
        match self.hdop_centi {
            Some(h) => assert!((g.hdop.unwrap() - f32::from(h) * 0.01).abs() < 1e-4, "{:?}", g.hdop),
            None => assert_eq!(g.hdop, None),
        }
        let metres = |dm: Option<i32>| dm.map(|v| f64::from(v) * 0.1);
        for (got, want) in
            [(g.altitude_msl_m, metres(self.altitude_dm)), (g.geoid_separation_m, metres(self.separation_dm))]
        {
            assert_eq!(got.is_some(), want.is_some());
            if let (Some(got), Some(want)) = (got, want) {
                assert!((got - want).abs() < 1e-9, "{got} vs {want}");
            }
        }
    }
}

pub(crate) fn gga() -> impl Strategy<Value = GgaFields> {
    let fix = (0..=8u8, opt(position())).prop_flat_map(|(quality, pos)| {
        // Any quality but 0 needs a position.
        let pos = match (quality, pos) {
            (0, p) => Just(p).boxed(),
            (_, Some(p)) => Just(Some(p)).boxed(),
            (_, None) => position().prop_map(Some).boxed(),
        };
        (Just(quality), pos)
    });
    (
        talker(),
        opt(time()),
        fix,
        (opt(0..=99u8), opt(0..10_000u16)),
        (opt(-5_000..200_000i32), opt(-1_200..1_200i32)),
        ("[0-9]{0,3}", "[0-9]{0,4}"),
        any::<bool>(),
    )
        .prop_map(
            |(talker, time, (quality, position), (satellites, hdop_centi), (alt, sep), age, line_ending)| {
                GgaFields {
                    talker,
                    time,
                    position,
                    quality,
                    satellites,
                    hdop_centi,
                    altitude_dm: alt,
                    separation_dm: sep,
                    age_and_station: age,
                    line_ending,
                }
            },
        )
}

/// The fields of a valid RMC sentence.
#[derive(Debug, Clone)]
pub(crate) struct RmcFields {
    talker: String,
    time: Option<TimeField>,
    status_valid: bool,
    position: Option<Position>,
    speed_milli_knots: Option<u32>,
    course_centi_deg: Option<u16>,
    date: Option<(u8, u8, u8)>,
    magnetic_variation: Option<(u16, bool)>,
    /// Mode letter (field 12) and nav status letter (field 13); `None` leaves the field out.
    mode: Option<(char, Option<char>)>,
    line_ending: bool,
}

impl RmcFields {
    /// The complete sentence, checksum included.
    pub(crate) fn sentence(&self) -> String {
        let opt = |o: Option<String>| o.unwrap_or_default();
        let position = self.position.as_ref().map_or(",,,".into(), Position::text);
        let magvar = self.magnetic_variation.map_or(",".into(), |(d, east)| {
            format!("{}.{},{}", d / 10, d % 10, if east { 'E' } else { 'W' })
        });
        let mut body = format!(
            "{}RMC,{},{},{position},{},{},{},{magvar}",
            self.talker,
            opt(self.time.as_ref().map(TimeField::text)),
            if self.status_valid { 'A' } else { 'V' },
            opt(self.speed_milli_knots.map(|s| format!("{}.{:03}", s / 1000, s % 1000))),
            opt(self.course_centi_deg.map(|c| format!("{}.{:02}", c / 100, c % 100))),
            opt(self.date.map(|(d, m, y)| format!("{d:02}{m:02}{y:02}"))),
        );
        if let Some((mode, nav)) = self.mode {
            body.push(',');
            body.push(mode);
            if let Some(nav) = nav {
                body.push(',');
                body.push(nav);
            }
        }
        let mut s = with_checksum(&body);
        if self.line_ending {
            s.push_str("\r\n");
        }
        s
    }

    fn check(&self, text: &str) {
        let r = match parse_sentence(text) {
            Ok(NmeaMessage::Rmc(r)) => r,
            other => panic!("{text:?}: {other:?}"),
        };
        assert_eq!(r.talker.to_string(), talker_display(&self.talker));
        match &self.time {
            Some(t) => t.check(r.time),
            None => assert_eq!(r.time, None),
        }
        assert_eq!(r.status_valid, self.status_valid);
        match &self.position {
            Some(p) => p.check(r.position),
            None => assert_eq!(r.position, None),
        }
        let close = |got: Option<f64>, want: Option<f64>| match (got, want) {
            (Some(g), Some(w)) => assert!((g - w).abs() < 1e-9, "{g} vs {w}"),
            (g, w) => assert_eq!(g.is_some(), w.is_some()),
        };
        close(r.speed_knots, self.speed_milli_knots.map(|s| f64::from(s) * 1e-3));
        close(r.course_deg, self.course_centi_deg.map(|c| f64::from(c) * 0.01));
        close(
            r.magnetic_variation_deg,
            self.magnetic_variation.map(|(d, east)| f64::from(d) * 0.1 * if east { 1.0 } else { -1.0 }),
        );
        let date = self.date.map(|(day, month, yy)| UtcDate {
            year: if yy >= 80 { 1900 } else { 2000 } + u16::from(yy),
            month,
            day,
        });
        assert_eq!(r.date, date);
        let mode = self.mode.map(|(m, _)| match m {
            'A' => RmcMode::Autonomous,
            'D' => RmcMode::Differential,
            'E' => RmcMode::Estimated,
            'F' => RmcMode::RtkFloat,
            'R' => RmcMode::RtkFixed,
            'M' => RmcMode::Manual,
            'S' => RmcMode::Simulator,
            _ => RmcMode::NotValid,
        });
        assert_eq!(r.mode, mode);
        let usable_mode = !matches!(self.mode, Some(('N' | 'E' | 'M' | 'S', _)));
        assert_eq!(r.has_fix(), self.status_valid && usable_mode);
    }
}

pub(crate) fn rmc() -> impl Strategy<Value = RmcFields> {
    let fix = any::<bool>().prop_flat_map(|valid| {
        // Status A needs a position.
        let pos = if valid { position().prop_map(Some).boxed() } else { opt(position()).boxed() };
        (Just(valid), pos)
    });
    let letter = |s: &'static str| prop::sample::select(s.chars().collect::<Vec<_>>());
    (
        talker(),
        opt(time()),
        fix,
        (opt(0..1_000_000u32), opt(0..=36_000u16)),
        opt((1..=31u8, 1..=12u8, 0..100u8)),
        opt((0..1_800u16, any::<bool>())),
        opt((letter("ADEFRMSN"), opt(letter("SCUV")))),
        any::<bool>(),
    )
        .prop_map(
            |(talker, time, (status_valid, position), (speed, course), date, magvar, mode, line_ending)| {
                RmcFields {
                    talker,
                    time,
                    status_valid,
                    position,
                    speed_milli_knots: speed,
                    course_centi_deg: course,
                    date,
                    magnetic_variation: magvar,
                    mode,
                    line_ending,
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    #[test]
    fn gga_round_trips(fields in gga()) {
        let text = fields.sentence();
        fields.check(&text);
        crate::fuzzing::check_sentence(&text).unwrap();
    }

    #[test]
    fn rmc_round_trips(fields in rmc()) {
        let text = fields.sentence();
        fields.check(&text);
        crate::fuzzing::check_sentence(&text).unwrap();
    }

    /// Any change to a valid sentence's body that the checksum can see is rejected as such.
    #[test]
    fn a_changed_body_fails_the_checksum(fields in gga(), at in any::<prop::sample::Index>(), to in 0x20..0x7Fu8) {
        let text = fields.sentence();
        let star = text.rfind('*').unwrap();
        let at = 1 + at.index(star - 1);
        prop_assume!(text.as_bytes()[at] != to && !matches!(to, b'$' | b'*'));
        let mut bytes = text.into_bytes();
        bytes[at] = to;
        let changed = String::from_utf8(bytes).unwrap();
        prop_assert!(
            matches!(parse_sentence(&changed), Err(crate::nmea::NmeaError::ChecksumMismatch { .. })),
            "{changed:?}: {:?}", parse_sentence(&changed)
        );
    }
}

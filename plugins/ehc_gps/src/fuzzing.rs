//! Invariant checks for fuzzing the NMEA parser (feature `fuzzing`; always built for the crate's
//! own tests).
//!
//! [`check_sentence`] runs one input through [`parse_sentence`] and panics, naming the broken
//! invariant, if the parser accepts what it must not or returns values outside the ranges it
//! promises. The seeded mutation run in this crate's tests and the `nmea` cargo-fuzz target of
//! `plugins/ehc_tag_radio/fuzz/` both call it.
use crate::nmea::{Gga, MAX_SENTENCE_LEN, NmeaError, NmeaMessage, Rmc, parse_sentence, with_checksum};

/// Parse `text` and check every promise the parser makes:
/// - an accepted sentence is framed `$…*hh` (after an optional CR/LF), printable ASCII, at most
///   [`MAX_SENTENCE_LEN`] long, with no `$` or `*` in its body, and its checksum — computed here
///   independently — matches;
/// - every decoded value is within its documented range (latitude ±90°, longitude ±180°,
///   satellites ≤ 99, HDOP, speed ≥ 0, course ≤ 360°, valid time and date, a position whenever
///   the sentence claims a fix);
/// - parsing is deterministic, and rejections format without panicking.
///
/// Returns the parser's result.
pub fn check_sentence(text: &str) -> Result<NmeaMessage, NmeaError> {
    let result = parse_sentence(text);
    let _ = result.as_ref().map_err(ToString::to_string);
    assert_eq!(parse_sentence(text), result, "parsing {text:?} twice gave different results");
    let Ok(message) = &result else { return result };
    let framed = text.trim_end_matches(['\r', '\n']);
    assert!(framed.len() <= MAX_SENTENCE_LEN, "accepted a {}-byte sentence: {text:?}", framed.len());
    assert!(framed.bytes().all(|b| (0x20..=0x7E).contains(&b)), "accepted non-printable input: {text:?}");
    let inner = framed.strip_prefix('$').unwrap_or_else(|| panic!("accepted without '$': {text:?}"));
    let star = inner.rfind('*').unwrap_or_else(|| panic!("accepted without '*hh': {text:?}"));
    let (body, sum) = (&inner[..star], &inner[star + 1..]);
    assert!(!body.contains(['$', '*']), "accepted two sentences run together: {text:?}");
    let stated = u8::from_str_radix(sum, 16)
        .ok()
        .filter(|_| sum.len() == 2)
        .unwrap_or_else(|| panic!("accepted checksum {sum:?} that is not two hex digits: {text:?}"));
    let computed = body.bytes().fold(0u8, |acc, b| acc ^ b);
    assert_eq!(stated, computed, "accepted a sentence whose checksum does not match: {text:?}");
    assert!(with_checksum(body).eq_ignore_ascii_case(framed), "checksum framing differs: {text:?}");
    match message {
        NmeaMessage::Gga(g) => check_gga(g, text),
        NmeaMessage::Rmc(r) => check_rmc(r, text),
    }
    result
}

/// [`check_sentence`] on raw bytes (invalid UTF-8 replaced), as a serial line delivers them.
pub fn check_bytes(bytes: &[u8]) -> Result<NmeaMessage, NmeaError> {
    check_sentence(&String::from_utf8_lossy(bytes))
}

fn check_position(lat_deg: f64, lon_deg: f64, text: &str) {
    assert!(lat_deg.is_finite() && lat_deg.abs() <= 90.0, "latitude {lat_deg} from {text:?}");
    assert!(lon_deg.is_finite() && lon_deg.abs() <= 180.0, "longitude {lon_deg} from {text:?}");
}

fn check_time(t: Option<crate::nmea::UtcTime>, text: &str) {
    if let Some(t) = t {
        assert!(t.hour < 24 && t.minute < 60, "time {t:?} from {text:?}");
        assert!((0.0..61.0).contains(&t.second), "second {} from {text:?}", t.second);
    }
}

fn check_gga(g: &Gga, text: &str) {
    check_time(g.time, text);
    if let Some(p) = g.position {
        check_position(p.lat_deg, p.lon_deg, text);
    }
    assert!(g.satellites.is_none_or(|n| n <= 99), "satellites {:?} from {text:?}", g.satellites);
    assert!(g.hdop.is_none_or(|h| h.is_finite() && h >= 0.0), "hdop {:?} from {text:?}", g.hdop);
    assert!(g.altitude_msl_m.is_none_or(f64::is_finite), "altitude from {text:?}");
    assert!(g.geoid_separation_m.is_none_or(f64::is_finite), "geoid separation from {text:?}");
    if g.quality != crate::nmea::GgaQuality::Invalid {
        assert!(g.position.is_some(), "a fix without a position from {text:?}");
    }
    if g.has_fix() {
        assert!(g.ellipsoid_height_m().is_none_or(f64::is_finite), "{text:?}");
    }
}

fn check_rmc(r: &Rmc, text: &str) {
    check_time(r.time, text);
    if let Some(p) = r.position {
        check_position(p.lat_deg, p.lon_deg, text);
    }
    assert!(r.speed_knots.is_none_or(|s| s.is_finite() && s >= 0.0), "speed from {text:?}");
    assert!(r.course_deg.is_none_or(|c| (0.0..=360.0).contains(&c)), "course from {text:?}");
    assert!(r.magnetic_variation_deg.is_none_or(f64::is_finite), "magnetic variation from {text:?}");
    if let Some(d) = r.date {
        assert!((1980..=2079).contains(&d.year), "year {d:?} from {text:?}");
        assert!((1..=12).contains(&d.month) && (1..=31).contains(&d.day), "date {d:?} from {text:?}");
    }
    if r.status_valid || r.has_fix() {
        assert!(r.position.is_some(), "status A without a position from {text:?}");
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
    use std::time::Instant;

    use proptest::strategy::{Strategy, ValueTree};
    use proptest::test_runner::TestRunner;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::nmea_proptest::{gga, rmc};

    /// Seed of the run; `EHC_FUZZ_SEED` overrides it, `EHC_FUZZ_CASES` the number of cases.
    const SEED: u64 = 0x0EC0_6905;
    const CASES: u64 = 400_000;

    fn env_u64(name: &str) -> Option<u64> {
        let v = std::env::var(name).ok()?;
        let v = v.trim();
        match v.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16).ok(),
            None => v.parse().ok(),
        }
    }

    /// Bytes a serial NMEA line is made of, plus a few that break it.
    const ALPHABET: &[u8] = b"$*,.-0123456789ABCDEFGNPRSMVWXZabcf\r\n \t\x00\xFF";
    /// The printable part of it, for mutations that should get past the framing.
    const PRINTABLE: &[u8] = b",.-0123456789ABCDEFGNPRSMVWXZ";

    /// How a case's sentence is made from a valid one.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
    enum Kind {
        /// Mutated body, checksum recomputed: reaches the field parsers.
        Resealed,
        /// Mutated body, original checksum kept: must fail the checksum unless the XOR is unchanged.
        StaleChecksum,
        /// Mutated anywhere, framing included.
        Raw,
        /// Random bytes.
        Noise,
    }

    fn mutate(rng: &mut ChaCha8Rng, b: &mut Vec<u8>, corpus: &[String]) {
        for _ in 0..rng.random_range(1..=3) {
            let at = rng.random_range(0..=b.len());
            match rng.random_range(0..12) {
                0 if at < b.len() => b[at] ^= 1 << rng.random_range(0..8),
                1..=3 if at < b.len() => b[at] = PRINTABLE[rng.random_range(0..PRINTABLE.len())],
                // A digit for another digit: the syntax holds, the range checks are tested.
                4..=5 if at < b.len() && b[at].is_ascii_digit() => b[at] = rng.random_range(b'0'..=b'9'),
                6 => b.insert(at, ALPHABET[rng.random_range(0..ALPHABET.len())]),
                7 if at < b.len() => {
                    let end = rng.random_range(at..=b.len().min(at + 8));
                    b.drain(at..end);
                }
                8 => {
                    // Duplicate a run (a repeated field, or a sentence over the length limit).
                    let end = rng.random_range(at..=b.len());
                    let run = b[at..end].repeat(rng.random_range(1..4));
                    b.splice(at..at, run);
                }
                9 => {
                    // Splice in part of another valid sentence.
                    let other = corpus[rng.random_range(0..corpus.len())].as_bytes();
                    let from = rng.random_range(0..other.len());
                    let to = rng.random_range(from..=other.len());
                    let cut = rng.random_range(at..=b.len());
                    b.splice(at..cut, other[from..to].iter().copied());
                }
                10 => {
                    // Empty or drop a whole field.
                    let commas: Vec<usize> = (0..b.len()).filter(|&i| b[i] == b',').collect();
                    if commas.len() >= 2 {
                        let i = rng.random_range(0..commas.len() - 1);
                        let keep = usize::from(rng.random_bool(0.5));
                        b.drain(commas[i] + keep..commas[i + 1]);
                    }
                }
                11 => b.truncate(at),
                _ => {}
            }
        }
    }

    fn make_case(rng: &mut ChaCha8Rng, corpus: &[String]) -> (Kind, String) {
        let base = &corpus[rng.random_range(0..corpus.len())];
        let framed = base.trim_end_matches(['\r', '\n']);
        let (body, sum) = framed[1..].rsplit_once('*').unwrap();
        let kind = match rng.random_range(0..20) {
            0..=10 => Kind::Resealed,
            11..=14 => Kind::StaleChecksum,
            15..=18 => Kind::Raw,
            _ => Kind::Noise,
        };
        let text = match kind {
            Kind::Resealed | Kind::StaleChecksum => {
                let mut b = body.as_bytes().to_vec();
                mutate(rng, &mut b, corpus);
                b.retain(|&c| c != b'$' && c != b'*');
                let body = String::from_utf8_lossy(&b);
                if kind == Kind::Resealed { with_checksum(&body) } else { format!("${body}*{sum}") }
            }
            Kind::Raw => {
                let mut b = base.as_bytes().to_vec();
                mutate(rng, &mut b, corpus);
                String::from_utf8_lossy(&b).into_owned()
            }
            Kind::Noise => {
                let len = rng.random_range(0..120);
                let b: Vec<u8> = (0..len)
                    .map(|_| {
                        if rng.random_bool(0.5) {
                            ALPHABET[rng.random_range(0..ALPHABET.len())]
                        } else {
                            rng.random()
                        }
                    })
                    .collect();
                String::from_utf8_lossy(&b).into_owned()
            }
        };
        (kind, text)
    }

    fn outcome(r: &Result<NmeaMessage, NmeaError>) -> &'static str {
        match r {
            Ok(NmeaMessage::Gga(_)) => "ok GGA",
            Ok(NmeaMessage::Rmc(_)) => "ok RMC",
            Err(NmeaError::Empty) => "empty",
            Err(NmeaError::NotAscii { .. }) => "not ascii",
            Err(NmeaError::TooLong { .. }) => "too long",
            Err(NmeaError::MissingStart { .. }) => "missing start",
            Err(NmeaError::MissingChecksum) => "missing checksum",
            Err(NmeaError::BadChecksumDigits { .. }) => "bad checksum digits",
            Err(NmeaError::ChecksumMismatch { .. }) => "checksum mismatch",
            Err(NmeaError::BadAddress { .. }) => "bad address",
            Err(NmeaError::Unsupported { .. }) => "unsupported",
            Err(NmeaError::TooFewFields { .. }) => "too few fields",
            Err(NmeaError::Field { .. }) => "field",
        }
    }

    /// Hundreds of thousands of mutated and random sentences through the parser and its
    /// invariants ([`check_sentence`]); every outcome, accepted GGA and RMC included, must occur.
    #[test]
    fn mutated_and_random_sentences_keep_the_parser_invariants() {
        let seed = env_u64("EHC_FUZZ_SEED").unwrap_or(SEED);
        let cases = env_u64("EHC_FUZZ_CASES").unwrap_or(CASES);
        let started = Instant::now();
        let mut runner = TestRunner::deterministic();
        let corpus: Vec<String> = (0..400)
            .flat_map(|_| {
                let g = gga().new_tree(&mut runner).unwrap().current().sentence();
                let r = rmc().new_tree(&mut runner).unwrap().current().sentence();
                [g, r]
            })
            .collect();
        let mut seen: BTreeMap<(Kind, &'static str), u64> = BTreeMap::new();
        let mut fields_rejected = std::collections::BTreeSet::new();
        for case in 0..cases {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(case);
            let (kind, text) = make_case(&mut rng, &corpus);
            let result = catch_unwind(AssertUnwindSafe(|| check_sentence(&text)));
            match result {
                Ok(r) => {
                    if kind == Kind::StaleChecksum && r.is_ok() {
                        let (body, sum) = text[1..].rsplit_once('*').unwrap();
                        let xor = body.bytes().fold(0u8, |a, b| a ^ b);
                        assert_eq!(
                            format!("{xor:02X}"),
                            sum.to_ascii_uppercase(),
                            "seed {seed:#x} case {case}"
                        );
                    }
                    if let Err(NmeaError::Field { sentence, field, .. }) = &r {
                        fields_rejected.insert((*sentence, *field));
                    }
                    *seen.entry((kind, outcome(&r))).or_default() += 1;
                }
                Err(panic) => {
                    eprintln!(
                        "NMEA fuzz failure: EHC_FUZZ_SEED={seed:#x}, case {case} ({kind:?}), input {text:?}"
                    );
                    resume_unwind(panic);
                }
            }
        }
        eprintln!("{cases} NMEA sentences in {:.2?}: {seen:?}", started.elapsed());
        let count = |pred: &dyn Fn(&(Kind, &str)) -> bool| {
            seen.iter().filter(|(k, _)| pred(k)).map(|(_, n)| n).sum::<u64>()
        };
        for outcome in [
            "ok GGA",
            "ok RMC",
            "empty",
            "not ascii",
            "too long",
            "missing start",
            "missing checksum",
            "bad checksum digits",
            "checksum mismatch",
            "bad address",
            "unsupported",
            "too few fields",
            "field",
        ] {
            assert!(count(&|k| k.1 == outcome) > 0, "no case ended {outcome:?}: {seen:?}");
        }
        // The mutations must reach the field parsers, not stop at the framing: most resealed
        // sentences get past the checksum, and a good share of them still parse.
        let resealed = count(&|k| k.0 == Kind::Resealed);
        let past_checksum = count(&|k| k.0 == Kind::Resealed && matches!(k.1, "field" | "ok GGA" | "ok RMC"));
        let accepted = count(&|k| k.0 == Kind::Resealed && k.1.starts_with("ok"));
        assert!(past_checksum * 2 > resealed, "{seen:?}");
        assert!(accepted * 10 > resealed, "{seen:?}");
        // Every field check of both sentence types was reached (12 fields each).
        assert_eq!(fields_rejected.len(), 24, "{fields_rejected:?}");
        assert!(
            count(&|k| k.0 == Kind::StaleChecksum && k.1 == "checksum mismatch") * 2
                > count(&|k| k.0 == Kind::StaleChecksum)
        );
    }
}

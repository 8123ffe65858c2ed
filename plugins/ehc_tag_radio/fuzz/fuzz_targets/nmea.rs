//! NMEA 0183 parser (GGA, RMC, framing, checksum).
//!
//! Input: byte 0, bit 0 set: the rest is a sentence body that gets its correct `*hh` checksum
//! (reaching the field parsers); clear: the rest is parsed as it is (framing and checksum).
#![no_main]

use ehc_gps::fuzzing::{check_bytes, check_sentence};
use ehc_gps::nmea::with_checksum;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&head, rest)) = data.split_first() else { return };
    if head & 1 == 1 {
        let _ = check_sentence(&with_checksum(&String::from_utf8_lossy(rest)));
    } else {
        let _ = check_bytes(rest);
    }
});

//! Tag payload parser (`open`) and the authenticator (MAC, fields, replay window).
//!
//! Input: byte 0, bit 0 set: the rest is a payload *body* that gets its correct MAC (the fuzzer
//! cannot forge MACs; this reaches the field checks behind them); clear: the rest is fed as it
//! is. The packets go through `check_payload` and, in order, through one authenticator, so its
//! replay window sees a sequence of packets (raw input is cut into 38-byte packets for it).
#![no_main]

use ehc_tag_radio::TagKey;
use ehc_tag_radio::fuzzing::{AuthenticatorCheck, check_payload, sign_body};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&head, rest)) = data.split_first() else { return };
    let key = TagKey::new(&[7; 32]).unwrap();
    let mut auth = AuthenticatorCheck::new([(1, key.clone()), (2, TagKey::new(&[2; 16]).unwrap())]);
    let body_len = ehc_tag_radio::payload::BODY_LEN;
    if head & 1 == 1 {
        // A run of signed bodies: one packet per 30 bytes.
        for body in rest.chunks(body_len) {
            let packet = sign_body(body, &key);
            let _ = check_payload(&packet, &key);
            let _ = auth.accept(&packet);
        }
    } else {
        let _ = check_payload(rest, &key);
        for packet in rest.chunks(ehc_tag_radio::payload::PAYLOAD_LEN) {
            let _ = auth.accept(packet);
        }
    }
});

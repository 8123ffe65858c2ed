//! Property tests of the codecs: every XBee frame type round-trips through the streaming decoder
//! in both API modes and any chunking; every tag payload round-trips through seal and open, and
//! no change to a sealed payload is accepted. The strategies also seed the mutation run in
//! [`crate::fuzzing`]'s tests.
use ehc_core::messages::FixQuality;
use proptest::prelude::*;

use crate::fuzzing::{check_payload, check_xbee_stream};
use crate::payload::{PAYLOAD_LEN, PayloadError, TagKey, TagPayload, WakeState, open};
use crate::xbee::{
    ApiMode, DecoderStats, ESCAPE, START, TransmitRequest, TransmitStatus, XOFF, XON, XbeeFrame, frame_type,
};
use crate::xbee::{ReceivePacket, XbeeDecoder};

/// Bytes with the four API-mode-2 specials much more common than chance.
fn wire_bytes(max_len: usize) -> impl Strategy<Value = Vec<u8>> {
    let byte = prop_oneof![3 => any::<u8>(), 1 => prop::sample::select(vec![START, ESCAPE, XON, XOFF])];
    prop::collection::vec(byte, 0..=max_len)
}

fn special_u64() -> impl Strategy<Value = u64> {
    prop_oneof![any::<u64>(), wire_bytes(8).prop_map(|b| b.iter().fold(0, |a, &x| (a << 8) | u64::from(x)))]
}

fn special_u16() -> impl Strategy<Value = u16> {
    prop_oneof![
        any::<u16>(),
        (0..4usize, 0..4usize).prop_map(|(a, b)| {
            let s = [START, ESCAPE, XON, XOFF];
            u16::from_be_bytes([s[a], s[b]])
        })
    ]
}

pub(crate) fn transmit_request() -> impl Strategy<Value = XbeeFrame> {
    (any::<u8>(), special_u64(), special_u16(), any::<u8>(), any::<u8>(), wire_bytes(120)).prop_map(
        |(frame_id, dest_addr64, dest_addr16, broadcast_radius, options, payload)| {
            XbeeFrame::TransmitRequest(TransmitRequest {
                frame_id,
                dest_addr64,
                dest_addr16,
                broadcast_radius,
                options,
                payload,
            })
        },
    )
}

/// A Receive Packet carrying `rf_data`.
pub(crate) fn receive_packet(rf_data: impl Strategy<Value = Vec<u8>>) -> impl Strategy<Value = XbeeFrame> {
    (special_u64(), special_u16(), any::<u8>(), rf_data).prop_map(
        |(src_addr64, src_addr16, options, payload)| {
            XbeeFrame::ReceivePacket(ReceivePacket { src_addr64, src_addr16, options, payload })
        },
    )
}

pub(crate) fn transmit_status() -> impl Strategy<Value = XbeeFrame> {
    (any::<u8>(), special_u16(), any::<u8>(), any::<u8>(), any::<u8>()).prop_map(
        |(frame_id, dest_addr16, retry_count, delivery_status, discovery_status)| {
            XbeeFrame::TransmitStatus(TransmitStatus {
                frame_id,
                dest_addr16,
                retry_count,
                delivery_status,
                discovery_status,
            })
        },
    )
}

pub(crate) fn other_frame() -> impl Strategy<Value = XbeeFrame> {
    let typed = [frame_type::TRANSMIT_REQUEST, frame_type::RECEIVE_PACKET, frame_type::TRANSMIT_STATUS];
    (any::<u8>().prop_filter("an untyped frame type", move |t| !typed.contains(t)), wire_bytes(120))
        .prop_map(|(frame_type, data)| XbeeFrame::Other { frame_type, data })
}

/// Any frame of the four kinds.
pub(crate) fn frame() -> impl Strategy<Value = XbeeFrame> {
    prop_oneof![transmit_request(), receive_packet(wire_bytes(120)), transmit_status(), other_frame()]
}

pub(crate) fn api_mode() -> impl Strategy<Value = ApiMode> {
    prop_oneof![Just(ApiMode::Unescaped), Just(ApiMode::Escaped)]
}

pub(crate) fn fix() -> impl Strategy<Value = FixQuality> {
    prop::sample::select(vec![FixQuality::NoFix, FixQuality::Gps, FixQuality::Differential, FixQuality::Rtk])
}

/// Any payload a tag can send: every field over its whole defined range.
pub(crate) fn tag_payload() -> impl Strategy<Value = TagPayload> {
    (
        (any::<u16>(), any::<u32>(), any::<u32>()),
        (-900_000_000..=900_000_000i32, -1_800_000_000..=1_800_000_000i32, any::<i32>()),
        (any::<u16>(), any::<u8>(), fix(), any::<u16>(), any::<bool>()),
    )
        .prop_map(
            |(
                (tag_id, sequence, gps_time_unix_s),
                (lat_e7, lon_e7, alt_cm),
                (hdop_centi, satellites, fix, battery_mv, awake),
            )| TagPayload {
                tag_id,
                sequence,
                gps_time_unix_s,
                lat_e7,
                lon_e7,
                alt_cm,
                hdop_centi,
                satellites,
                fix,
                battery_mv,
                wake: if awake { WakeState::Awake } else { WakeState::Asleep },
            },
        )
}

pub(crate) fn tag_key() -> impl Strategy<Value = TagKey> {
    prop::collection::vec(any::<u8>(), 16..=64).prop_map(|k| TagKey::new(&k).unwrap())
}

/// A change to a byte string: flips, overwrites, insertions, deletions, truncation.
#[derive(Debug, Clone)]
enum Edit {
    Flip(prop::sample::Index, u8),
    Set(prop::sample::Index, u8),
    Insert(prop::sample::Index, u8),
    Delete(prop::sample::Index),
    Truncate(prop::sample::Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    let at = any::<prop::sample::Index>;
    prop_oneof![
        (at(), 0..8u8).prop_map(|(i, bit)| Edit::Flip(i, bit)),
        (at(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (at(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
        at().prop_map(Edit::Delete),
        at().prop_map(Edit::Truncate),
    ]
}

fn apply(edits: &[Edit], bytes: &mut Vec<u8>) {
    for e in edits {
        let len = bytes.len();
        match e {
            Edit::Flip(i, bit) if len > 0 => bytes[i.index(len)] ^= 1 << bit,
            Edit::Set(i, b) if len > 0 => bytes[i.index(len)] = *b,
            Edit::Insert(i, b) => bytes.insert(i.index(len + 1), *b),
            Edit::Delete(i) if len > 0 => {
                bytes.remove(i.index(len));
            }
            Edit::Truncate(i) => bytes.truncate(i.index(len + 1)),
            _ => {}
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1_000))]

    /// Frames of every type, in either mode, with garbage (no delimiter in it) between them,
    /// pushed in arbitrary chunks: exactly those frames come out, every garbage byte is counted
    /// as dropped, nothing is left over.
    #[test]
    fn frames_round_trip_through_the_decoder_in_any_chunking(
        mode in api_mode(),
        frames in prop::collection::vec((frame(), wire_bytes(6)), 1..6),
        chunks in prop::collection::vec(1..48usize, 1..12),
    ) {
        let mut stream = Vec::new();
        let mut garbage = 0u64;
        for (f, junk) in &frames {
            let junk: Vec<u8> = junk.iter().copied().filter(|&b| b != START).collect();
            garbage += junk.len() as u64;
            stream.extend(junk);
            stream.extend(f.encode(mode).unwrap());
        }
        let out = check_xbee_stream(mode, 512, &stream, &chunks);
        let want: Vec<_> = frames.iter().map(|(f, _)| Ok(f.clone())).collect();
        prop_assert_eq!(out.results, want);
        prop_assert_eq!(out.buffered, 0);
        prop_assert_eq!(out.stats, DecoderStats {
            frames: frames.len() as u64,
            frame_bytes: stream.len() as u64 - garbage,
            bytes_dropped: garbage,
            ..DecoderStats::default()
        });
    }

    /// Byte at a time, each type on its own, against the decoder directly (no helper between).
    #[test]
    fn each_frame_type_decodes_byte_at_a_time(
        mode in api_mode(),
        f in prop_oneof![transmit_request(), receive_packet(wire_bytes(40)), transmit_status(), other_frame()],
    ) {
        let wire = f.encode(mode).unwrap();
        if mode == ApiMode::Escaped {
            // Nothing special goes out unescaped after the delimiter.
            prop_assert!(!wire[1..].iter().any(|b| matches!(*b, START | XON | XOFF)), "{:02X?}", wire);
        }
        let mut d = XbeeDecoder::new(mode, 300);
        let mut got = Vec::new();
        for b in &wire {
            d.push(std::slice::from_ref(b));
            while let Some(r) = d.next_frame() {
                got.push(r);
            }
        }
        prop_assert_eq!(got, vec![Ok(f)]);
        prop_assert_eq!(d.stats().frame_bytes, wire.len() as u64);
    }

    #[test]
    fn payload_seal_then_open_round_trips(p in tag_payload(), key in tag_key()) {
        let wire = p.seal(&key);
        prop_assert_eq!(wire.len(), PAYLOAD_LEN);
        prop_assert_eq!(open(&wire, &key), Ok(p));
        prop_assert_eq!(check_payload(&wire, &key), Ok(p));
    }

    /// Any change at all to a sealed payload — flipped bits, overwritten, inserted or deleted
    /// bytes, truncation — is rejected, and so is the right payload under another key.
    #[test]
    fn any_change_to_a_sealed_payload_is_rejected(
        p in tag_payload(),
        key in tag_key(),
        other_key in tag_key(),
        edits in prop::collection::vec(edit(), 1..5),
    ) {
        let wire = p.seal(&key);
        let mut changed = wire.to_vec();
        apply(&edits, &mut changed);
        prop_assume!(changed[..] != wire[..]);
        let r = check_payload(&changed, &key);
        prop_assert!(r.is_err(), "{:?} accepted after {:?}", r, edits);
        if other_key != key {
            prop_assert_eq!(open(&wire, &other_key), Err(PayloadError::BadMac { tag_id: p.tag_id }));
        }
    }
}

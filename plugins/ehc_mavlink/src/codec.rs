//! MAVLink framing over any byte stream: a resynchronising decoder and an encoder.
//!
//! MAVLink 2 frame (mavlink.io, "Serialization"):
//!
//! | bytes | field |
//! |---|---|
//! | 0 | `0xFD` start marker |
//! | 1 | payload length `n` (trailing zero bytes of the payload are truncated by the sender) |
//! | 2 | incompatibility flags (`0x01` = signed: 13 signature bytes follow the checksum) |
//! | 3 | compatibility flags |
//! | 4 | sequence |
//! | 5, 6 | system id, component id |
//! | 7..10 | message id, 24-bit little endian |
//! | 10..10+n | payload |
//! | 10+n..12+n | CRC-16/MCRF4XX over bytes 1..10+n and the message's CRC_EXTRA byte |
//!
//! MAVLink 1 (`0xFE`) frames have a 6-byte header (length, sequence, system, component, 8-bit
//! message id) and are decoded too. The decoder works on a byte stream cut anywhere (a serial
//! port) or on datagrams (UDP): it scans for a start marker, waits for the whole frame, checks
//! the CRC with the message's CRC_EXTRA, and on any failure drops one byte and scans again, so
//! garbage, truncated frames and bit errors cost frames but never the stream. A frame with a
//! valid layout but a message id outside the `common` dialect (e.g. ArduPilot's own messages)
//! cannot be CRC-checked, so it is not trusted either: it is counted and scanned past one byte
//! at a time like any other non-frame (skipping it whole by its length byte would swallow the
//! next real frame whenever a cut frame's header runs into it). Payload decoding (field layout, zero
//! truncation, enum values) is the `mavlink` crate's generated code; a frame whose fields it
//! rejects (an unknown enum value) is counted and dropped.
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V2: u8 = 0xFD;
const STX_V1: u8 = 0xFE;
const V2_HEADER: usize = 10;
const V1_HEADER: usize = 6;
const CHECKSUM: usize = 2;
const SIGNATURE: usize = 13;
/// Incompatibility flag: the frame is signed.
const IFLAG_SIGNED: u8 = 0x01;
/// Largest input kept while waiting for the rest of a frame; more means no frame is coming.
const MAX_BUFFER: usize = 64 * 1024;

/// What the decoder saw besides good frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes fed in.
    pub bytes: u64,
    /// Frames decoded.
    pub frames: u64,
    /// Frames whose CRC did not match (or not a frame: a stray start marker).
    pub bad_crc: u64,
    /// Frames with an unknown incompatibility flag (the MAVLink 2 rule: drop them).
    pub bad_flags: u64,
    /// Start markers followed by a message id outside the `common` dialect (frames of another
    /// dialect, or stray bytes), scanned past.
    pub unknown_messages: u64,
    /// Frames with a valid CRC whose payload the dialect refused (e.g. an unknown enum value).
    pub bad_payloads: u64,
    /// Bytes skipped while looking for a start marker.
    pub bytes_skipped: u64,
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    /// Sender and sequence.
    pub header: MavHeader,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// The message.
    pub message: MavMessage,
}

/// Reassembles and checks MAVLink frames from bytes in any chunking.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    stats: DecoderStats,
}

fn known(id: u32) -> bool {
    MavMessage::default_message_from_id(id).is_some()
}

enum Step {
    /// Need more bytes.
    Wait,
    /// Drop this many bytes (not a frame here).
    Skip(usize),
    /// A frame of this many bytes: deliver it (if decoded) and consume it.
    Frame(usize, Option<Box<Decoded>>),
}

impl FrameDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Feed one UDP datagram: MAVLink frames never span datagrams, so whatever is left over
    /// at its end (a cut or corrupted frame) is dropped instead of waiting for the next one.
    pub fn push_datagram(&mut self, datagram: &[u8], out: &mut Vec<Decoded>) {
        self.push(datagram, out);
        // A false start left waiting: rescan the rest without it, then drop what remains.
        while !self.buf.is_empty() {
            self.stats.bytes_skipped += 1;
            let rest = self.buf.split_off(1);
            self.buf.clear();
            self.stats.bytes -= rest.len() as u64;
            self.push(&rest, out);
        }
    }

    /// Feed `bytes`; every complete, valid frame is appended to `out` in order.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Decoded>) {
        self.stats.bytes += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        let mut start = 0;
        loop {
            let rest = &self.buf[start..];
            match step(&mut self.stats, rest) {
                Step::Wait => break,
                Step::Skip(n) => start += n,
                Step::Frame(n, decoded) => {
                    if let Some(d) = decoded {
                        self.stats.frames += 1;
                        out.push(*d);
                    }
                    start += n;
                }
            }
        }
        self.buf.drain(..start);
        if self.buf.len() > MAX_BUFFER {
            // Unreachable for valid frame lengths (< 300 bytes); kept as a bound on memory.
            self.stats.bytes_skipped += self.buf.len() as u64;
            self.buf.clear();
        }
    }
}

fn step(stats: &mut DecoderStats, rest: &[u8]) -> Step {
    let Some(&first) = rest.first() else { return Step::Wait };
    if first != STX_V2 && first != STX_V1 {
        let skip = rest.iter().position(|&b| b == STX_V2 || b == STX_V1).unwrap_or(rest.len());
        stats.bytes_skipped += skip as u64;
        return Step::Skip(skip);
    }
    let v2 = first == STX_V2;
    let header_len = if v2 { V2_HEADER } else { V1_HEADER };
    if rest.len() < header_len {
        return Step::Wait;
    }
    let payload_len = rest[1] as usize;
    let flags = if v2 { rest[2] } else { 0 };
    if flags & !IFLAG_SIGNED != 0 {
        stats.bad_flags += 1;
        return Step::Skip(1);
    }
    let signature = if flags & IFLAG_SIGNED != 0 { SIGNATURE } else { 0 };
    let total = header_len + payload_len + CHECKSUM + signature;
    if rest.len() < total {
        return Step::Wait;
    }
    let (seq, sys, comp, id) = if v2 {
        (rest[4], rest[5], rest[6], u32::from_le_bytes([rest[7], rest[8], rest[9], 0]))
    } else {
        (rest[2], rest[3], rest[4], u32::from(rest[5]))
    };
    if !known(id) {
        // No CRC_EXTRA, no CRC check: another dialect's frame, or no frame at all.
        stats.unknown_messages += 1;
        return Step::Skip(1);
    }
    let crc_end = header_len + payload_len;
    let want = u16::from_le_bytes([rest[crc_end], rest[crc_end + 1]]);
    if mavlink::calculate_crc(&rest[1..crc_end], MavMessage::extra_crc(id)) != want {
        stats.bad_crc += 1;
        return Step::Skip(1);
    }
    let version = if v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
    let payload = &rest[header_len..crc_end];
    match MavMessage::parse(version, id, payload) {
        Ok(message) => Step::Frame(
            total,
            Some(Box::new(Decoded {
                header: MavHeader { system_id: sys.into(), component_id: comp, sequence: seq },
                version,
                message,
            })),
        ),
        Err(e) => {
            stats.bad_payloads += 1;
            log::debug!(target: "ehc_mavlink", "dropping message {id} from {sys}/{comp}: {e}");
            Step::Frame(total, None)
        }
    }
}

/// Encodes our messages as MAVLink 2 frames with a running sequence number.
#[derive(Debug, Clone)]
pub struct FrameEncoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl FrameEncoder {
    /// Frames from `system_id`/`component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self { system_id, component_id, sequence: 0 }
    }

    /// One MAVLink 2 frame carrying `message`.
    pub fn encode(&mut self, message: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: self.system_id.into(),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut out = Vec::with_capacity(64);
        mavlink::write_v2_msg(&mut out, header, message).expect("writing to a Vec cannot fail");
        out
    }
}

#[cfg(test)]
mod tests {
    use mavlink::MessageData;
    use mavlink::dialects::common::*;

    use super::*;

    fn attitude(yaw: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 7,
            roll: 0.1,
            pitch: -0.2,
            yaw,
            ..Default::default()
        })
    }

    fn decode_all(dec: &mut FrameDecoder, bytes: &[u8]) -> Vec<Decoded> {
        let mut out = Vec::new();
        dec.push(bytes, &mut out);
        out
    }

    #[test]
    fn frames_round_trip_in_any_chunking() {
        let mut enc = FrameEncoder::new(1, 191);
        let msgs: Vec<MavMessage> = (0..20).map(|i| attitude(i as f32 * 0.1)).collect();
        let stream: Vec<u8> = msgs.iter().flat_map(|m| enc.encode(m)).collect();
        for chunk in [1, 3, 7, 64, stream.len()] {
            let mut dec = FrameDecoder::new();
            let mut got = Vec::new();
            for c in stream.chunks(chunk) {
                dec.push(c, &mut got);
            }
            assert_eq!(got.iter().map(|d| d.message.clone()).collect::<Vec<_>>(), msgs, "chunk {chunk}");
            assert_eq!(got[3].header, MavHeader { system_id: 1, component_id: 191, sequence: 3 });
            assert_eq!(got[3].version, MavlinkVersion::V2);
            assert_eq!(dec.stats().frames, 20);
        }
    }

    #[test]
    fn garbage_bit_errors_and_cut_frames_cost_only_their_frames() {
        let mut enc = FrameEncoder::new(1, 1);
        let a = enc.encode(&attitude(1.0));
        let b = enc.encode(&attitude(2.0));
        let c = enc.encode(&attitude(3.0));
        let mut flipped = b.clone();
        flipped[12] ^= 0x10; // a payload bit
        let mut stream = vec![0x00, 0xFD, 0xFD, 0x13, 0xFE, 0x55];
        stream.extend(&a);
        stream.extend(&flipped);
        stream.extend(&c[..9]); // cut off
        stream.extend(&c);
        let mut dec = FrameDecoder::new();
        let mut got = decode_all(&mut dec, &stream);
        // A false start marker inside the corrupted frame may hold the last frame back until
        // more bytes arrive (on a stream they always do); feed one more.
        let d = enc.encode(&attitude(4.0));
        got.extend(decode_all(&mut dec, &d));
        let yaws: Vec<f32> = got
            .iter()
            .map(|d| match &d.message {
                MavMessage::ATTITUDE(a) => a.yaw,
                m => panic!("{m:?}"),
            })
            .collect();
        assert_eq!(yaws, [1.0, 3.0, 4.0]);
        let s = dec.stats();
        assert!(s.bad_crc >= 1, "{s:?}");
        // Random bytes never panic and never produce a frame with a bad CRC.
        let mut x: u32 = 12345;
        let noise: Vec<u8> = (0..20_000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x >> 24) as u8
            })
            .collect();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &noise);
        let mut after = decode_all(&mut dec, &a);
        assert!(got.len() <= 1, "{} frames out of noise", got.len());
        // The decoder is back in sync once the noise ends.
        let mut more = decode_all(&mut dec, &c);
        after.append(&mut more);
        assert!(after.iter().any(|d| d.message == attitude(3.0)), "{after:?}");
    }

    #[test]
    fn a_datagram_ending_in_a_false_start_does_not_hold_back_the_next() {
        let mut enc = FrameEncoder::new(1, 1);
        let mut first = enc.encode(&attitude(1.0));
        first.extend([0xFD, 0x20, 0x00]); // a start marker and a length, then the datagram ends
        let second = enc.encode(&attitude(2.0));
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        dec.push_datagram(&first, &mut got);
        assert_eq!(got.len(), 1);
        dec.push_datagram(&second, &mut got);
        assert_eq!(got.len(), 2, "the second datagram decodes at once");
        assert_eq!(got[1].message, attitude(2.0));
    }

    #[test]
    fn unknown_messages_are_skipped_and_signed_or_v1_frames_decode() {
        // A well-formed frame of a message id outside `common` (ArduPilot's AHRS2, id 178).
        let mut other = vec![0xFD, 3, 0, 0, 0, 1, 1, 178, 0, 0, 0xAA, 0xBB, 0xCC, 0x12, 0x34];
        let mut enc = FrameEncoder::new(1, 1);
        let good = enc.encode(&attitude(0.5));
        other.extend(&good);
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &other);
        assert_eq!(got.len(), 1);
        assert!(dec.stats().unknown_messages >= 1);
        // The same frame flagged as signed, with a 13-byte signature appended.
        let mut signed = good.clone();
        signed[2] = 0x01;
        let n = signed.len();
        let crc = mavlink::calculate_crc(&signed[1..n - 2], MavMessage::extra_crc(ATTITUDE_DATA::ID));
        signed[n - 2..].copy_from_slice(&crc.to_le_bytes());
        signed.extend([0u8; 13]);
        let got = decode_all(&mut FrameDecoder::new(), &signed);
        assert_eq!(got.len(), 1);
        // An unknown incompatibility flag: the frame must be dropped (MAVLink 2 rule).
        let mut flagged = good.clone();
        flagged[2] = 0x04;
        let mut dec = FrameDecoder::new();
        assert!(decode_all(&mut dec, &flagged).is_empty());
        assert_eq!(dec.stats().bad_flags, 1);
        // MAVLink 1.
        let mut v1 = Vec::new();
        mavlink::write_v1_msg(
            &mut v1,
            MavHeader { system_id: 1, component_id: 1, sequence: 9 },
            &attitude(0.25),
        )
        .unwrap();
        let got = decode_all(&mut FrameDecoder::new(), &v1);
        assert_eq!(got[0].version, MavlinkVersion::V1);
        assert_eq!(got[0].message, attitude(0.25));
    }
}

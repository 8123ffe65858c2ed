//! XBee API frames: encoding, typed frame data, and a streaming decoder.
//!
//! Byte layout of one API frame (Digi, "XBee API frame format"):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | start delimiter `0x7E` |
//! | 1 | 2 | length of the frame data, big-endian |
//! | 3 | n | frame data: frame type, then type-specific fields |
//! | 3 + n | 1 | checksum: `0xFF − (sum of frame data bytes & 0xFF)` |
//!
//! In API mode 2 (`AP = 2`) every byte after the start delimiter (length, frame data, checksum)
//! that is `0x7E`, `0x7D`, `0x11` or `0x13` is sent as `0x7D` followed by the byte XOR `0x20`; the
//! length and checksum are those of the unescaped data. Mode 1 (`AP = 1`) sends the bytes as they
//! are.
//!
//! Frame data of the types ehc uses (multi-byte fields big-endian):
//!
//! | type | name | layout after the type byte |
//! |---|---|---|
//! | `0x10` | Transmit Request | frame id (1), destination 64-bit address (8), destination 16-bit address (2), broadcast radius (1), transmit options (1), RF data (n) |
//! | `0x90` | Receive Packet | source 64-bit address (8), source 16-bit address (2), receive options (1), RF data (n) |
//! | `0x8B` | Transmit Status | frame id (1), destination 16-bit address (2), transmit retry count (1), delivery status (1), discovery status (1) |
//!
//! Other frame types are passed through as [`XbeeFrame::Other`].
use serde::Deserialize;

/// Start delimiter.
pub const START: u8 = 0x7E;
/// Escape byte (API mode 2).
pub const ESCAPE: u8 = 0x7D;
/// XON, escaped in API mode 2.
pub const XON: u8 = 0x11;
/// XOFF, escaped in API mode 2.
pub const XOFF: u8 = 0x13;

/// 64-bit broadcast address.
pub const BROADCAST_ADDR64: u64 = 0x0000_0000_0000_FFFF;
/// 16-bit address meaning "unknown / use the 64-bit address".
pub const UNKNOWN_ADDR16: u16 = 0xFFFE;

/// The XBee `AP` setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(try_from = "u8")]
pub enum ApiMode {
    /// `AP = 1`: API frames, no escaping.
    Unescaped,
    /// `AP = 2`: API frames with `0x7E 0x7D 0x11 0x13` escaped.
    Escaped,
}

impl TryFrom<u8> for ApiMode {
    type Error = String;
    fn try_from(value: u8) -> Result<Self, Self::Error> {
        match value {
            1 => Ok(ApiMode::Unescaped),
            2 => Ok(ApiMode::Escaped),
            _ => Err(format!("XBee API mode must be 1 (no escaping) or 2 (escaped), not {value}")),
        }
    }
}

/// Why bytes did not make a frame, or a frame could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum XbeeError {
    /// The checksum byte does not match the frame data.
    #[error("XBee frame checksum {found:#04x} does not match the computed {expected:#04x}")]
    BadChecksum {
        /// Computed from the frame data.
        expected: u8,
        /// Received.
        found: u8,
    },
    /// The length field is 0 or larger than the decoder's limit.
    #[error("XBee frame length {len} is outside 1..={max}")]
    BadLength {
        /// The length field.
        len: usize,
        /// The decoder's limit.
        max: usize,
    },
    /// API mode 2: a start delimiter arrived before the frame was complete.
    #[error("XBee frame interrupted by a new start delimiter after {after} bytes")]
    Interrupted {
        /// Bytes of the broken frame that were dropped.
        after: usize,
    },
    /// API mode 2: `0x7D` followed by a byte that is not an escaped special byte.
    #[error("XBee escape 0x7D followed by {next:#04x}, which is not an escaped byte")]
    BadEscape {
        /// The byte after the escape.
        next: u8,
    },
    /// A frame of a known type is too short or too long for its layout.
    #[error("XBee frame type {frame_type:#04x} needs {expected} bytes of frame data, got {found}")]
    Malformed {
        /// Frame type.
        frame_type: u8,
        /// Required length (minimum for types with a payload).
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// Frame data too long to encode (the length field is 16 bits).
    #[error("XBee frame data of {len} bytes does not fit the 16-bit length field")]
    TooLong {
        /// Frame data length.
        len: usize,
    },
}

/// 0x10: send RF data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TransmitRequest {
    /// Frame id; 0 asks for no Transmit Status.
    pub frame_id: u8,
    /// Destination, or [`BROADCAST_ADDR64`].
    pub dest_addr64: u64,
    /// Destination 16-bit address, or [`UNKNOWN_ADDR16`].
    pub dest_addr16: u16,
    /// Maximum hops of a broadcast; 0 = network maximum.
    pub broadcast_radius: u8,
    /// Transmit options bit field.
    pub options: u8,
    /// RF data.
    pub payload: Vec<u8>,
}

/// 0x90: RF data received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReceivePacket {
    /// Sender's 64-bit address.
    pub src_addr64: u64,
    /// Sender's 16-bit address.
    pub src_addr16: u16,
    /// Receive options (0x01 acknowledged, 0x02 broadcast).
    pub options: u8,
    /// RF data.
    pub payload: Vec<u8>,
}

/// 0x8B: outcome of a Transmit Request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransmitStatus {
    /// The request's frame id.
    pub frame_id: u8,
    /// 16-bit address the packet went to.
    pub dest_addr16: u16,
    /// Retries made.
    pub retry_count: u8,
    /// 0x00 = success; otherwise a Digi failure code (0x01 MAC ACK failure, 0x21 network ACK
    /// failure, 0x25 route not found, ...).
    pub delivery_status: u8,
    /// Route discovery overhead.
    pub discovery_status: u8,
}

impl TransmitStatus {
    /// Whether the packet was delivered.
    pub fn delivered(&self) -> bool {
        self.delivery_status == 0
    }
}

/// A typed API frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum XbeeFrame {
    /// 0x10.
    TransmitRequest(TransmitRequest),
    /// 0x90.
    ReceivePacket(ReceivePacket),
    /// 0x8B.
    TransmitStatus(TransmitStatus),
    /// Any other type, raw. `frame_type` must not be one of the typed ones above.
    Other {
        /// Frame type.
        frame_type: u8,
        /// Frame data after the type byte.
        data: Vec<u8>,
    },
}

/// Frame type bytes.
pub mod frame_type {
    /// Transmit Request.
    pub const TRANSMIT_REQUEST: u8 = 0x10;
    /// Receive Packet.
    pub const RECEIVE_PACKET: u8 = 0x90;
    /// Transmit Status.
    pub const TRANSMIT_STATUS: u8 = 0x8B;
}

fn be_u64(b: &[u8]) -> u64 {
    b.iter().fold(0, |acc, &x| (acc << 8) | u64::from(x))
}

fn be_u16(b: &[u8]) -> u16 {
    b.iter().fold(0, |acc, &x| (acc << 8) | u16::from(x))
}

impl XbeeFrame {
    /// The frame type byte.
    pub fn frame_type(&self) -> u8 {
        match self {
            XbeeFrame::TransmitRequest(_) => frame_type::TRANSMIT_REQUEST,
            XbeeFrame::ReceivePacket(_) => frame_type::RECEIVE_PACKET,
            XbeeFrame::TransmitStatus(_) => frame_type::TRANSMIT_STATUS,
            XbeeFrame::Other { frame_type, .. } => *frame_type,
        }
    }

    /// The frame data (type byte first), unescaped, without delimiter, length or checksum.
    pub fn to_frame_data(&self) -> Vec<u8> {
        let mut d = vec![self.frame_type()];
        match self {
            XbeeFrame::TransmitRequest(t) => {
                d.push(t.frame_id);
                d.extend_from_slice(&t.dest_addr64.to_be_bytes());
                d.extend_from_slice(&t.dest_addr16.to_be_bytes());
                d.extend_from_slice(&[t.broadcast_radius, t.options]);
                d.extend_from_slice(&t.payload);
            }
            XbeeFrame::ReceivePacket(r) => {
                d.extend_from_slice(&r.src_addr64.to_be_bytes());
                d.extend_from_slice(&r.src_addr16.to_be_bytes());
                d.push(r.options);
                d.extend_from_slice(&r.payload);
            }
            XbeeFrame::TransmitStatus(s) => {
                d.push(s.frame_id);
                d.extend_from_slice(&s.dest_addr16.to_be_bytes());
                d.extend_from_slice(&[s.retry_count, s.delivery_status, s.discovery_status]);
            }
            XbeeFrame::Other { data, .. } => d.extend_from_slice(data),
        }
        d
    }

    /// Parse frame data (type byte first).
    pub fn from_frame_data(data: &[u8]) -> Result<Self, XbeeError> {
        let Some((&ty, rest)) = data.split_first() else {
            return Err(XbeeError::Malformed { frame_type: 0, expected: 1, found: 0 });
        };
        let need = |expected: usize, exact: bool| {
            if data.len() < expected || (exact && data.len() != expected) {
                Err(XbeeError::Malformed { frame_type: ty, expected, found: data.len() })
            } else {
                Ok(())
            }
        };
        match ty {
            frame_type::TRANSMIT_REQUEST => {
                need(14, false)?;
                Ok(XbeeFrame::TransmitRequest(TransmitRequest {
                    frame_id: rest[0],
                    dest_addr64: be_u64(&rest[1..9]),
                    dest_addr16: be_u16(&rest[9..11]),
                    broadcast_radius: rest[11],
                    options: rest[12],
                    payload: rest[13..].to_vec(),
                }))
            }
            frame_type::RECEIVE_PACKET => {
                need(12, false)?;
                Ok(XbeeFrame::ReceivePacket(ReceivePacket {
                    src_addr64: be_u64(&rest[0..8]),
                    src_addr16: be_u16(&rest[8..10]),
                    options: rest[10],
                    payload: rest[11..].to_vec(),
                }))
            }
            frame_type::TRANSMIT_STATUS => {
                need(7, true)?;
                Ok(XbeeFrame::TransmitStatus(TransmitStatus {
                    frame_id: rest[0],
                    dest_addr16: be_u16(&rest[1..3]),
                    retry_count: rest[3],
                    delivery_status: rest[4],
                    discovery_status: rest[5],
                }))
            }
            _ => Ok(XbeeFrame::Other { frame_type: ty, data: rest.to_vec() }),
        }
    }

    /// The complete API frame on the wire in `mode`.
    pub fn encode(&self, mode: ApiMode) -> Result<Vec<u8>, XbeeError> {
        encode_frame_data(&self.to_frame_data(), mode)
    }
}

/// `0xFF − (sum of bytes & 0xFF)`.
pub fn checksum(frame_data: &[u8]) -> u8 {
    0xFF - frame_data.iter().fold(0u8, |acc, &b| acc.wrapping_add(b))
}

fn needs_escape(b: u8) -> bool {
    matches!(b, START | ESCAPE | XON | XOFF)
}

/// Wrap frame data (type byte first) into an API frame: delimiter, length, data, checksum,
/// escaped in mode 2.
pub fn encode_frame_data(frame_data: &[u8], mode: ApiMode) -> Result<Vec<u8>, XbeeError> {
    let len = u16::try_from(frame_data.len()).map_err(|_| XbeeError::TooLong { len: frame_data.len() })?;
    let mut out = Vec::with_capacity(frame_data.len() + 8);
    out.push(START);
    let len_bytes = len.to_be_bytes();
    let cs = [checksum(frame_data)];
    for &b in len_bytes.iter().chain(frame_data).chain(&cs) {
        if mode == ApiMode::Escaped && needs_escape(b) {
            out.extend_from_slice(&[ESCAPE, b ^ 0x20]);
        } else {
            out.push(b);
        }
    }
    Ok(out)
}

/// What the decoder discarded, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames with a good checksum.
    pub frames: u64,
    /// Bytes (on the wire, delimiter to checksum) of those frames.
    pub frame_bytes: u64,
    /// Bytes discarded: garbage between frames and the bytes of broken frames.
    pub bytes_dropped: u64,
    /// Frames whose checksum did not match.
    pub bad_checksum: u64,
    /// Start delimiters with a length of 0 or above the limit.
    pub bad_length: u64,
    /// Frames cut short by a new start delimiter (mode 2).
    pub interrupted: u64,
    /// Invalid escape sequences (mode 2).
    pub bad_escape: u64,
    /// Frames with a good checksum but a layout wrong for their type.
    pub malformed: u64,
}

/// Outcome of scanning the bytes after a start delimiter.
enum Scan {
    /// More bytes needed.
    Incomplete,
    /// A frame: its unescaped data and the raw bytes it used after the delimiter.
    Frame { data: Vec<u8>, raw_len: usize },
    /// Not a frame: drop `drop` raw bytes (delimiter included) and look again.
    Broken { err: XbeeError, drop: usize },
}

/// Reassembles API frames from bytes in any chunking.
///
/// Resynchronisation: on any failure the decoder drops only the start delimiter it was working
/// from (in mode 2, everything up to the next delimiter) and scans on, so a real frame that began
/// inside a false one (a stray `0x7E` in noise) is still found.
#[derive(Debug, Clone)]
pub struct XbeeDecoder {
    mode: ApiMode,
    max_frame_data_len: usize,
    buf: Vec<u8>,
    stats: DecoderStats,
}

impl XbeeDecoder {
    /// A decoder for `mode` accepting frame data of at most `max_frame_data_len` bytes. The limit
    /// bounds how long a false start delimiter in noise can hold up frames behind it.
    pub fn new(mode: ApiMode, max_frame_data_len: usize) -> Self {
        Self { mode, max_frame_data_len, buf: Vec::new(), stats: DecoderStats::default() }
    }

    /// The API mode.
    pub fn mode(&self) -> ApiMode {
        self.mode
    }

    /// Counters so far.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Bytes held waiting for the rest of a frame.
    pub fn buffered_len(&self) -> usize {
        self.buf.len()
    }

    /// Append received bytes; then call [`next_frame`](Self::next_frame) until it returns `None`.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next frame or framing error from the bytes pushed so far; `None` when more bytes are
    /// needed. Every error is also counted in [`stats`](Self::stats).
    pub fn next_frame(&mut self) -> Option<Result<XbeeFrame, XbeeError>> {
        match self.buf.iter().position(|&b| b == START) {
            None => {
                self.drop_bytes(self.buf.len());
                return None;
            }
            Some(i) => self.drop_bytes(i),
        }
        match self.scan() {
            Scan::Incomplete => None,
            Scan::Frame { data, raw_len } => {
                self.buf.drain(..1 + raw_len);
                self.stats.frames += 1;
                self.stats.frame_bytes += 1 + raw_len as u64;
                let frame = XbeeFrame::from_frame_data(&data);
                if frame.is_err() {
                    self.stats.malformed += 1;
                }
                Some(frame)
            }
            Scan::Broken { err, drop } => {
                match err {
                    XbeeError::BadChecksum { .. } => self.stats.bad_checksum += 1,
                    XbeeError::BadLength { .. } => self.stats.bad_length += 1,
                    XbeeError::Interrupted { .. } => self.stats.interrupted += 1,
                    XbeeError::BadEscape { .. } => self.stats.bad_escape += 1,
                    XbeeError::Malformed { .. } | XbeeError::TooLong { .. } => {}
                }
                self.drop_bytes(drop);
                Some(Err(err))
            }
        }
    }

    fn drop_bytes(&mut self, n: usize) {
        self.stats.bytes_dropped += n as u64;
        self.buf.drain(..n);
    }

    /// Scan `buf`, which starts with a delimiter.
    fn scan(&self) -> Scan {
        let raw = &self.buf[1..];
        let mut pos = 0; // index into raw
        let mut unescaped = Vec::new();
        let mut len: Option<usize> = None;
        loop {
            let Some(&b) = raw.get(pos) else { return Scan::Incomplete };
            let byte = if self.mode == ApiMode::Escaped {
                match b {
                    START => {
                        let err = XbeeError::Interrupted { after: 1 + pos };
                        return Scan::Broken { err, drop: 1 + pos };
                    }
                    ESCAPE => {
                        let Some(&next) = raw.get(pos + 1) else { return Scan::Incomplete };
                        if next == START {
                            let err = XbeeError::Interrupted { after: 2 + pos };
                            return Scan::Broken { err, drop: 2 + pos };
                        }
                        if !needs_escape(next ^ 0x20) {
                            return Scan::Broken { err: XbeeError::BadEscape { next }, drop: 1 };
                        }
                        pos += 2;
                        next ^ 0x20
                    }
                    // A raw XON/XOFF should have been escaped, but the checksum still guards
                    // the frame, so it is taken as data rather than thrown away.
                    _ => {
                        pos += 1;
                        b
                    }
                }
            } else {
                pos += 1;
                b
            };
            unescaped.push(byte);
            match len {
                None if unescaped.len() == 2 => {
                    let n = usize::from(be_u16(&unescaped));
                    if n == 0 || n > self.max_frame_data_len {
                        let err = XbeeError::BadLength { len: n, max: self.max_frame_data_len };
                        return Scan::Broken { err, drop: 1 };
                    }
                    len = Some(n);
                    unescaped.clear();
                }
                Some(n) if unescaped.len() == n + 1 => {
                    let found = unescaped[n];
                    unescaped.truncate(n);
                    let expected = checksum(&unescaped);
                    if found != expected {
                        return Scan::Broken { err: XbeeError::BadChecksum { expected, found }, drop: 1 };
                    }
                    return Scan::Frame { data: unescaped, raw_len: pos };
                }
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Digi's broadcast Transmit Request carrying "Broadcast" (XBee/XBee-PRO Zigbee user guide,
    /// "Transmit Request frame - 0x10" example).
    const DIGI_BROADCAST: [u8; 27] = [
        0x7E, 0x00, 0x17, 0x10, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFE, 0x01, 0x00,
        0x42, 0x72, 0x6F, 0x61, 0x64, 0x63, 0x61, 0x73, 0x74, 0x60,
    ];
    /// Digi's Receive Packet example: "RxData" from 0013A200 40522BAA, 16-bit 0x7D84.
    const DIGI_RX: [u8; 22] = [
        0x7E, 0x00, 0x12, 0x90, 0x00, 0x13, 0xA2, 0x00, 0x40, 0x52, 0x2B, 0xAA, 0x7D, 0x84, 0x01, 0x52, 0x78,
        0x44, 0x61, 0x74, 0x61, 0x0D,
    ];
    /// Digi's Transmit Status example: frame id 1 to 0x7D84, delivered, route discovery (0x01).
    const DIGI_TX_STATUS: [u8; 11] = [0x7E, 0x00, 0x07, 0x8B, 0x01, 0x7D, 0x84, 0x00, 0x00, 0x01, 0x71];

    fn broadcast_frame() -> XbeeFrame {
        XbeeFrame::TransmitRequest(TransmitRequest {
            frame_id: 0,
            dest_addr64: BROADCAST_ADDR64,
            dest_addr16: UNKNOWN_ADDR16,
            broadcast_radius: 1,
            options: 0,
            payload: b"Broadcast".to_vec(),
        })
    }

    fn decode_all(mode: ApiMode, chunks: &[&[u8]]) -> (Vec<Result<XbeeFrame, XbeeError>>, XbeeDecoder) {
        let mut d = XbeeDecoder::new(mode, 512);
        let mut out = Vec::new();
        for c in chunks {
            d.push(c);
            while let Some(f) = d.next_frame() {
                out.push(f);
            }
        }
        (out, d)
    }

    fn frames_only(results: Vec<Result<XbeeFrame, XbeeError>>) -> Vec<XbeeFrame> {
        results.into_iter().filter_map(Result::ok).collect()
    }

    #[test]
    fn digi_broadcast_vector_encodes_and_decodes() {
        assert_eq!(broadcast_frame().encode(ApiMode::Unescaped).unwrap(), DIGI_BROADCAST);
        // The vector has no special bytes after the delimiter, so mode 2 is identical.
        assert_eq!(broadcast_frame().encode(ApiMode::Escaped).unwrap(), DIGI_BROADCAST);
        assert_eq!(checksum(&DIGI_BROADCAST[3..26]), 0x60);
        for mode in [ApiMode::Unescaped, ApiMode::Escaped] {
            let (out, d) = decode_all(mode, &[&DIGI_BROADCAST]);
            assert_eq!(out, vec![Ok(broadcast_frame())]);
            assert_eq!(d.stats().bytes_dropped, 0);
            assert_eq!(d.buffered_len(), 0);
        }
    }

    #[test]
    fn digi_receive_and_status_vectors() {
        let rx = XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: 0x0013_A200_4052_2BAA,
            src_addr16: 0x7D84,
            options: 0x01,
            payload: b"RxData".to_vec(),
        });
        let status = XbeeFrame::TransmitStatus(TransmitStatus {
            frame_id: 1,
            dest_addr16: 0x7D84,
            retry_count: 0,
            delivery_status: 0,
            discovery_status: 1,
        });
        assert_eq!(rx.encode(ApiMode::Unescaped).unwrap(), DIGI_RX);
        assert_eq!(status.encode(ApiMode::Unescaped).unwrap(), DIGI_TX_STATUS);
        let (out, _) = decode_all(ApiMode::Unescaped, &[&DIGI_RX, &DIGI_TX_STATUS]);
        assert_eq!(out, vec![Ok(rx.clone()), Ok(status.clone())]);
        // In mode 2 the 0x13 of the 64-bit address becomes 7D 33 and the 0x7D of the 16-bit
        // address 7D 5D; length and checksum are those of the unescaped data.
        let escaped = rx.encode(ApiMode::Escaped).unwrap();
        #[rustfmt::skip]
        let want = [
            0x7E, 0x00, 0x12, 0x90, 0x00, 0x7D, 0x33, 0xA2, 0x00, 0x40, 0x52, 0x2B, 0xAA, 0x7D, 0x5D,
            0x84, 0x01, 0x52, 0x78, 0x44, 0x61, 0x74, 0x61, 0x0D,
        ];
        assert_eq!(escaped, want);
        let (out, _) = decode_all(ApiMode::Escaped, &[&escaped]);
        assert_eq!(out, vec![Ok(rx)]);
        if let XbeeFrame::TransmitStatus(s) = status {
            assert!(s.delivered());
        }
    }

    #[test]
    fn escaping_covers_every_special_byte_including_length_and_checksum() {
        // Payload of all four specials; length 0x11 + ... chosen so the length byte is special too.
        let mut payload = vec![START, ESCAPE, XON, XOFF];
        payload.resize(0x13 - 14, 0x00); // frame data length 0x13 = XOFF
        let frame = XbeeFrame::TransmitRequest(TransmitRequest {
            frame_id: 0x7E,
            dest_addr64: 0x7D11_137E_0000_0001,
            dest_addr16: 0x1313,
            broadcast_radius: 0,
            options: 0,
            payload,
        });
        let wire = frame.encode(ApiMode::Escaped).unwrap();
        assert_eq!(wire[0], START);
        assert_eq!(&wire[1..4], &[0x00, ESCAPE, XOFF ^ 0x20], "length byte escaped");
        // No special byte appears unescaped after the delimiter.
        let mut i = 1;
        while i < wire.len() {
            assert!(!matches!(wire[i], START | XON | XOFF), "raw special at {i}: {wire:02X?}");
            if wire[i] == ESCAPE {
                assert!(needs_escape(wire[i + 1] ^ 0x20));
                i += 1;
            }
            i += 1;
        }
        let (out, _) = decode_all(ApiMode::Escaped, &[&wire]);
        assert_eq!(out, vec![Ok(frame.clone())]);
        // A checksum that is itself special: search frame ids until it is.
        for id in 0..=255u8 {
            let f = XbeeFrame::TransmitStatus(TransmitStatus {
                frame_id: id,
                dest_addr16: 0,
                retry_count: 0,
                delivery_status: 0,
                discovery_status: 0,
            });
            let cs = checksum(&f.to_frame_data());
            let wire = f.encode(ApiMode::Escaped).unwrap();
            if needs_escape(cs) {
                assert_eq!(&wire[wire.len() - 2..], &[ESCAPE, cs ^ 0x20]);
            }
            assert_eq!(frames_only(decode_all(ApiMode::Escaped, &[&wire]).0), vec![f]);
        }
    }

    #[test]
    fn every_split_point_and_byte_at_a_time() {
        for mode in [ApiMode::Unescaped, ApiMode::Escaped] {
            let mut stream = DIGI_BROADCAST.to_vec();
            stream.extend(
                XbeeFrame::ReceivePacket(ReceivePacket {
                    src_addr64: 0x0013_A200_7D7E_1113,
                    src_addr16: 0x7E7D,
                    options: 2,
                    payload: vec![0x7E; 5],
                })
                .encode(mode)
                .unwrap(),
            );
            let (whole, _) = decode_all(mode, &[&stream]);
            assert_eq!(whole.len(), 2);
            assert!(whole.iter().all(Result::is_ok));
            for split in 0..=stream.len() {
                let (a, b) = stream.split_at(split);
                let (out, d) = decode_all(mode, &[a, b]);
                assert_eq!(out, whole, "{mode:?} split at {split}");
                assert_eq!(d.stats().bytes_dropped, 0);
            }
            let bytes: Vec<&[u8]> = stream.chunks(1).collect();
            let (out, d) = decode_all(mode, &bytes);
            assert_eq!(out, whole, "{mode:?} byte at a time");
            assert_eq!(d.buffered_len(), 0);
        }
    }

    #[test]
    fn garbage_between_frames_is_dropped_and_counted() {
        for mode in [ApiMode::Unescaped, ApiMode::Escaped] {
            let garbage = [0x00, 0x42, 0xFF, 0x13, 0x11];
            let mut stream = garbage.to_vec();
            stream.extend_from_slice(&DIGI_BROADCAST);
            stream.extend_from_slice(&garbage);
            stream.extend_from_slice(&DIGI_BROADCAST);
            stream.extend_from_slice(&garbage[..2]);
            let (out, d) = decode_all(mode, &[&stream]);
            assert_eq!(out, vec![Ok(broadcast_frame()), Ok(broadcast_frame())]);
            assert_eq!(d.stats().bytes_dropped, 12);
            assert_eq!(d.stats().frames, 2);
        }
    }

    #[test]
    fn resyncs_after_a_bad_checksum() {
        for mode in [ApiMode::Unescaped, ApiMode::Escaped] {
            let mut bad = DIGI_BROADCAST;
            bad[20] ^= 0x01; // corrupt one payload byte
            let mut stream = bad.to_vec();
            stream.extend_from_slice(&DIGI_BROADCAST);
            let (out, d) = decode_all(mode, &[&stream]);
            assert!(matches!(out[0], Err(XbeeError::BadChecksum { found: 0x60, .. })), "{out:?}");
            assert_eq!(out[1..], [Ok(broadcast_frame())]);
            assert_eq!(d.stats().bad_checksum, 1);
            assert_eq!(d.stats().bytes_dropped, DIGI_BROADCAST.len() as u64);
        }
    }

    #[test]
    fn a_false_start_in_noise_does_not_swallow_the_frame_behind_it() {
        // Mode 1: a stray 0x7E whose "length" covers the real frame that follows.
        let mut stream = vec![START, 0x00, 0x30, 0xAA];
        stream.extend_from_slice(&DIGI_BROADCAST);
        stream.extend(std::iter::repeat_n(0x55, 40));
        let (out, d) = decode_all(ApiMode::Unescaped, &[&stream]);
        assert_eq!(frames_only(out), vec![broadcast_frame()]);
        assert!(d.stats().bad_checksum >= 1);
        // Mode 2: the real frame's delimiter interrupts the false one at once.
        let mut stream = vec![START, 0x00, 0x30, 0xAA];
        stream.extend_from_slice(&DIGI_BROADCAST);
        let (out, d) = decode_all(ApiMode::Escaped, &[&stream]);
        assert_eq!(out, vec![Err(XbeeError::Interrupted { after: 4 }), Ok(broadcast_frame())]);
        assert_eq!(d.stats().interrupted, 1);
        assert_eq!(d.stats().bytes_dropped, 4);
    }

    #[test]
    fn bad_lengths_escapes_and_layouts_are_reported() {
        let (out, d) = decode_all(ApiMode::Unescaped, &[&[START, 0x00, 0x00], &DIGI_BROADCAST]);
        assert_eq!(out[0], Err(XbeeError::BadLength { len: 0, max: 512 }));
        assert_eq!(out[1], Ok(broadcast_frame()));
        assert_eq!(d.stats().bad_length, 1);
        let (out, _) = decode_all(ApiMode::Unescaped, &[&[START, 0xFF, 0xFF]]);
        assert_eq!(out, vec![Err(XbeeError::BadLength { len: 0xFFFF, max: 512 })]);
        let (out, d) = decode_all(ApiMode::Escaped, &[&[START, 0x00, ESCAPE, 0x42], &DIGI_BROADCAST]);
        assert_eq!(out[0], Err(XbeeError::BadEscape { next: 0x42 }));
        assert_eq!(out[1], Ok(broadcast_frame()));
        assert_eq!(d.stats().bad_escape, 1);
        // A Transmit Status one byte short: checksum fine, layout wrong.
        let short = encode_frame_data(&[0x8B, 0x01, 0x00, 0x00, 0x00, 0x00], ApiMode::Unescaped).unwrap();
        let (out, d) = decode_all(ApiMode::Unescaped, &[&short]);
        assert_eq!(out, vec![Err(XbeeError::Malformed { frame_type: 0x8B, expected: 7, found: 6 })]);
        assert_eq!(d.stats().malformed, 1);
        assert_eq!(
            encode_frame_data(&vec![0u8; 70_000], ApiMode::Unescaped),
            Err(XbeeError::TooLong { len: 70_000 })
        );
        // Unknown types pass through.
        let at = encode_frame_data(&[0x88, 0x01, b'N', b'I', 0x00], ApiMode::Escaped).unwrap();
        let (out, _) = decode_all(ApiMode::Escaped, &[&at]);
        assert_eq!(out, vec![Ok(XbeeFrame::Other { frame_type: 0x88, data: vec![0x01, b'N', b'I', 0] })]);
    }

    #[test]
    fn api_mode_from_config_number() {
        assert_eq!(ApiMode::try_from(1), Ok(ApiMode::Unescaped));
        assert_eq!(ApiMode::try_from(2), Ok(ApiMode::Escaped));
        assert!(ApiMode::try_from(0).unwrap_err().contains("1 (no escaping) or 2"));
    }
}

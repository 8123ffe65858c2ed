//! Invariant checks for fuzzing the XBee decoder, the tag payload and the authenticator (feature
//! `fuzzing`; always built for the crate's own tests).
//!
//! Each function runs one input through a codec and panics, naming the broken invariant, if the
//! codec misbehaves. The seeded mutation run in this crate's tests and the cargo-fuzz targets in
//! `fuzz/` call them:
//! - [`check_xbee_stream`]: every byte is in a frame, dropped or still buffered; every frame
//!   re-encodes to the bytes it came from; every error is counted once; the buffer stays bounded;
//!   the chunking of the stream does not change the result.
//! - [`check_payload`]: a payload is accepted only if it is exactly the seal of what it decodes
//!   to; structural errors are the same whether or not the key is known.
//! - [`AuthenticatorCheck`]: no (tag, sequence) is ever accepted twice, only genuine packets are
//!   accepted, and each rejection reason is true.
use std::collections::{HashMap, HashSet};

use crate::auth::{TagAuthenticator, TagRejection};
use crate::payload::{self, PayloadError, TagKey, TagPayload};
use crate::replay::ReplayError;
use crate::xbee::{
    ApiMode, DecoderStats, ESCAPE, START, XOFF, XON, XbeeDecoder, XbeeError, XbeeFrame, frame_type,
};

/// What a stream decoded to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamOutcome {
    /// Frames and framing errors, in order.
    pub results: Vec<Result<XbeeFrame, XbeeError>>,
    /// The decoder's counters at the end.
    pub stats: DecoderStats,
    /// Bytes left waiting for the rest of a frame.
    pub buffered: usize,
}

/// Decode `stream` pushed in chunks of `chunk_lens` (cycled; 0 counts as 1; empty: one push),
/// checking the decoder's invariants after every frame, then check that one push of the whole
/// stream gives the same outcome.
pub fn check_xbee_stream(
    mode: ApiMode,
    max_frame_data_len: usize,
    stream: &[u8],
    chunk_lens: &[usize],
) -> StreamOutcome {
    let chunked = decode_checked(mode, max_frame_data_len, stream, chunk_lens);
    if !chunk_lens.is_empty() {
        let whole = decode_checked(mode, max_frame_data_len, stream, &[]);
        assert_eq!(chunked, whole, "the chunking {chunk_lens:?} changed what the stream decodes to");
    }
    chunked
}

/// `wire` with the escaped forms of XON and XOFF replaced by the bytes themselves: mode 2
/// decoders take a raw XON/XOFF as data (the checksum still guards it), so a frame received
/// that way re-encodes with the escapes.
fn without_xon_xoff_escapes(wire: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(wire.len());
    let mut i = 0;
    while i < wire.len() {
        match (wire[i], wire.get(i + 1)) {
            (ESCAPE, Some(&next)) if matches!(next ^ 0x20, XON | XOFF) => {
                out.push(next ^ 0x20);
                i += 2;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    out
}

fn decode_checked(mode: ApiMode, max: usize, stream: &[u8], chunk_lens: &[usize]) -> StreamOutcome {
    let mut d = XbeeDecoder::new(mode, max);
    let mut results = Vec::new();
    let mut pushed = 0usize;
    let mut consumed = 0usize;
    let mut lens = chunk_lens.iter().cycle();
    while pushed < stream.len() {
        let n = lens.next().map_or(stream.len(), |&n| n.max(1)).min(stream.len() - pushed);
        d.push(&stream[pushed..pushed + n]);
        pushed += n;
        loop {
            let before = *d.stats();
            let result = d.next_frame();
            let after = *d.stats();
            let now_consumed = (after.frame_bytes + after.bytes_dropped) as usize;
            assert_eq!(
                pushed,
                now_consumed + d.buffered_len(),
                "bytes pushed ≠ bytes in frames + dropped + buffered: {after:?}"
            );
            assert!(now_consumed >= consumed, "consumed bytes went backwards");
            let Some(result) = result else {
                assert_eq!(now_consumed, pushed - d.buffered_len());
                if d.buffered_len() > 0 {
                    assert_eq!(stream[now_consumed], START, "buffered bytes do not start with a delimiter");
                }
                consumed = now_consumed;
                break;
            };
            let skipped = (after.bytes_dropped - before.bytes_dropped) as usize;
            let framed = (after.frame_bytes - before.frame_bytes) as usize;
            let delta = |f: fn(&DecoderStats) -> u64| f(&after) - f(&before);
            match &result {
                Ok(_) | Err(XbeeError::Malformed { .. }) => {
                    assert_eq!((delta(|s| s.frames), framed + skipped), (1, now_consumed - consumed));
                    let raw = &stream[consumed + skipped..now_consumed];
                    assert_eq!(raw[0], START);
                    assert_eq!(delta(|s| s.malformed), u64::from(result.is_err()));
                    if let Ok(frame) = &result {
                        check_frame(frame, mode, raw);
                    }
                }
                Err(e) => {
                    assert_eq!((delta(|s| s.frames), framed), (0, 0), "{e} counted as a frame");
                    let counter = match e {
                        XbeeError::BadChecksum { .. } => delta(|s| s.bad_checksum),
                        XbeeError::BadLength { .. } => delta(|s| s.bad_length),
                        XbeeError::Interrupted { .. } => delta(|s| s.interrupted),
                        XbeeError::BadEscape { .. } => delta(|s| s.bad_escape),
                        XbeeError::TooLong { .. } | XbeeError::Malformed { .. } => {
                            panic!("the decoder returned {e:?}")
                        }
                    };
                    assert_eq!(counter, 1, "{e} not counted once");
                    assert!(now_consumed > consumed, "{e} consumed nothing: the decoder would loop");
                }
            }
            let _ = result.as_ref().map_err(ToString::to_string);
            consumed = now_consumed;
            results.push(result);
        }
    }
    let stats = *d.stats();
    let errors =
        stats.bad_checksum + stats.bad_length + stats.interrupted + stats.bad_escape + stats.malformed;
    assert_eq!(errors, results.iter().filter(|r| r.is_err()).count() as u64, "{stats:?}");
    assert_eq!(stats.frames - stats.malformed, results.iter().filter(|r| r.is_ok()).count() as u64);
    let bound = match mode {
        // Delimiter, length, data, checksum minus the byte that would complete it.
        ApiMode::Unescaped => max + 3,
        // The same with every byte after the delimiter escaped.
        ApiMode::Escaped => 1 + 2 * (max + 3) - 1,
    };
    assert!(d.buffered_len() <= bound, "{} bytes buffered, more than a frame: {stats:?}", d.buffered_len());
    StreamOutcome { results, stats, buffered: d.buffered_len() }
}

fn check_frame(frame: &XbeeFrame, mode: ApiMode, raw: &[u8]) {
    let data = frame.to_frame_data();
    assert_eq!(XbeeFrame::from_frame_data(&data).as_ref(), Ok(frame), "frame data does not round-trip");
    if let XbeeFrame::Other { frame_type: ty, .. } = frame {
        let typed = [frame_type::TRANSMIT_REQUEST, frame_type::RECEIVE_PACKET, frame_type::TRANSMIT_STATUS];
        assert!(!typed.contains(ty), "typed frame {ty:#04x} passed through as Other");
    }
    let wire = frame.encode(mode).expect("a decoded frame fits the length field");
    match mode {
        ApiMode::Unescaped => assert_eq!(wire, raw, "frame does not re-encode to the bytes it came from"),
        ApiMode::Escaped => assert_eq!(
            without_xon_xoff_escapes(&wire),
            without_xon_xoff_escapes(raw),
            "frame does not re-encode to the bytes it came from"
        ),
    }
}

/// Open `bytes` with `key` and check: accepted only if `bytes` is exactly the seal of the
/// decoded payload (so no mutation of a genuine payload is ever accepted, short of forging the
/// MAC); the claimed tag id is the decoded one; structural errors do not depend on the key.
pub fn check_payload(bytes: &[u8], key: &TagKey) -> Result<TagPayload, PayloadError> {
    let opened = payload::open(bytes, key);
    match (&opened, payload::claimed_tag_id(bytes)) {
        (Ok(p), Ok(id)) => {
            assert_eq!(p.tag_id, id);
            assert_eq!(p.seal(key)[..], bytes[..], "accepted bytes that are not the seal of {p:?}");
        }
        (Ok(p), Err(e)) => panic!("accepted {p:?} from bytes that are structurally wrong ({e})"),
        (Err(e), Err(structural)) => assert_eq!(*e, structural),
        (Err(e), Ok(id)) => match e {
            PayloadError::BadMac { tag_id } | PayloadError::BadField { tag_id, .. } => {
                assert_eq!(*tag_id, id)
            }
            _ => panic!("{e} although the structure is fine"),
        },
    }
    let _ = opened.as_ref().map_err(ToString::to_string);
    opened
}

/// `body` followed by its correct MAC under `key`, whatever the body holds: a fuzzer cannot
/// forge MACs, so this is how it reaches the field checks behind them.
pub fn sign_body(body: &[u8], key: &TagKey) -> Vec<u8> {
    payload::sign_body(body, key)
}

/// A [`TagAuthenticator`] with a model of what it must do.
#[derive(Debug, Clone)]
pub struct AuthenticatorCheck {
    auth: TagAuthenticator,
    keys: HashMap<u16, TagKey>,
    accepted: HashSet<(u16, u32)>,
}

impl AuthenticatorCheck {
    /// An authenticator knowing `keys`.
    pub fn new(keys: impl IntoIterator<Item = (u16, TagKey)>) -> Self {
        let keys: HashMap<u16, TagKey> = keys.into_iter().collect();
        Self { auth: TagAuthenticator::new(keys.clone()), keys, accepted: HashSet::new() }
    }

    /// Packets accepted so far.
    pub fn accepted(&self) -> usize {
        self.accepted.len()
    }

    /// [`TagAuthenticator::accept`], checked: an accepted packet is genuine (it opens under its
    /// tag's key to exactly these bytes) and new; an "unknown tag" has no key; a duplicate was
    /// accepted before; a packet refused as too old, or as a duplicate, is genuine; a payload
    /// error is what [`payload::open`] says with the tag's key.
    pub fn accept(&mut self, bytes: &[u8]) -> Result<TagPayload, TagRejection> {
        let result = self.auth.accept(bytes);
        match &result {
            Ok(p) => {
                let key = self.keys.get(&p.tag_id).expect("accepted a tag without a key");
                assert_eq!(check_payload(bytes, key).as_ref(), Ok(p));
                assert!(self.accepted.insert((p.tag_id, p.sequence)), "accepted a replay of {p:?}");
            }
            Err(TagRejection::UnknownTag(id)) => {
                assert!(!self.keys.contains_key(id), "tag {id} has a key");
                assert_eq!(payload::claimed_tag_id(bytes), Ok(*id));
            }
            Err(TagRejection::Replay { tag_id, reason }) => {
                let p = check_payload(bytes, &self.keys[tag_id])
                    .expect("a replay rejection of a non-genuine packet");
                assert_eq!(p.tag_id, *tag_id);
                if let ReplayError::Duplicate { sequence } = reason {
                    assert_eq!(p.sequence, *sequence);
                    assert!(self.accepted.contains(&(*tag_id, *sequence)), "a duplicate never accepted");
                }
            }
            Err(TagRejection::Payload(e)) => match payload::claimed_tag_id(bytes) {
                Err(structural) => assert_eq!(*e, structural),
                Ok(id) => assert_eq!(check_payload(bytes, &self.keys[&id]).as_ref(), Err(e)),
            },
        }
        let _ = result.as_ref().map_err(ToString::to_string);
        result
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
    use std::time::Instant;

    use proptest::prelude::*;
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::payload::tests::key;
    use crate::payload::{BODY_LEN, VERSION};
    use crate::proptests::{frame, receive_packet, tag_payload};

    /// Seed of the runs; `EHC_FUZZ_SEED` overrides it, `EHC_FUZZ_CASES` the cases of each run.
    const SEED: u64 = 0x0EC0_7A65;
    const XBEE_CASES: u64 = 300_000;
    const PAYLOAD_CASES: u64 = 300_000;

    fn env_u64(name: &str) -> Option<u64> {
        let v = std::env::var(name).ok()?;
        let v = v.trim();
        match v.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16).ok(),
            None => v.parse().ok(),
        }
    }

    /// Run `cases` cases: each makes its input from its own RNG stream (seed, case), so any
    /// one case reproduces alone; a failing case prints the seed, the case and the input.
    fn run<I: std::fmt::Debug>(
        name: &str,
        cases: u64,
        mut make: impl FnMut(&mut ChaCha8Rng) -> I,
        mut check: impl FnMut(&I),
    ) {
        let seed = env_u64("EHC_FUZZ_SEED").unwrap_or(SEED);
        let cases = env_u64("EHC_FUZZ_CASES").unwrap_or(cases);
        let started = Instant::now();
        for case in 0..cases {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(case);
            let input = make(&mut rng);
            if let Err(panic) = catch_unwind(AssertUnwindSafe(|| check(&input))) {
                eprintln!("{name} fuzz failure: EHC_FUZZ_SEED={seed:#x}, case {case}, input {input:02X?}");
                resume_unwind(panic);
            }
        }
        eprintln!("{name}: {cases} cases in {:.2?}", started.elapsed());
    }

    const SPECIAL: [u8; 6] = [START, ESCAPE, XON, XOFF, 0x00, 0xFF];

    /// One to four byte-level mutations, biased towards what a framer cares about.
    fn mutate(rng: &mut ChaCha8Rng, b: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        for _ in 0..rng.random_range(1..=4) {
            let at = rng.random_range(0..=b.len());
            match rng.random_range(0..10) {
                0 | 1 if at < b.len() => b[at] ^= 1 << rng.random_range(0..8),
                2 if at < b.len() => b[at] = SPECIAL[rng.random_range(0..SPECIAL.len())],
                3 if at < b.len() => b[at] = rng.random(),
                4 => {
                    let byte =
                        if rng.random_bool(0.5) { SPECIAL[rng.random_range(0..6)] } else { rng.random() };
                    b.insert(at, byte);
                }
                5 if at < b.len() => {
                    let end = rng.random_range(at..=b.len().min(at + 12));
                    b.drain(at..end);
                }
                6 => {
                    let end = rng.random_range(at..=b.len().min(at + 40));
                    let run = b[at..end].repeat(rng.random_range(1..3));
                    b.splice(at..at, run);
                }
                7 => {
                    let other = &corpus[rng.random_range(0..corpus.len())];
                    let from = rng.random_range(0..=other.len());
                    let to = rng.random_range(from..=other.len());
                    let cut = rng.random_range(at..=b.len().min(at + 40));
                    b.splice(at..cut, other[from..to].iter().copied());
                }
                8 if b.len() > 3 => {
                    // Nudge a length field: a frame's, or what looks like one.
                    let starts: Vec<usize> = (0..b.len() - 2).filter(|&i| b[i] == START).collect();
                    if let Some(&s) = starts.get(rng.random_range(0..starts.len().max(1))) {
                        b[s + 2] = b[s + 2].wrapping_add(rng.random_range(1..4)).wrapping_sub(2);
                    }
                }
                _ => b.truncate(at),
            }
        }
    }

    fn sample<T: std::fmt::Debug>(runner: &mut TestRunner, s: impl Strategy<Value = T>) -> T {
        s.new_tree(runner).unwrap().current()
    }

    /// Keys of tags 1 and 2; tag 3 sends but has no key here.
    fn keys() -> [(u16, TagKey); 2] {
        [(1, key(1)), (2, key(2))]
    }

    /// RF data of a tag packet: genuine (sequence numbers close enough to collide and to fall
    /// out of the replay window), or genuinely signed with an undefined field value.
    fn tag_rf_data() -> impl Strategy<Value = Vec<u8>> {
        (1..=3u16, 0..200u32, tag_payload(), any::<bool>(), 11..BODY_LEN, any::<u8>()).prop_map(
            |(tag_id, sequence, p, bad_field, at, value)| {
                let p = TagPayload { tag_id, sequence, ..p };
                let wire = p.seal(&key(tag_id as u8));
                if !bad_field {
                    return wire.to_vec();
                }
                let mut body = wire[..BODY_LEN].to_vec();
                body[at] = value;
                sign_body(&body, &key(tag_id as u8))
            },
        )
    }

    #[derive(Debug)]
    struct StreamCase {
        mode: ApiMode,
        max_frame_data_len: usize,
        chunk_lens: Vec<usize>,
        stream: Vec<u8>,
    }

    /// Mutated streams of real frames (a third of them tag packets) through the decoder and
    /// the authenticator, with [`check_xbee_stream`]'s and [`AuthenticatorCheck`]'s invariants;
    /// every framing error and every rejection reason must occur.
    #[test]
    fn mutated_and_random_xbee_streams_keep_the_decoder_invariants() {
        let mut runner = TestRunner::deterministic();
        // Typed frames too short for their layout (the checksum is right): `Malformed`.
        let short =
            (prop::sample::select(vec![0x10u8, 0x90, 0x8B]), prop::collection::vec(any::<u8>(), 0..12))
                .prop_map(|(frame_type, data)| XbeeFrame::Other { frame_type, data });
        let frames = prop_oneof![8 => frame(), 4 => receive_packet(tag_rf_data()), 1 => short];
        let corpus: Vec<(ApiMode, Vec<u8>)> = [ApiMode::Unescaped, ApiMode::Escaped]
            .into_iter()
            .flat_map(|mode| {
                let s = prop::collection::vec(frames.clone(), 1..5);
                (0..300)
                    .map(|_| {
                        (mode, sample(&mut runner, &s).iter().flat_map(|f| f.encode(mode).unwrap()).collect())
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        let streams: Vec<Vec<u8>> = corpus.iter().map(|(_, s)| s.clone()).collect();
        let mut errors: BTreeMap<&str, u64> = BTreeMap::new();
        let mut rejections = crate::auth::RejectionCounts::default();
        let (mut frames_ok, mut accepted) = (0u64, 0u64);
        run(
            "XBee streams",
            XBEE_CASES,
            |rng| {
                let (mode, base) = &corpus[rng.random_range(0..corpus.len())];
                let mut stream = base.clone();
                match rng.random_range(0..20) {
                    0 => {
                        // Noise, heavy in delimiters and escapes.
                        let len = rng.random_range(0..200);
                        stream = (0..len)
                            .map(|_| {
                                if rng.random_bool(0.2) {
                                    SPECIAL[rng.random_range(0..4)]
                                } else {
                                    rng.random()
                                }
                            })
                            .collect();
                    }
                    1..=3 => {
                        // Several streams back to back, lightly damaged.
                        for _ in 0..rng.random_range(1..4) {
                            stream.extend(&streams[rng.random_range(0..streams.len())]);
                        }
                        mutate(rng, &mut stream, &streams);
                    }
                    4 => {} // intact
                    _ => mutate(rng, &mut stream, &streams),
                }
                let chunk_lens = (0..rng.random_range(0..6)).map(|_| rng.random_range(1..64)).collect();
                let max_frame_data_len = if rng.random_bool(0.8) { 300 } else { rng.random_range(1..80) };
                StreamCase { mode: *mode, max_frame_data_len, chunk_lens, stream }
            },
            |case| {
                let out =
                    check_xbee_stream(case.mode, case.max_frame_data_len, &case.stream, &case.chunk_lens);
                let mut auth = AuthenticatorCheck::new(keys());
                for r in &out.results {
                    match r {
                        Ok(XbeeFrame::ReceivePacket(rx)) => {
                            if let Err(e) = auth.accept(&rx.payload) {
                                rejections.record(&e);
                            }
                        }
                        Ok(_) => {}
                        Err(e) => {
                            let kind = match e {
                                XbeeError::BadChecksum { .. } => "bad checksum",
                                XbeeError::BadLength { .. } => "bad length",
                                XbeeError::Interrupted { .. } => "interrupted",
                                XbeeError::BadEscape { .. } => "bad escape",
                                XbeeError::Malformed { .. } => "malformed",
                                XbeeError::TooLong { .. } => "too long",
                            };
                            *errors.entry(kind).or_default() += 1;
                        }
                    }
                }
                frames_ok += out.results.iter().filter(|r| r.is_ok()).count() as u64;
                accepted += auth.accepted() as u64;
            },
        );
        eprintln!("{frames_ok} frames, {accepted} tag packets accepted, errors {errors:?}, {rejections:?}");
        for kind in ["bad checksum", "bad length", "interrupted", "bad escape", "malformed"] {
            assert!(errors.get(kind).is_some_and(|&n| n > 100), "too few {kind:?}: {errors:?}");
        }
        // Most mutated streams still carry intact frames past the damage, and tag packets.
        assert!(frames_ok > XBEE_CASES, "{frames_ok}");
        assert!(accepted > XBEE_CASES / 10, "{accepted}");
        let r = rejections;
        for (reason, n) in [
            ("wrong length", r.wrong_length),
            ("unknown version", r.unknown_version),
            ("unknown tag", r.unknown_tag),
            ("bad MAC", r.bad_mac),
            ("duplicate", r.duplicate),
            ("too old", r.too_old),
            ("bad field", r.bad_field),
        ] {
            assert!(n > 10, "too few {reason} rejections: {r:?}");
        }
    }

    #[derive(Debug)]
    enum PayloadCase {
        /// A sealed payload changed after sealing: accepted exactly when the change rebuilt a
        /// genuine sealed payload (the mutations splice in corpus bytes, so it can).
        Changed { original: Vec<u8>, bytes: Vec<u8> },
        /// A body changed, then correctly signed: reaches the field checks.
        Resigned(Vec<u8>),
        /// Random bytes.
        Noise(Vec<u8>),
    }

    /// The oracle of a changed payload: accepted if and only if the bytes are one of the genuine
    /// sealed payloads (`genuine`: every payload sealed under the key, i.e. the corpus), whether
    /// or not they are the ones the change started from.
    fn check_changed(bytes: &[u8], genuine: &HashSet<Vec<u8>>) -> Result<TagPayload, PayloadError> {
        let r = check_payload(bytes, &key(1));
        assert_eq!(r.is_ok(), genuine.contains(bytes), "{r:?}");
        r
    }

    fn payload_corpus() -> Vec<Vec<u8>> {
        let mut runner = TestRunner::deterministic();
        (0..500).map(|_| sample(&mut runner, tag_payload()).seal(&key(1)).to_vec()).collect()
    }

    /// A truncation followed by a splice of corpus bytes can rebuild another genuine payload:
    /// the authenticator rightly accepts it, and so must the oracle; any other change is refused.
    #[test]
    fn a_change_that_rebuilds_another_genuine_payload_is_accepted_and_no_other() {
        let corpus = payload_corpus();
        let genuine: HashSet<Vec<u8>> = corpus.iter().cloned().collect();
        let (original, other) = (&corpus[0], &corpus[1]);
        assert_ne!(original, other);
        // Truncate the original to nothing, splice in all of another corpus member.
        let mut bytes = original.clone();
        bytes.truncate(0);
        bytes.extend_from_slice(other);
        assert!(check_changed(&bytes, &genuine).is_ok());
        // One bit off it is not genuine, and is refused.
        bytes[5] ^= 1;
        assert!(check_changed(&bytes, &genuine).is_err());
    }

    /// Mutated sealed payloads, re-signed mutated bodies and noise through [`check_payload`].
    #[test]
    fn mutated_and_random_payloads_are_never_accepted_unless_genuine() {
        let corpus = payload_corpus();
        let genuine: HashSet<Vec<u8>> = corpus.iter().cloned().collect();
        let mut outcomes: BTreeMap<String, u64> = BTreeMap::new();
        run(
            "tag payloads",
            PAYLOAD_CASES,
            |rng| {
                let original = corpus[rng.random_range(0..corpus.len())].clone();
                match rng.random_range(0..10) {
                    0..=5 => {
                        let mut bytes = original.clone();
                        mutate(rng, &mut bytes, &corpus);
                        PayloadCase::Changed { original, bytes }
                    }
                    6..=8 => {
                        let mut body = original[..BODY_LEN].to_vec();
                        for _ in 0..rng.random_range(1..3) {
                            let at = rng.random_range(0..BODY_LEN);
                            body[at] = if rng.random_bool(0.5) { rng.random() } else { body[at] ^ 0x80 };
                        }
                        if rng.random_bool(0.1) {
                            body.truncate(rng.random_range(0..BODY_LEN));
                        }
                        PayloadCase::Resigned(sign_body(&body, &key(1)))
                    }
                    _ => {
                        let mut b: Vec<u8> = (0..rng.random_range(0..60)).map(|_| rng.random()).collect();
                        if rng.random_bool(0.5) && !b.is_empty() {
                            b[0] = VERSION;
                        }
                        PayloadCase::Noise(b)
                    }
                }
            },
            |case| {
                let r = match case {
                    PayloadCase::Changed { original, bytes } => {
                        let r = check_changed(bytes, &genuine);
                        // The unchanged original is genuine by construction.
                        assert!(bytes != original || r.is_ok());
                        r
                    }
                    PayloadCase::Resigned(bytes) | PayloadCase::Noise(bytes) => check_payload(bytes, &key(1)),
                };
                let name = match &r {
                    Ok(_) => "ok".to_string(),
                    Err(PayloadError::BadField { field, .. }) => format!("bad {field}"),
                    Err(PayloadError::Empty) => "empty".into(),
                    Err(PayloadError::UnknownVersion(_)) => "unknown version".into(),
                    Err(PayloadError::WrongLength { .. }) => "wrong length".into(),
                    Err(PayloadError::BadMac { .. }) => "bad MAC".into(),
                };
                *outcomes.entry(name).or_default() += 1;
            },
        );
        eprintln!("{outcomes:?}");
        for field in ["latitude", "longitude", "fix type", "wake state"] {
            assert!(outcomes.get(&format!("bad {field}")).is_some_and(|&n| n > 100), "{outcomes:?}");
        }
        // ok, the four fields, and Empty, UnknownVersion, WrongLength, BadMac.
        assert_eq!(outcomes.len(), 9, "{outcomes:?}");
    }
}

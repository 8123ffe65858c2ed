//! Fuzzing the MAVLink frame decoder ([`crate::codec::FrameDecoder`]) with mutated streams of
//! real frames of every `common` message, cut into random chunks.
//!
//! The oracle (it cannot misfire: each check holds for any byte stream):
//! * decoding is independent of how the stream is chunked (one push or many give the same
//!   frames in the same order and the same counters);
//! * the counters add up (`bytes` is the stream's length, `frames` the frames delivered), and
//!   no more frames come out than the stream could hold (8 bytes per frame at least);
//! * every delivered message survives its own encoding (encode, decode: the same message);
//! * an unmutated stream gives back exactly its messages, in order.
//!
//! The seed and the number of cases come from `EHC_FUZZ_SEED` and `EHC_FUZZ_CASES`; a failing
//! case prints both and its input.
#[cfg(test)]
mod tests {
    use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
    use std::time::Instant;

    use mavlink::dialects::common::MavMessage;
    use mavlink::{MavHeader, Message};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use crate::codec::{Decoded, FrameDecoder, FrameEncoder};

    const SEED: u64 = 0x3A71_F4C5;
    const CASES: u64 = 20_000;

    fn env_u64(name: &str) -> Option<u64> {
        let v = std::env::var(name).ok()?;
        let v = v.trim();
        match v.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16).ok(),
            None => v.parse().ok(),
        }
    }

    /// One frame of every message of the dialect (default fields), MAVLink 2, and MAVLink 1 for
    /// the ids it can carry, with their messages.
    fn corpus() -> Vec<(Vec<u8>, MavMessage)> {
        let mut enc = FrameEncoder::new(1, 1);
        let mut out = Vec::new();
        for id in 0..20_000u32 {
            let Some(m) = MavMessage::default_message_from_id(id) else { continue };
            out.push((enc.encode(&m), m.clone()));
            if id < 256 {
                let mut v1 = Vec::new();
                let header = MavHeader { system_id: 2, component_id: 1, sequence: id as u8 };
                if mavlink::write_v1_msg(&mut v1, header, &m).is_ok() {
                    out.push((v1, m));
                }
            }
        }
        out
    }

    fn decode_chunked(stream: &[u8], chunks: &[usize]) -> (Vec<Decoded>, crate::codec::DecoderStats) {
        let mut dec = FrameDecoder::new();
        let mut out = Vec::new();
        let mut at = 0;
        for &c in chunks.iter().cycle().take(stream.len()) {
            if at >= stream.len() {
                break;
            }
            let end = at.saturating_add(c.max(1)).min(stream.len());
            dec.push(&stream[at..end], &mut out);
            at = end;
        }
        dec.push(&stream[at..], &mut out);
        (out, dec.stats())
    }

    fn mutate(rng: &mut ChaCha8Rng, b: &mut Vec<u8>, corpus: &[(Vec<u8>, MavMessage)]) {
        for _ in 0..rng.random_range(1..=4) {
            let at = rng.random_range(0..=b.len());
            match rng.random_range(0..9) {
                0 | 1 if at < b.len() => b[at] ^= 1 << rng.random_range(0..8),
                2 if at < b.len() => b[at] = [0xFD, 0xFE, 0x00, 0xFF, 0x01][rng.random_range(0..5)],
                3 => b.insert(at, rng.random()),
                4 if at < b.len() => {
                    let end = rng.random_range(at..=b.len().min(at + 12));
                    b.drain(at..end);
                }
                5 => {
                    let other = &corpus[rng.random_range(0..corpus.len())].0;
                    let from = rng.random_range(0..=other.len());
                    let to = rng.random_range(from..=other.len());
                    b.splice(at..at, other[from..to].iter().copied());
                }
                6 if b.len() > 2 => {
                    // A length or flags byte after a start marker.
                    let starts: Vec<usize> =
                        (0..b.len() - 2).filter(|&i| b[i] == 0xFD || b[i] == 0xFE).collect();
                    if let Some(&s) = starts.get(rng.random_range(0..starts.len().max(1))) {
                        let k = s + rng.random_range(1..=2);
                        b[k] = b[k].wrapping_add(rng.random_range(1..4));
                    }
                }
                _ => b.truncate(at),
            }
        }
    }

    #[derive(Debug)]
    struct Case {
        stream: Vec<u8>,
        chunks: Vec<usize>,
        intact: Option<Vec<MavMessage>>,
    }

    #[test]
    fn mutated_and_random_mavlink_streams_keep_the_decoder_invariants() {
        let corpus = corpus();
        assert!(corpus.len() > 200, "{} frames in the corpus", corpus.len());
        let seed = env_u64("EHC_FUZZ_SEED").unwrap_or(SEED);
        let cases = env_u64("EHC_FUZZ_CASES").unwrap_or(CASES);
        let started = Instant::now();
        let (mut frames, mut bad_crc, mut unknown, mut bad_payloads, mut intact_cases) =
            (0u64, 0u64, 0u64, 0u64, 0u64);
        for case in 0..cases {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(case);
            let picked: Vec<&(Vec<u8>, MavMessage)> =
                (0..rng.random_range(1..6)).map(|_| &corpus[rng.random_range(0..corpus.len())]).collect();
            let mut stream: Vec<u8> = picked.iter().flat_map(|(b, _)| b.iter().copied()).collect();
            let kind = rng.random_range(0..10);
            let intact = (kind == 0).then(|| picked.iter().map(|(_, m)| m.clone()).collect());
            match kind {
                0 => {}
                1 => stream = (0..rng.random_range(0..300)).map(|_| rng.random()).collect(),
                _ => mutate(&mut rng, &mut stream, &corpus),
            }
            let chunks = (0..rng.random_range(1..6)).map(|_| rng.random_range(1..80)).collect();
            let input = Case { stream, chunks, intact };
            let checked = catch_unwind(AssertUnwindSafe(|| {
                let (whole, whole_stats) = decode_chunked(&input.stream, &[usize::MAX]);
                let (cut, cut_stats) = decode_chunked(&input.stream, &input.chunks);
                assert_eq!(whole, cut, "chunking changed the frames");
                assert_eq!(whole_stats, cut_stats, "chunking changed the counters");
                assert_eq!(whole_stats.bytes, input.stream.len() as u64);
                assert_eq!(whole_stats.frames, whole.len() as u64);
                assert!(
                    whole.len() <= input.stream.len() / 8,
                    "{} frames from {} bytes",
                    whole.len(),
                    input.stream.len()
                );
                for d in &whole {
                    let mut again = FrameDecoder::new();
                    let mut out = Vec::new();
                    again.push(&FrameEncoder::new(1, 1).encode(&d.message), &mut out);
                    assert_eq!(out.len(), 1, "{:?} does not survive its encoding", d.message);
                    assert_eq!(out[0].message, d.message);
                }
                if let Some(msgs) = &input.intact {
                    let got: Vec<MavMessage> = whole.iter().map(|d| d.message.clone()).collect();
                    assert_eq!(&got, msgs, "an intact stream lost or changed frames");
                }
                (whole.len() as u64, whole_stats)
            }));
            match checked {
                Ok((n, s)) => {
                    frames += n;
                    bad_crc += s.bad_crc;
                    unknown += s.unknown_messages;
                    bad_payloads += s.bad_payloads;
                    intact_cases += u64::from(input.intact.is_some());
                }
                Err(panic) => {
                    eprintln!(
                        "MAVLink fuzz failure: EHC_FUZZ_SEED={seed:#x}, case {case}, input {input:02X?}"
                    );
                    resume_unwind(panic);
                }
            }
        }
        eprintln!(
            "MAVLink streams: {cases} cases in {:.2?}: {frames} frames, {intact_cases} intact streams, {bad_crc} bad CRC, {unknown} unknown ids, {bad_payloads} bad payloads",
            started.elapsed()
        );
        assert!(frames > cases, "{frames}");
        assert!(bad_crc > cases / 10, "{bad_crc}");
    }

    #[test]
    fn every_message_id_of_the_dialect_round_trips() {
        let corpus = corpus();
        for (bytes, m) in &corpus {
            let (got, _) = decode_chunked(bytes, &[usize::MAX]);
            // The last frame may wait for one more byte only if it were cut; these are whole.
            assert_eq!(got.len(), 1, "{:?}", m.message_id());
            assert_eq!(&got[0].message, m);
        }
    }
}

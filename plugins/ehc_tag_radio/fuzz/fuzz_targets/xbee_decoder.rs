//! XBee API frame decoder: any bytes, in any chunking, in either API mode.
//!
//! Input: byte 0 picks the API mode (bit 0) and the frame-size limit (bits 1–7, ×4, at least
//! 1); byte 1 the number of chunk lengths taken from the next bytes; the rest is the stream.
#![no_main]

use ehc_tag_radio::fuzzing::{AuthenticatorCheck, check_xbee_stream};
use ehc_tag_radio::{ApiMode, TagKey, XbeeFrame};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let [head, n_chunks, rest @ ..] = data else { return };
    let mode = if head & 1 == 0 { ApiMode::Unescaped } else { ApiMode::Escaped };
    let max_frame_data_len = usize::from(head >> 1).max(1) * 4;
    let n = usize::from(n_chunks % 8).min(rest.len());
    let (chunks, stream) = rest.split_at(n);
    let chunk_lens: Vec<usize> = chunks.iter().map(|&c| usize::from(c)).collect();
    let out = check_xbee_stream(mode, max_frame_data_len, stream, &chunk_lens);
    // Receive Packets go on to the authenticator, as in the app.
    let mut auth = AuthenticatorCheck::new([(1, TagKey::new(&[1; 32]).unwrap())]);
    for r in &out.results {
        if let Ok(XbeeFrame::ReceivePacket(rx)) = r {
            let _ = auth.accept(&rx.payload);
        }
    }
});

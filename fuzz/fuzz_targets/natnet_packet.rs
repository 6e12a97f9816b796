//! NatNet frames, server info, requests, responses and model definitions:
//! decoding never panics, and a decoded frame or set of definitions survives
//! its own encoder.
#![no_main]

use ilc_formats::natnet::{
    Version, connect_requested_version, decode_frame, decode_model_definitions, decode_request, decode_response,
    decode_server_info, encode_frame, encode_model_definitions, message_id,
};
use libfuzzer_sys::fuzz_target;

const VERSIONS: [Version; 5] = [Version(2, 10), Version(3, 0), Version(3, 1), Version(4, 0), Version(4, 1)];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, packet)) = data.split_first() else {
        return;
    };
    let v = VERSIONS[usize::from(pick) % VERSIONS.len()];
    let _ = message_id(packet);
    let _ = decode_server_info(packet);
    let _ = decode_request(packet);
    let _ = decode_response(packet);
    let _ = connect_requested_version(packet);
    if let Ok(defs) = decode_model_definitions(packet, v)
        && defs.stopped_at_type.is_none()
    {
        // Only marker sets and rigid bodies are re-encoded: compare those.
        let again = encode_model_definitions(&defs, v);
        let back = decode_model_definitions(&again, v).expect("encoded definitions decode");
        assert_eq!(encode_model_definitions(&back, v), again, "encoding is stable");
    }
    if let Ok(frame) = decode_frame(packet, v) {
        let again = encode_frame(&frame, v);
        let decoded = decode_frame(&again, v).expect("an encoded frame decodes");
        assert_eq!(encode_frame(&decoded, v), again, "encoding is stable");
    }
});

//! NatNet frames and server info: decoding never panics, and a decoded frame
//! survives its own encoder.
#![no_main]

use ilc_formats::natnet::{Version, decode_frame, decode_server_info, encode_frame, message_id};
use libfuzzer_sys::fuzz_target;

const VERSIONS: [Version; 5] = [Version(2, 10), Version(3, 0), Version(3, 1), Version(4, 0), Version(4, 1)];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, packet)) = data.split_first() else {
        return;
    };
    let v = VERSIONS[usize::from(pick) % VERSIONS.len()];
    let _ = message_id(packet);
    let _ = decode_server_info(packet);
    if let Ok(frame) = decode_frame(packet, v) {
        let again = encode_frame(&frame, v);
        let decoded = decode_frame(&again, v).expect("an encoded frame decodes");
        assert_eq!(encode_frame(&decoded, v), again, "encoding is stable");
    }
});

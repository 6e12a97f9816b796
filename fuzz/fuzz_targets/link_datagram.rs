//! Robot-link datagrams, plain and authenticated: decoding never panics,
//! and what decodes re-encodes to the same bytes' meaning.
#![no_main]

use ilc_formats::link::{LinkKey, decode, decode_with, encode, encode_with};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let key = LinkKey::new(b"fuzzing key, 32 bytes or more...").expect("a valid key");
    if let Ok(d) = decode(data) {
        let bytes = encode(&d);
        let again = decode(&bytes).expect("an encoded datagram decodes");
        assert_eq!(encode(&again), bytes, "encoding is stable");
        let signed = encode_with(&d, Some(&key));
        assert!(decode_with(&signed, Some(&key)).is_ok(), "a signed datagram verifies");
    }
    let _ = decode_with(data, Some(&key));
});

//! Robot-link datagrams, plain and authenticated: decoding never panics,
//! what decodes re-encodes to the same bytes' meaning, and neither end's
//! session accepts anything it did not expect.
#![no_main]

use ilc_formats::link::{Initiator, LinkKey, Responder, decode, decode_with, encode, encode_with};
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
    // A console waiting for its welcome and a robot without a session:
    // random bytes open nothing (a tag cannot be guessed) and never panic.
    let mut console = Initiator::new(Some(key.clone()));
    console.hello([1; 16], 0);
    assert!(console.open(data, 1).is_err());
    let secret = b"the fuzzing run's secret";
    let mut robot = Responder::new(Some(key), secret);
    let from = "127.0.0.1:9".parse().expect("an address");
    assert!(robot.open(data, from, 1).is_err(), "a random datagram verified");
    let _ = Initiator::new(None).open(data, 1);
    let _ = Responder::new(None, secret).open(data, from, 1);
});

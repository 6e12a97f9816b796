//! A Foxglove client's text message: reading it never panics, and what it
//! asks stays within the documented bounds.
#![no_main]

use ilc_formats::foxglove::{ClientOp, MAX_CLIENT_MESSAGE_BYTES, MAX_SUBSCRIPTIONS, parse_client};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_client(text) {
        ClientOp::Subscribe(pairs) => assert!(pairs.len() <= MAX_SUBSCRIPTIONS + 1),
        ClientOp::Unsubscribe(ids) => assert!(ids.len() <= MAX_SUBSCRIPTIONS + 1),
        ClientOp::Unsupported(op) => assert!(op.chars().count() <= 64),
        ClientOp::Malformed(_) => {}
    }
    if text.len() > MAX_CLIENT_MESSAGE_BYTES {
        assert!(matches!(parse_client(text), ClientOp::Malformed(_)));
    }
});

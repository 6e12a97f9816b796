//! A robot config and its URDF (the input split at the first NUL byte):
//! parsing and building the model, IK settings and tasks never panics.
#![no_main]

use ilc_formats::robot_config::{build, parse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (toml, urdf) = text.split_once('\0').unwrap_or((text, ""));
    if let Ok(config) = parse(toml) {
        let _ = build(&config, urdf);
    }
});

//! A robot config and its URDF (the input split at the first NUL byte):
//! parsing and building the model, IK settings and tasks, the whole link
//! tree and the display URDF never panics.
#![no_main]

use ilc_core::kinematics::{LinkTree, display_urdf};
use ilc_formats::robot_config::{build, parse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (toml, urdf) = text.split_once('\0').unwrap_or((text, ""));
    if let Ok(config) = parse(toml) {
        let _ = build(&config, urdf);
        if let Ok(tree) = LinkTree::from_urdf(urdf, &config.controlled_joints, &config.reference) {
            let _ = tree.link_poses(&vec![0.5; config.controlled_joints.len()]);
        }
    }
    let _ = display_urdf(urdf);
});

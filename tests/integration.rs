//! Every integration test, in one binary: one link instead of one per file,
//! which is most of the suite's build time and disk. Each file is a module;
//! run one with `cargo test --test integration <module>::`.

mod common;

mod architecture;
mod auto_approve;
mod calibration;
mod cli_anywhere;
mod cli_ik;
mod cli_learn;
mod core_fixtures;
mod crash;
mod data_folder;
mod docs;
mod fanout;
mod faults;
mod floor;
mod hostile_input;
mod http_router;
mod http_session;
mod http_tuning;
mod junk_flood;
mod learning;
mod link_check;
mod link_replay;
mod listeners;
mod mocap;
mod natnet;
mod natnet_negotiation;
mod plots;
mod robot_link;
mod robot_sim;
mod ros2_link;
mod signin;
mod slow_link;
mod sweep;
mod tls;

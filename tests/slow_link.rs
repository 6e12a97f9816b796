//! The UDP robot link over a slow network: a relay between the console and
//! a robot-sim process adds 5, 25 and 50 ms each way (and 1 % loss at
//! 25 ms). Each trial completes with the one session opened at connect:
//! a session is live from its welcome on, and the acknowledgement window
//! follows the measured round trip.

use crate::common;

use std::time::Duration;

use common::relay::Relay;
use common::server::*;
use ilc_console::robot::UdpLinkOptions;

use crate::robot_sim::{
    LINK_KEY, call, connect_to, free_udp_port, plan_and_approve, short_task, start_robot_sim, wait_trials,
};

fn options() -> UdpLinkOptions {
    UdpLinkOptions {
        joints: 15,
        period_s: 1.0 / 120.0,
        // Twelve periods: the console, robot-sim, the relay and the test
        // share two cores.
        silence: Duration::from_millis(100),
        // Below the 50 ms case's round trip (12 periods) on purpose: only
        // a window that follows the measured round trip lets it through.
        ack_periods: 10,
        key: ilc_formats::link::LinkKey::from_hex(LINK_KEY),
    }
}

async fn trial_through(delay_ms: u64, loss: f64) {
    let (link_port, natnet_port) = (free_udp_port(), free_udp_port());
    let _sim = start_robot_sim(link_port, natnet_port, "4.1");
    let relay = Relay::start(
        format!("127.0.0.1:{link_port}").parse().unwrap(),
        Duration::from_millis(delay_ms),
        loss,
        7 + delay_ms,
    );
    let hardware = connect_to(&relay.front.to_string(), natnet_port, options());
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), hardware);
    let base = spawn(console.clone()).await;
    let http = reqwest::Client::new();
    call(&http, &base, "POST", "/api/control/take", None).await;
    let (s, session) = call(&http, &base, "POST", "/api/sessions", Some(short_task())).await;
    assert_eq!(s, 201, "{session}");
    let id = session["id"].as_u64().unwrap();
    for trial in 1..=2 {
        plan_and_approve(&http, &base, id, trial).await;
        let trials = wait_trials(&http, &base, id, trial as usize).await;
        let t = &trials[trial as usize - 1];
        assert_eq!(t["outcome"], "completed", "{delay_ms} ms each way, loss {loss}: {t}");
    }
    let (_, status) = call(&http, &base, "GET", "/api/status", None).await;
    let stats = &status["hardware"]["link_stats"];
    assert_eq!(
        stats["sessions"], 1,
        "{delay_ms} ms each way: one handshake for the whole run: {stats}"
    );
    let rtt_ms = stats["round_trip_us"].as_f64().unwrap() / 1e3;
    assert!(
        rtt_ms >= 2.0 * delay_ms as f64,
        "{delay_ms} ms each way: the measured round trip {rtt_ms} ms"
    );
    let window = stats["ack_window_periods"].as_u64().unwrap();
    assert!(
        window as f64 >= 10.0 + 2.0 * delay_ms as f64 / (1e3 / 120.0),
        "{delay_ms} ms each way: the acknowledgement window {window} periods"
    );
    if loss > 0.0 {
        assert!(
            relay.dropped.load(std::sync::atomic::Ordering::Relaxed) > 20,
            "the relay lost datagrams"
        );
        assert!(stats["lost"].as_u64().unwrap() > 0, "{stats}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trials_complete_over_5_25_and_50_ms_each_way_with_one_handshake() {
    for delay_ms in [5, 25, 50] {
        trial_through(delay_ms, 0.0).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trials_complete_over_25_ms_each_way_with_one_percent_loss() {
    trial_through(25, 0.01).await;
}

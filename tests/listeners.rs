//! Listeners no connection flood can starve: `ilc-console serve` under an
//! open-file limit of 1,024 (soft and hard, as a service manager might set
//! it) with 2,000 idle and 200 slow-loris (a byte a second) connections on
//! each listener, reconnecting whenever the console closes them, while a
//! trial runs. Stops on both listeners answer at once, the trial holds
//! within a period, and the flood is gone soon after it stops.

use crate::common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use common::flood::{host_port, idle, slow_loris};
use common::process::{Served, limit_open_files, raise_own_open_files, serve, serve_command};
use serde_json::{Value, json};

const OPERATOR: &str = "listener-flood-operator-token";
const IDLE: usize = 2000;
const SLOW: usize = 200;
const STOPS: usize = 20;

fn start(data: &std::path::Path) -> Served {
    let mut c = serve_command(data, OPERATOR);
    limit_open_files(&mut c, 1024);
    serve(c)
}

async fn call(http: &reqwest::Client, url: &str, method: &str, body: Option<Value>) -> (u16, Value) {
    common::request(http, url, method, OPERATOR, body).await
}

fn p99(mut ms: Vec<f64>) -> f64 {
    ms.sort_by(f64::total_cmp);
    ms[((ms.len() as f64 * 0.99).ceil() as usize).max(1) - 1]
}

// Timed: run alone after the rest (tests/run.sh), not beside 130 other
// tests on two cores, whose load is not the flood's.
#[ignore = "timed: tests/run.sh runs it alone"]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_idle_and_slow_connections_cannot_take_the_stop_away() {
    let own = raise_own_open_files();
    assert!(
        own as usize > 2 * (IDLE + SLOW) + 512,
        "the test needs {} descriptors of its own, has {own}",
        2 * (IDLE + SLOW) + 512
    );
    let dir = tempfile::tempdir().unwrap();
    let console = start(dir.path());
    let base = console.base.clone();
    let estop_url = console.estop.clone();
    let http = reqwest::Client::new();

    // A trial on the way: the writing task, about ten seconds.
    assert_eq!(
        call(&http, &format!("{base}/api/control/take"), "POST", None).await.0,
        200
    );
    let (s, _) = call(
        &http,
        &format!("{base}/api/sessions"),
        "POST",
        Some(json!({"task": "lemniscate"})),
    )
    .await;
    assert_eq!(s, 201);
    let (s, plan) = call(&http, &format!("{base}/api/sessions/1/plan"), "POST", None).await;
    assert_eq!(s, 200, "{plan}");
    let (s, v) = call(
        &http,
        &format!("{base}/api/sessions/1/approve"),
        "POST",
        Some(json!({"plan_id": plan["plan_id"]})),
    )
    .await;
    assert_eq!(s, 202, "{v}");

    // The flood, on both listeners, from a runtime of its own: the
    // attacker is not the operator's browser.
    let flood_runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let stop_flood = Arc::new(AtomicBool::new(false));
    for addr in [host_port(&base), host_port(&estop_url)] {
        for _ in 0..IDLE {
            flood_runtime.spawn(idle(addr.clone(), stop_flood.clone()));
        }
        for _ in 0..SLOW {
            flood_runtime.spawn(slow_loris(addr.clone(), stop_flood.clone()));
        }
    }
    // Until both listeners are at their caps.
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        let (s, st) = call(&http, &format!("{base}/api/status"), "GET", None).await;
        assert_eq!(s, 200, "an authenticated request during the flood: {st}");
        let each = st["connections"]["listeners"].as_array().unwrap().clone();
        // Every flood connection has arrived at least once (the kernel's
        // queue of the first burst is drained) and the caps are full.
        if each.iter().all(|l| {
            l["open"].as_u64() >= Some(l["cap"].as_u64().unwrap() * 9 / 10)
                && l["accepted"].as_u64() >= Some((IDLE + SLOW) as u64)
        }) {
            break st;
        }
        assert!(Instant::now() < deadline, "the flood did not fill the listeners: {st}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(status["connections"]["open_files"]["soft"], 1024, "{status}");
    assert_eq!(
        status["trial_running"], true,
        "the trial runs under the flood: {status}"
    );

    // Stops on both listeners, each on a connection of its own.
    let (mut main_ms, mut estop_ms) = (Vec::new(), Vec::new());
    for i in 0..2 * STOPS {
        let url = if i % 2 == 0 {
            format!("{base}/api/estop")
        } else {
            estop_url.clone()
        };
        let fresh = reqwest::Client::builder().pool_max_idle_per_host(0).build().unwrap();
        let t = Instant::now();
        let resp = tokio::time::timeout(Duration::from_secs(5), fresh.post(&url).bearer_auth(OPERATOR).send())
            .await
            .unwrap_or_else(|_| panic!("stop {i} to {url} had no answer within 5 s"));
        let resp = match resp {
            Ok(r) => r,
            Err(e) => {
                let (_, st) = call(&http, &format!("{base}/api/status"), "GET", None).await;
                panic!("stop {i} to {url}: {e:?}\n{}", st["connections"]);
            }
        };
        let ms = t.elapsed().as_secs_f64() * 1e3;
        assert_eq!(resp.status().as_u16(), 200, "stop {i} to {url}");
        if i % 2 == 0 {
            main_ms.push(ms)
        } else {
            estop_ms.push(ms)
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (main_p99, estop_p99) = (p99(main_ms.clone()), p99(estop_ms.clone()));
    println!(
        "stops under the flood, p99 of {STOPS}: console listener {main_p99:.1} ms, e-stop listener {estop_p99:.1} ms"
    );
    println!("console {main_ms:.1?}\ne-stop {estop_ms:.1?}");
    // The e-stop listener is the stop's own path (its own thread, above
    // ordinary priority): every stop there within 50 ms. The console's
    // listener shares the main runtime, and these two cores with the
    // flood's own generator: 18 of 20 within 50 ms and none past 500 ms.
    // (One of 20 took 149 ms in a debug run on 2026-12-22; its tail is
    // measured in the release bench, `ILC_BENCH=flood`.)
    assert!(estop_p99 < 50.0, "e-stop listener: {estop_ms:?}");
    let mut sorted = main_ms.clone();
    sorted.sort_by(f64::total_cmp);
    assert!(sorted[STOPS - 3] < 50.0, "console listener: {main_ms:?}");
    assert!(sorted[STOPS - 1] < 500.0, "console listener: {main_ms:?}");

    let (_, st) = call(&http, &format!("{base}/api/status"), "GET", None).await;
    assert_eq!(st["estop_latched"], true, "{st}");
    let hold_ms = st["estop_to_hold_ms"].as_f64().unwrap();
    assert!(
        hold_ms <= 1e3 / 120.0,
        "the hold came {hold_ms} ms after the stop: {st}"
    );
    let each = st["connections"]["listeners"].as_array().unwrap();
    for l in each {
        let evicted = l["shed"].as_u64().unwrap() + l["head_timeouts"].as_u64().unwrap();
        assert!(evicted > 0, "{l}");
        assert!(l["open"].as_u64() <= l["cap"].as_u64(), "{l}");
    }

    // The flood stops reconnecting but holds what it has: within 30 s the
    // console has closed every one of them.
    stop_flood.store(true, Ordering::Relaxed);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (_, st) = call(&http, &format!("{base}/api/status"), "GET", None).await;
        let open: u64 = st["connections"]["listeners"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["open"].as_u64().unwrap())
            .sum();
        if open <= 4 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "connections still open 30 s after the flood: {st}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    flood_runtime.shutdown_background();
    let (_, trial) = call(&http, &format!("{base}/api/sessions/1"), "GET", None).await;
    assert_eq!(trial["trials"][0]["outcome"], "aborted", "{trial}");
}

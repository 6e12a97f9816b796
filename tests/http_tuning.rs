//! Calibration and tuning through the API: calibrate from a session's
//! trials, switch the model new sessions use (journalled, kept across a
//! restart), stop at the floor, and run, poll and cancel a sweep.

use crate::common;

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::server::*;
use ilc_console::http::{AppState, app};
use ilc_console::ids::SessionId;
use serde_json::{Value, json};

/// Plans, approves and waits for one trial; returns its e_norm.
async fn trial(router: &axum::Router, console: &ilc_console::console::Console, id: u64) -> f64 {
    let (s, p) = call(
        router,
        "POST",
        &format!("/api/sessions/{id}/plan"),
        Some(OPERATOR),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{p}");
    let body = json!({"plan_id": p["plan_id"]});
    let (s, v) = call(
        router,
        "POST",
        &format!("/api/sessions/{id}/approve"),
        Some(OPERATOR),
        Some(body),
    )
    .await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    assert!(console.wait_idle());
    let (_, trials) = call(router, "GET", &format!("/api/sessions/{id}/trials"), Some(VIEWER), None).await;
    trials.as_array().unwrap().last().unwrap()["e_norm"].as_f64().unwrap()
}

async fn sweep_until(router: &axum::Router, state: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let (s, v) = call(router, "GET", "/api/sweeps/current", Some(VIEWER), None).await;
        assert_eq!(s, StatusCode::OK, "{v}");
        if v["state"] == state {
            return v;
        }
        assert!(v["state"] == "running", "{v}");
        assert!(Instant::now() < deadline, "sweep never became {state}: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calibrate_switch_model_stop_at_floor_and_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    let (s, v) = call(
        &router,
        "POST",
        "/api/models",
        Some(OPERATOR),
        Some(json!({"sessions": [1]})),
    )
    .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found")),
        "{v}"
    );

    // Four trials of the glass task are the calibration data.
    let (s, v) = call(
        &router,
        "POST",
        "/api/sessions",
        Some(OPERATOR),
        Some(json!({"task": "glass", "patience": 10})),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let mut first = Vec::new();
    for _ in 0..4 {
        first.push(trial(&router, &console, 1).await);
    }
    let (s, v) = call(
        &router,
        "POST",
        "/api/models",
        Some(VIEWER),
        Some(json!({"sessions": [1]})),
    )
    .await;
    assert_eq!(s, StatusCode::FORBIDDEN, "{v}");
    let (s, v) = call(
        &router,
        "POST",
        "/api/models",
        Some(OPERATOR),
        Some(json!({"sessions": []})),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(v["error"]["message"].as_str().unwrap().starts_with("sessions"), "{v}");
    let (s, model) = call(
        &router,
        "POST",
        "/api/models",
        Some(OPERATOR),
        Some(json!({"sessions": [1]})),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{model}");
    assert_eq!((model["id"].as_u64(), model["trials"].as_u64()), (Some(1), Some(4)));
    assert!(
        model["held_out_after_m"].as_f64().unwrap() < model["held_out_before_m"].as_f64().unwrap() / 5.0,
        "{model}"
    );
    let (s, html) = call(&router, "GET", "/api/models/1/report.html", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK);
    assert!(html.as_str().unwrap().contains("Kinematic calibration"));
    // Drawn on the console's own renderer.
    assert!(
        html.as_str().unwrap().contains("<figure><img") && !html.as_str().unwrap().contains("Plots not drawn"),
        "the report's figures are drawn"
    );
    assert_eq!(
        call(&router, "GET", "/api/models/9/report.html", Some(VIEWER), None)
            .await
            .0,
        StatusCode::NOT_FOUND
    );

    // The floor: refused until two repeat trials ran; then measured from them,
    // and nothing was learned from them.
    let (s, v) = call(&router, "GET", "/api/sessions/1/floor", Some(VIEWER), None).await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("floor")),
        "{v}"
    );
    let (s, v) = call(
        &router,
        "PATCH",
        "/api/sessions/1/settings",
        Some(OPERATOR),
        Some(json!({"repeat": true})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let repeats: Vec<f64> = {
        let mut r = Vec::new();
        for _ in 0..3 {
            r.push(trial(&router, &console, 1).await);
        }
        r
    };
    let (s, floor) = call(&router, "GET", "/api/sessions/1/floor", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::OK, "{floor}");
    assert_eq!(floor["trials"], json!([5, 6, 7]));
    let f = floor["floor_e_norm"].as_f64().unwrap();
    assert!(
        f > 0.0 && f * 20.0 < floor["repeatable_e_norm"].as_f64().unwrap(),
        "{floor}"
    );
    // The same command three times: e_norm stays where trial 4 left it.
    for e in &repeats {
        assert!((e / repeats[0] - 1.0).abs() < 0.5, "{repeats:?}");
    }
    let (_, trials) = call(&router, "GET", "/api/sessions/1/trials", Some(VIEWER), None).await;
    assert!(
        trials.as_array().unwrap()[4..]
            .iter()
            .all(|t| t["learned_from"] == false),
        "{trials}"
    );
    call(
        &router,
        "PATCH",
        "/api/sessions/1/settings",
        Some(OPERATOR),
        Some(json!({"repeat": false})),
    )
    .await;

    // Switching: viewers may not; an unknown model is refused; the switch is journalled.
    assert_eq!(
        call(
            &router,
            "PUT",
            "/api/models/active",
            Some(VIEWER),
            Some(json!({"model": 1}))
        )
        .await
        .0,
        StatusCode::FORBIDDEN
    );
    assert_eq!(
        call(
            &router,
            "PUT",
            "/api/models/active",
            Some(OPERATOR),
            Some(json!({"model": 7}))
        )
        .await
        .0,
        StatusCode::NOT_FOUND
    );
    let (s, v) = call(
        &router,
        "PUT",
        "/api/models/active",
        Some(OPERATOR),
        Some(json!({"model": 1})),
    )
    .await;
    assert_eq!((s, v["active"].as_u64()), (StatusCode::OK, Some(1)), "{v}");
    let (_, journal) = call(&router, "GET", "/api/journal?kind=model_changed", Some(VIEWER), None).await;
    assert_eq!(journal.as_array().map(Vec::len), Some(1), "{journal}");

    // A session created now learns with the calibrated model: its first
    // trial starts far closer than the first session's did. With a floor
    // set it stops there.
    let body = json!({"task": "glass", "patience": 10, "floor": {"e_norm": 1e-3}});
    let (s, v) = call(&router, "POST", "/api/sessions", Some(OPERATOR), Some(body)).await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let calibrated_first = trial(&router, &console, 2).await;
    assert!(calibrated_first * 5.0 < first[0], "{calibrated_first} vs {}", first[0]);
    let (_, st) = call(&router, "GET", "/api/sessions/2", Some(VIEWER), None).await;
    assert_eq!(
        (st["state"].as_str(), st["stopped_because"].as_str()),
        (Some("converged"), Some("at_floor")),
        "{st}"
    );
    let bad = json!({"floor": {"e_norm": 2.0}});
    let (s, v) = call(&router, "PATCH", "/api/sessions/1/settings", Some(OPERATOR), Some(bad)).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(v["error"]["message"].as_str().unwrap().starts_with("floor"), "{v}");

    // Sweeps: bounds named; one runs, is polled to the end and recommends.
    assert_eq!(
        call(&router, "GET", "/api/sweeps/current", Some(VIEWER), None).await.0,
        StatusCode::NOT_FOUND
    );
    let bad = json!({"task": "glass", "laws": ["paper"], "gammas": [2.0], "cutoffs_hz": [1.0], "seeds": 1});
    let (s, v) = call(&router, "POST", "/api/sweeps", Some(OPERATOR), Some(bad)).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(v["error"]["message"].as_str().unwrap().starts_with("gammas"), "{v}");
    let req = json!({"task": "glass", "laws": ["paper", "secant"], "gammas": [0.5, 1.0], "cutoffs_hz": [1.0], "seeds": 1, "max_trials": 3});
    let (s, v) = call(&router, "POST", "/api/sweeps", Some(OPERATOR), Some(req.clone())).await;
    assert_eq!((s, v["total"].as_u64()), (StatusCode::ACCEPTED, Some(4)), "{v}");
    let done = sweep_until(&router, "done").await;
    assert_eq!(done["done"], 4);
    assert_eq!(done["rows"].as_array().unwrap().len(), 4);
    assert!(done["recommended"].as_u64().unwrap() < 4);
    // A long one is cancelled.
    let long = json!({"task": "glass", "laws": ["paper"], "gammas": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8], "cutoffs_hz": [1.0], "seeds": 8, "max_trials": 50, "patience": 50});
    assert_eq!(
        call(&router, "POST", "/api/sweeps", Some(OPERATOR), Some(long)).await.0,
        StatusCode::ACCEPTED
    );
    assert_eq!(
        call(&router, "POST", "/api/sweeps", Some(OPERATOR), Some(req)).await.0,
        StatusCode::CONFLICT
    );
    assert_eq!(
        call(&router, "DELETE", "/api/sweeps/current", Some(OPERATOR), None)
            .await
            .0,
        StatusCode::OK
    );
    let cancelled = sweep_until(&router, "cancelled").await;
    assert!(cancelled["done"].as_u64().unwrap() < 64);
    let (_, journal) = call(&router, "GET", "/api/journal?kind=sweep_ended", Some(VIEWER), None).await;
    assert_eq!(journal.as_array().map(Vec::len), Some(2), "{journal}");

    // A sweep running at shutdown is cancelled, and the journal says so.
    let long = json!({"task": "glass", "laws": ["paper"], "gammas": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8], "cutoffs_hz": [1.0], "seeds": 8, "max_trials": 50, "patience": 50});
    let (s, started) = call(&router, "POST", "/api/sweeps", Some(OPERATOR), Some(long)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{started}");
    // After a restart the switch holds and both sessions replay.
    drop(router);
    let c = console.clone();
    tokio::task::spawn_blocking(move || c.shutdown(Duration::from_secs(30)))
        .await
        .unwrap();
    let ended = console
        .sessions
        .journal_kind(None, ilc_console::journal::EntryKind::SweepEnded, 10)
        .unwrap();
    assert_eq!(ended.len(), 3, "{ended:?}");
    let last = ended
        .iter()
        .map(|r| r.detail.clone())
        .find(|d| d["sweep"] == started["id"])
        .unwrap();
    assert_eq!(last["state"], "cancelled", "{last}");
    drop(console);
    let console = common::server::console(dir.path());
    assert!(
        console.sessions.restore_failures().is_empty(),
        "{:?}",
        console.sessions.restore_failures()
    );
    assert_eq!(console.models.view().active, Some(1));
    assert_eq!(console.sessions.view(SessionId(2)).unwrap().trials.len(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_sessions_compare_as_json_a_plot_and_a_report_section() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let router = app(AppState::new(console.clone()));
    call(&router, "POST", "/api/control/take", Some(OPERATOR), None).await;
    let mut e = Vec::new();
    for law in ["paper", "secant"] {
        let (s, v) = call(
            &router,
            "POST",
            "/api/sessions",
            Some(OPERATOR),
            Some(json!({"task": "glass", "law": law})),
        )
        .await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        let id = v["id"].as_u64().unwrap();
        e.push((
            id,
            trial(&router, &console, id).await,
            trial(&router, &console, id).await,
        ));
    }
    // A target between the two trials of session 1: reached at its trial 2.
    let target = (e[0].1 * e[0].2).sqrt();
    let (s, v) = call(
        &router,
        "GET",
        &format!("/api/compare?sessions=1,2&target={target}"),
        Some(VIEWER),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["target_e_norm"].as_f64().unwrap(), target);
    let sessions = v["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 2);
    for (k, s) in sessions.iter().enumerate() {
        let (id, first, second) = e[k];
        assert_eq!(s["id"], id);
        assert_eq!(s["settings"]["law"], ["paper", "secant"][k]);
        let conv = s["convergence"].as_array().unwrap();
        assert_eq!(conv.len(), 2);
        assert_eq!(conv[0]["e_norm"].as_f64().unwrap(), first);
        assert_eq!(conv[0]["trial"], 1);
        assert_eq!(s["final_e_norm"].as_f64().unwrap(), second);
        let expected = [first, second].iter().position(|v| *v <= target).map(|i| i + 1);
        assert_eq!(s["trials_to_target"].as_u64().map(|t| t as usize), expected);
    }
    assert!(second_below(e[0]), "session 1 learned: {e:?}");
    assert_eq!(sessions[0]["trials_to_target"], 2);

    let (s, html) = call(
        &router,
        "GET",
        "/api/compare/report.html?sessions=1,2",
        Some(VIEWER),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let html = html.as_str().unwrap();
    assert!(html.contains("<section id=\"comparison\">"));
    assert_eq!(html.matches("data:image/png;base64,").count(), 1);
    assert_eq!(html.matches("<tr><td>#").count(), 2, "a row per session");
    assert!(html.contains("<td>secant</td>") && html.contains("<td>paper</td>"));

    // Bad input: 400 naming the field; an unknown session is 404.
    for (query, field) in [
        ("sessions=1", "sessions"),
        ("sessions=1,1", "sessions"),
        ("sessions=1,x", "sessions"),
        ("sessions=1,2,3,4,5,6,7,8,9", "sessions"),
        ("sessions=1,2&target=0", "target"),
        ("sessions=1,2&target=NaN", "target"),
    ] {
        let (s, v) = call(&router, "GET", &format!("/api/compare?{query}"), Some(VIEWER), None).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{query}: {v}");
        assert!(
            v["error"]["message"].as_str().unwrap().starts_with(field),
            "{query}: {v}"
        );
    }
    let (s, _) = call(&router, "GET", "/api/compare?sessions=1,99", Some(VIEWER), None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

fn second_below(e: (u64, f64, f64)) -> bool {
    e.2 < e.1
}
